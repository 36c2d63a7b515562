"""Performance figures for `takeapart bench`.

Each group module (`kinematics`, `scene`, `occupancy`, `learning`, ...) exposes
`figures(quick: bool) -> list[Figure]`. A figure is a median over repeats and, where there
is one, carries the baseline measured in the same run so that the ratio, not the raw time,
is what is compared across noisy shared machines.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class Figure:
    name: str
    value: float
    unit: str
    baseline: str | None = None
    baseline_value: float | None = None
    note: str = ""

    @property
    def ratio(self) -> float | None:
        if self.baseline_value is None or self.baseline_value == 0:
            return None
        return self.value / self.baseline_value

    def to_dict(self) -> dict:
        d = asdict(self)
        d["ratio"] = self.ratio
        return d


def median_time_s(fn: Callable[[], object], repeats: int, inner: int = 1, warmup: int = 1) -> float:
    """Median over `repeats` of the mean wall time of `inner` calls of `fn`, in seconds."""
    for _ in range(warmup):
        fn()
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(inner):
            fn()
        samples.append((time.perf_counter() - t0) / inner)
    return float(np.median(samples))
