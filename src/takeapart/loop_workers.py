"""Several robots' tasks at once on the one simulated clock: a cooperative scheduler.

The loop's task code (`DisassemblyLoop.do_task` and the motions it calls) is written as one
robot's sequence of blocking steps: send a motion, then step the cell until it has ended.
Under the concurrent schedule each robot's task runs that same code in a worker of its own,
and the cell is stepped by one clock for all of them:

- a worker runs until it has to wait for the cell (`wait(until, max_time)`, the loop's
  stand-in for `ReactiveExecutor.run`), then hands back to the scheduler;
- the scheduler resumes every waiting worker whose condition now holds (or whose time is up),
  one at a time, in the order the workers were started; when none can go on it steps the
  cell one control cycle (`step`), and looks again;
- `advance` returns as soon as a worker has finished its task.

Exactly one thread runs at any moment (each hand-over is a pair of semaphores), so the
workers share the loop's state (the task book, the slots, the known objects) without locks,
and a run is as deterministic as the sequential loop: the hand-overs happen at the same
simulated moments whatever the machine's load. The semantics of a wait are those of
`ReactiveExecutor.run(until, max_time)`: it ends before a step once `until()` holds, or once
the clock has reached its start + `max_time`.

Threads rather than generators: the task code stays the sequential loop's, word for word,
instead of a second copy with `yield` at every wait (Python has no other way to suspend a
call stack without a third-party library).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any


@dataclass
class _Worker:
    name: str
    fn: Callable[[], Any]
    go: threading.Semaphore = field(default_factory=lambda: threading.Semaphore(0))
    thread: threading.Thread | None = None
    until: Callable[[], bool] | None = None
    t_end: float = 0.0
    done: bool = False
    result: Any = None
    error: BaseException | None = None


class CooperativeTasks:
    """Workers (one per robot at work) over one clock: `step()` advances the cell one cycle,
    `clock()` reads its time."""

    def __init__(self, step: Callable[[], None], clock: Callable[[], float]):
        self._step = step
        self._clock = clock
        self._back = threading.Semaphore(0)
        self._workers: list[_Worker] = []
        self._current: _Worker | None = None

    @property
    def active(self) -> tuple[str, ...]:
        """The names of the workers that have not finished, in start order."""
        return tuple(w.name for w in self._workers)

    @property
    def current(self) -> str | None:
        """The name of the worker running now (None: the scheduler itself runs)."""
        return None if self._current is None else self._current.name

    def start(self, name: str, fn: Callable[[], Any]) -> None:
        """Start `fn` as worker `name`; it runs at once, until its first wait or its end."""
        if name in self.active:
            raise RuntimeError(f"worker {name!r} is still running")
        w = _Worker(name, fn)
        w.thread = threading.Thread(target=self._body, args=(w,), name=f"task-{name}", daemon=True)
        self._workers.append(w)
        w.thread.start()
        self._resume(w)

    def wait(self, until: Callable[[], bool], max_time: float) -> None:
        """Called by a worker: hand back until `until()` holds or `max_time` simulated
        seconds have passed (`ReactiveExecutor.run`'s semantics, stepped by the scheduler).
        Called outside a worker it steps the cell itself."""
        w = self._current
        if w is None or threading.current_thread() is not w.thread:
            t_end = self._clock() + max_time
            while self._clock() < t_end and not until():
                self._step()
            return
        w.until, w.t_end = until, self._clock() + max_time
        self._current = None
        self._back.release()
        w.go.acquire()

    def advance(self) -> list[tuple[str, Any]]:
        """Step the cell, resuming waiting workers as their waits end, until at least one
        worker has finished; returns (name, result) of those that finished, in start order.
        A worker's exception is raised here."""
        while True:
            finished = [w for w in self._workers if w.done]
            if finished:
                self._workers = [w for w in self._workers if not w.done]
                for w in finished:
                    if w.error is not None:
                        raise w.error
                return [(w.name, w.result) for w in finished]
            if not self._workers:
                return []
            resumed = False
            for w in list(self._workers):
                assert w.until is not None
                if w.until() or self._clock() >= w.t_end:
                    self._resume(w)
                    resumed = True
                    if w.done:
                        break
            if not resumed:
                self._step()

    # -- hand-overs ------------------------------------------------------------------------
    def _resume(self, w: _Worker) -> None:
        w.until = None
        self._current = w
        w.go.release()
        self._back.acquire()
        self._current = None

    def _body(self, w: _Worker) -> None:
        w.go.acquire()
        try:
            w.result = w.fn()
        except BaseException as exc:  # noqa: BLE001 - handed to the scheduler's thread
            w.error = exc
        finally:
            w.done = True
            self._current = None
            self._back.release()
