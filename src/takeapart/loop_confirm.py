"""Completion at the destination, judged by the cameras (a mixin of `DisassemblyLoop`).

The paper re-scans after each action: an item removed from its source and confirmed at its
destination is completed. The source side is the eye-in-hand scan (the task book: the part no
longer detected there). The destination side is here: what the loop believes it set down (the
pose the tool held the part in at the release, from the joint states and the detection at the
grasp; the size its detection measured) is checked against the cameras' depth
(`perception.placement_check`): the fixed cameras' depth now, or, where they cannot tell (the
area beyond their range, or hidden), the frame the placing robot's wrist camera took from above
the slot once the tool had lifted off. The world's record of where the part went is never read: a
part dropped on the way, or set down off its slot, is not confirmed, and its task goes back to
the queue (the task book's "not confirmed at its destination").
"""

from __future__ import annotations

import numpy as np

from takeapart.perception.placed_fit import DepthView, SeenHeights, fit_placed_pose
from takeapart.perception.placement_check import (
    MIN_PIXELS,
    TopFaceEvidence,
    face_height,
    face_pixels,
    resolves,
    top_face_evidence,
)
from takeapart.perception.viewpoints import axis_hit
from takeapart.tasks.objects import TaskState
from takeapart.world.cell import Box

CONFIRM_WAITS_S = (0.5, 1.0, 2.0, 4.0, 8.0)  # back-off before a placement counts as unconfirmed
_FIELDS = ("present", "absent", "occluded", "no_return")
LOOK_SPEED_MPS = 0.1  # the short move that brings the wrist camera over a part set down
# a top face on fewer pixels than this in every fixed camera is looked at by the wrist camera
# too: an arm standing in front of a few of them leaves too few to decide. A random cell's
# busbar (18 pixels) had 16 hidden by an arm at its observation pose through the whole
# back-off; it went unconfirmed, and the next busbar was set down onto it.
LOOK_BELOW_PIXELS = 3 * MIN_PIXELS
# a confirmed part's box is moved to the fitted pose when that explains the depth this much
# better (face and ring shares summed, `placed_fit`) and lies this far from the believed one
REFIT_GAIN = 0.05
REFIT_MIN_M = 0.004
REFIT_MIN_RAD = np.radians(1.5)


class LoopConfirmation:
    def _confirmed_at_destination(self) -> tuple[str, ...]:
        """Finished tasks whose part the cameras see on its slot: the expected top face of
        the part set down (`placed_boxes`: the pose the tool held it in at the release, its
        measured size) against the fixed cameras' depth (`perception.placement_check`), the
        eye-in-hand cameras' where no fixed camera decides. An outage or a blocked view waits,
        with a bounded back-off (`CONFIRM_WAITS_S`), before a part counts as not confirmed;
        a part not confirmed leaves the known objects (it is not where it was believed)."""
        self.ex.scan()
        placed = {b.name: b for b in self.placed_boxes}
        waiting = {
            o.id: placed[f"placed_{o.id}"]
            for o in self.book.objects
            if o.state == TaskState.IN_PROGRESS and o.finished and f"placed_{o.id}" in placed
        }
        out, absent = [], []
        evidence: dict[str, TopFaceEvidence] = {}
        for wait in (0.0, *CONFIRM_WAITS_S):
            if not waiting:
                break
            if wait:
                self._event("", "confirm_wait", f"{', '.join(sorted(waiting))}: {wait:.1f} s")
                self._run(lambda: False, wait)
            for i, (verdict, ev) in self._placement_verdicts(waiting).items():
                evidence[i] = ev
                if verdict != "unknown":
                    (out if verdict == "present" else absent).append(i)
                    waiting.pop(i)
                elif ev is not None and ev.occluded == 0:
                    waiting.pop(i)  # nothing stands in the way: looking again shows no more
                    absent.append(i)  # not confirmed (named below with its evidence)
        self._refit_placed(out, placed)
        for i in absent + sorted(waiting):
            e = evidence.get(i)
            seen = "no frame" if e is None else f"{e.present} present, {e.absent} absent pixels"
            self._event("", "not_confirmed", f"{i}: {seen}")
        for i in absent + list(waiting):
            # the part may lie there all the same (hidden, or set down off its slot): its slot
            # is kept from every other part, and the area's free places are planned again
            if i in self.slot_of:
                self.slots.block(self.slot_of[i][0], i)
        gone = {f"placed_{i}" for i in absent + list(waiting)}
        if gone:
            self.placed_boxes = [b for b in self.placed_boxes if b.name not in gone]
            self.ex.set_known_objects([b for b in self.ex.known_boxes if b.name not in gone])
        return tuple(out)

    def _refit_placed(self, confirmed: list[str], placed: dict[str, Box]) -> None:
        """Each confirmed part's box moved to where the depth shows it lies
        (`perception.placed_fit`: the fixed cameras' live frames and the wrist camera's frame
        above the slot): a part that slipped in the tool lies 1-3 cm off the pose it was let
        go of in, and the map then holds the sliver outside its box as an unknown obstacle,
        which held the next part's set-down beside it for good."""
        def view(f) -> SeenHeights:
            return SeenHeights(DepthView(f.depth, f.intrinsics, f.T_world_camera))

        frames = [f for f in (c.capture() for c in self.runtime.cameras.values()) if f is not None]
        fixed = [view(f) for f in frames] if confirmed else []  # one per frame, for every part
        for i in confirmed:
            b = placed[f"placed_{i}"]
            wrist = self.release_frames.get(i)
            views = fixed + ([] if wrist is None else [view(wrist)])
            fit = fit_placed_pose(views, b.T_world_box, b.size)
            if fit is None or fit.score < fit.believed_score + REFIT_GAIN:
                continue
            if fit.shift_m < REFIT_MIN_M and abs(fit.yaw_rad) < REFIT_MIN_RAD:
                continue
            moved = Box(b.name, fit.T_world_box, b.size)
            self.placed_boxes = [moved if x.name == b.name else x for x in self.placed_boxes]
            self.ex.set_known_objects(
                [moved if x.name == b.name else x for x in self.ex.known_boxes]
            )
            self._event("", "placed_refit", f"{i}: {100 * fit.shift_m:.1f} cm, "
                        f"{np.degrees(fit.yaw_rad):+.1f} deg from where it was let go of "
                        f"(score {fit.believed_score:.2f} -> {fit.score:.2f})")  # fmt: skip

    def _placement_verdicts(self, boxes: dict[str, Box]) -> dict[str, tuple]:
        """Per task: ("present" | "absent" | "unknown", the evidence): the fixed cameras'
        live frames summed, else the frame the placing robot's wrist camera took above the
        slot after the lift-off (`release_frames`), which looks straight down at it. The
        evidence is None after an outage of every camera that could decide."""
        fixed = [f for f in (c.capture() for c in self.runtime.cameras.values()) if f is not None]
        verdicts: dict[str, tuple] = {}
        for i, b in boxes.items():
            verdicts[i] = ("unknown", None)
            deciding = [f for f in fixed if self._resolves(f.T_world_camera, b)]
            for frames in (deciding, [self.release_frames.get(i)]):
                frames = [f for f in frames if f is not None]
                if not frames:
                    continue
                ev = [top_face_evidence(f.depth, f.intrinsics, f.T_world_camera,
                                        b.T_world_box, b.size) for f in frames]  # fmt: skip
                total = TopFaceEvidence(*(sum(getattr(e, k) for e in ev) for k in _FIELDS))
                verdicts[i] = (total.verdict(), total)
                if total.verdict() != "unknown":
                    break
        return verdicts

    def _resolves(self, T_world_camera: np.ndarray, box: Box) -> bool:
        """Whether a fixed camera's depth noise at the box's range leaves it able to decide
        the box's top face (`placement_check.resolves`, with the RMS the loop is told of the
        sensor, `WorkspaceMap.depth_sigma`; always without a sensor model)."""
        sigma = getattr(self.ex.wmap, "depth_sigma", None)
        if sigma is None:
            return True
        dist = float(np.linalg.norm(np.asarray(box.T_world_box)[:3, 3] - T_world_camera[:3, 3]))
        return resolves(face_height(box.T_world_box, box.size), float(sigma(dist)))

    def _fixed_cameras_see(self, box: Box) -> bool:
        """Whether a fixed camera sees the place of the box's top face on at least
        `LOOK_BELOW_PIXELS` pixels, within its field of view and depth range, with depth
        noise there small enough to decide it (`_resolves`)
        (`placement_check.face_pixels`; an arm above it hides it for the moment, but the
        camera sees that place). Not from the depth: an arm in front of a place beyond the
        range returns depth, and the place then went unconfirmed once the arm had moved away
        (seen with three robots, the concurrent schedule's waits)."""
        for cam in self.runtime.cameras.values():
            f = cam.capture()
            if f is None:
                return True  # an outage: the camera is there; the confirmation waits for it
            n = face_pixels(f.intrinsics, f.T_world_camera, box.T_world_box, box.size)
            if n >= LOOK_BELOW_PIXELS and self._resolves(f.T_world_camera, box):
                return True
        return False

    def _look_at_placed(self, robot: str, task_id: str, box: Box, rec) -> None:
        """Where no fixed camera sees the part set down (beyond its range, say), the placing
        robot's wrist camera looks straight down at it: the tool moves over, at the height it
        lifted off to, until the camera's optical axis meets the part's top face at its
        centre, and the frame is kept for the confirmation (`release_frames`)."""
        cam = getattr(self.runtime, "hand_cameras", {}).get(robot)
        if cam is None or self._fixed_cameras_see(box):
            return
        f = cam.capture()
        if f is None:
            return
        top = float(box.T_world_box[2, 3] + 0.5 * box.size[2])
        try:
            hit = axis_hit(f.T_world_camera, top)
        except ValueError:  # the camera does not look down
            self.release_frames[task_id] = f
            return
        T = self._tcp(robot)
        T[:2, 3] += np.asarray(box.T_world_box[:2, 3]) - hit[:2]
        try:
            self._straight(robot, T, rec, speed=LOOK_SPEED_MPS)
        except RuntimeError as exc:  # the frame from here, then
            self._event(robot, "look_failed", f"{task_id}: {exc}")
        self.release_frames[task_id] = cam.capture()
