"""The detection service: what the task layer asks "what is on the table now?".

The paper's "YOLOv8-based detection server": at the start of each cycle and after each
completed or aborted action, each robot's eye-in-hand camera takes a frame at its
observation pose and the server returns the set of detected objects with their 3-D poses.
Here `DetectionService.query(frames)` takes those frames (anything with ``camera``, ``rgb``,
``depth``, ``intrinsics`` and ``T_world_camera``, e.g. `takeapart.world.sim.Frame`) and
returns a `ServiceResult`:

* every frame goes through the detector (`YoloSegDetector`, ONNX) and every mask through
  depth fusion (`fuse_mask`), giving a `Detection` with label, world pose, score, camera and
  an extent estimate;
* an object seen by both cameras is reported once: detections of the same class whose
  centres lie within ``merge_distance`` (4 cm; the closest same-class neighbours in the pack,
  two screws, are 10 cm apart) are merged, keeping the pose of the best-scored one, the
  score-weighted mean centre of the whole views (a view cut off, its footprint shorter, is
  merged but moves no centre: `_whole_views`) and both camera names; so are two of which
  one's centre lies on the other's measured footprint (a long part seen partly by one
  camera: one cable's centroids 5 cm apart along it became two cables, one of them then
  "nothing to grasp");
* **a camera that gives no usable frame is an outage, never "no objects"**: None, an empty or
  mis-shaped image, a non-finite pose, or a depth image with no valid return is listed in
  ``result.outages`` with the reason, and ``result.complete`` is False. The task layer must
  not mark components as removed from a scan with outages.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from takeapart.perception.detection import Detection
from takeapart.perception.fusion import FusedObject, FusionConfig, fuse_mask
from takeapart.perception.screw_pass import ScrewPassConfig, find_screws

__all__ = ["Outage", "ServiceResult", "DetectionService", "check_frame"]


@dataclass(frozen=True)
class Outage:
    """A camera that gave no usable frame in this query."""

    camera: str
    reason: str


@dataclass(frozen=True)
class ServiceResult:
    detections: list[Detection]
    outages: list[Outage]
    cameras_ok: list[str]
    per_camera: dict[str, int]  # detections (before merging) per camera that worked
    timing_ms: dict[str, float] = field(default_factory=dict)
    fused: dict[int, FusedObject] = field(default_factory=dict)  # index -> fusion details

    @property
    def complete(self) -> bool:
        """True when every camera delivered a usable frame."""
        return not self.outages

    @property
    def any_camera(self) -> bool:
        return bool(self.cameras_ok)

    def in_frame(self, T_world_frame: np.ndarray) -> list[np.ndarray]:
        """Each detection's pose in another frame (a robot's base: ``robot.T_world_base``)."""
        T = np.asarray(T_world_frame, dtype=float)
        return [np.linalg.solve(T, np.asarray(d.T_world_obj, dtype=float)) for d in self.detections]

    def summary(self) -> dict:
        return {
            "complete": self.complete,
            "cameras_ok": list(self.cameras_ok),
            "outages": [{"camera": o.camera, "reason": o.reason} for o in self.outages],
            "per_camera": dict(self.per_camera),
            "detections": [
                {
                    "label": d.label,
                    "score": round(float(d.score), 4),
                    "camera": d.camera,
                    "position": np.round(d.position, 4).tolist(),
                    "extent": None if d.extent is None else [round(e, 4) for e in d.extent],
                }
                for d in self.detections
            ],
            "timing_ms": {k: round(v, 2) for k, v in self.timing_ms.items()},
        }


def check_frame(frame: object) -> str | None:
    """Why a frame is unusable, or None when it is fine."""
    if frame is None:
        return "no frame"
    try:
        rgb = np.asarray(frame.rgb)
        depth = np.asarray(frame.depth, dtype=np.float64)
        K = frame.intrinsics
        T = np.asarray(frame.T_world_camera, dtype=np.float64)
    except (AttributeError, TypeError, ValueError) as exc:
        return f"malformed frame ({exc})"
    if rgb.size == 0 or depth.size == 0:
        return "empty image"
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        return f"RGB image of shape {rgb.shape}, expected (H, W, 3)"
    if rgb.dtype != np.uint8:
        return f"RGB image of type {rgb.dtype}, expected uint8"
    if depth.shape != rgb.shape[:2]:
        return f"depth {depth.shape} and RGB {rgb.shape[:2]} differ in size"
    if K is None or (K.height, K.width) != depth.shape:
        return "intrinsics do not match the image size"
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        return "camera pose missing or not finite"
    valid = np.isfinite(depth) & (depth > 0)
    if not valid.any():
        return "depth image has no valid return (all zero or NaN)"
    if rgb.max() == rgb.min():
        return "RGB image is constant (blank or saturated)"
    return None


def _camera_name(frame: object, fallback: str) -> str:
    name = getattr(frame, "camera", None) if frame is not None else None
    return str(name) if name else fallback


class DetectionService:
    """Detector + depth fusion + cross-camera merging; see the module docstring."""

    def __init__(
        self,
        detector: object | None = None,
        fusion: FusionConfig | None = None,
        min_score: float = 0.25,
        merge_distance: float = 0.04,
        min_mask_px: int = 8,
        screw_pass: ScrewPassConfig | None = None,
    ):
        self._detector = detector
        self.screw_pass = screw_pass
        self.fusion = fusion or FusionConfig()
        self.min_score = float(min_score)
        self.merge_distance = float(merge_distance)
        self.min_mask_px = int(min_mask_px)

    @classmethod
    def for_sensor(cls, depth_sigma, screw_pass: bool = False) -> DetectionService:
        """The service for cameras of a known depth noise (`FusionConfig.depth_sigma`: the
        RMS at a depth; None: exact depth, the defaults), with the screw pass if asked."""
        return cls(fusion=FusionConfig(depth_sigma=depth_sigma),
                   screw_pass=ScrewPassConfig() if screw_pass else None)

    @property
    def detector(self):
        if self._detector is None:
            from takeapart.perception.detector import YoloSegDetector

            self._detector = YoloSegDetector()
        return self._detector

    def _screws(self, instances: list, frame) -> list:
        """The screw pass (`perception.screw_pass`) over this frame's detected modules."""
        names = list(self.detector.names)
        if "screw" not in names:
            return []
        return find_screws(instances, np.asarray(frame.depth, dtype=np.float64),
                           frame.intrinsics, names.index("screw"), self.screw_pass,
                           rgb=np.asarray(frame.rgb))  # fmt: skip

    def query(self, frames: Sequence[object | None] | Mapping[str, object | None]) -> ServiceResult:
        """Detections in the given frames. A mapping names each camera (so that a missing
        frame, None, still names its camera); a sequence takes the name from the frame or,
        for None, "camera_<i>"."""
        t0 = time.perf_counter()
        if isinstance(frames, Mapping):
            items = [(str(k), v) for k, v in frames.items()]
        else:
            items = [(_camera_name(f, f"camera_{i}"), f) for i, f in enumerate(frames)]
        outages: list[Outage] = []
        ok: list[str] = []
        per_camera: dict[str, int] = {}
        found: list[tuple[Detection, FusedObject]] = []
        t_det = t_fuse = 0.0
        for name, frame in items:
            reason = check_frame(frame)
            if reason is None:
                try:
                    ta = time.perf_counter()
                    instances = self.detector.detect(np.asarray(frame.rgb))
                    if self.screw_pass is not None:
                        instances = instances + self._screws(instances, frame)
                    tb = time.perf_counter()
                except (ValueError, RuntimeError) as exc:
                    reason = f"detector failed on the frame ({exc})"
            if reason is not None:
                outages.append(Outage(name, reason))
                continue
            ok.append(name)
            depth = np.asarray(frame.depth, dtype=np.float64)
            T = np.asarray(frame.T_world_camera, dtype=np.float64)
            n = 0
            for inst in instances:
                if inst.score < self.min_score or inst.mask.sum() < self.min_mask_px:
                    continue
                fused = fuse_mask(inst.mask, depth, frame.intrinsics, T, self.fusion)
                if fused is None:
                    continue
                found.append(
                    (
                        Detection(
                            label=inst.label,
                            T_world_obj=fused.T_world_obj,
                            score=float(inst.score),
                            camera=name,
                            extent=fused.extent,
                        ),
                        fused,
                    )
                )
                n += 1
            tc = time.perf_counter()
            t_det += tb - ta
            t_fuse += tc - tb
            per_camera[name] = n
        merged, fused_by_index = self._merge(found)
        timing = {
            "detect_ms": 1e3 * t_det,
            "fuse_ms": 1e3 * t_fuse,
            "total_ms": 1e3 * (time.perf_counter() - t0),
        }
        return ServiceResult(merged, outages, ok, per_camera, timing, fused_by_index)

    def _merge(
        self, found: list[tuple[Detection, FusedObject]]
    ) -> tuple[list[Detection], dict[int, FusedObject]]:
        """Greedy clustering by class and distance, best score first."""
        order = sorted(range(len(found)), key=lambda i: -found[i][0].score)
        used = np.zeros(len(found), dtype=bool)
        out: list[Detection] = []
        fused_out: dict[int, FusedObject] = {}
        for i in order:
            if used[i]:
                continue
            di, fi = found[i]
            group = [i]
            for j in order:
                if used[j] or j == i:
                    continue
                dj = found[j][0]
                if dj.label == di.label and (
                    np.linalg.norm(dj.position - di.position) < self.merge_distance
                    or _on_each_other(di, dj)
                ):
                    group.append(j)
            used[group] = True
            views = [found[k][0] for k in group]
            cosines = [None if found[k][1] is None else found[k][1].view_cos for k in group]
            whole = [group[k] for k in _whole_views(views, cosines)]
            w = np.array([found[k][0].score for k in whole])
            centre = (np.stack([found[k][0].position for k in whole]) * w[:, None]).sum(0) / w.sum()
            # axes, extent and fusion details of the best whole view (the group's best-scored
            # view where it is whole, as before)
            best = i if i in whole else max(whole, key=lambda k: found[k][0].score)
            db, fb = found[best]
            T = np.array(db.T_world_obj, dtype=float, copy=True)
            T[:3, 3] = centre
            cams = sorted({found[k][0].camera for k in group})
            fused_out[len(out)] = fb
            out.append(
                Detection(
                    label=di.label,
                    T_world_obj=T,
                    score=float(w.max()),
                    camera="+".join(cams),
                    extent=db.extent,
                )
            )
        return out, fused_out


PARTIAL_VIEW_M = 0.03  # a view whose footprint side is this much shorter is cut off
GRAZING_COS = 0.3  # a face seen at more than 72.5 deg from its normal: footprint not trusted


def _whole_views(group: Sequence[Detection], view_cos: Sequence[float | None] | None = None
                 ) -> list[int]:  # fmt: skip
    """The indices (into `group`) of the views that give the merged centre: those whose
    footprint is not cut off, each side within `PARTIAL_VIEW_M` of the group's longest. A
    partial view's centroid lies off the part's centre: five modules turned 90 deg, one
    camera saw a module's near third (0.29 x 0.10 m, centroid 7 cm off), and the mean moved
    the module 2.8 cm towards its neighbour, whose lift then stopped 8 mm from that box.

    The longest footprint is taken over the views that saw the face squarely (`view_cos` >=
    `GRAZING_COS`) where there are any, and a grazing view counts only if its footprint agrees
    with theirs within `PARTIAL_VIEW_M` either way. Why: under D435 noise a wrist camera that
    saw the service plug edge-on (cos 0.07) fused it as 131 x 82 mm, 27 mm off (the plug is
    70 x 50), and by the longest-footprint rule alone the other camera's view (cos 0.98,
    76 x 59 mm, within 2 mm) counted as cut off and was dropped; the loop then placed and
    checked a plug that was not there."""
    sides = [
        None if d.extent is None else np.sort(np.asarray(d.extent, float)[:2])[::-1]
        for d in group
    ]
    cos = list(view_cos) if view_cos is not None else [None] * len(group)
    square = [k for k in range(len(group)) if cos[k] is None or cos[k] >= GRAZING_COS]
    ref = square or list(range(len(group)))
    known = [sides[k] for k in ref if sides[k] is not None]
    if not known:
        return list(range(len(group)))
    top = np.max(np.stack(known), axis=0)

    def agrees(k: int) -> bool:
        s = sides[k]
        if s is None:
            return True
        if not np.all(s >= top - PARTIAL_VIEW_M):
            return False
        return k in ref or bool(np.all(s <= top + PARTIAL_VIEW_M))

    whole = [k for k in range(len(group)) if agrees(k)]
    if whole:
        return whole
    # each view cut off along another side: the one that saw the most of the part
    return [max(ref, key=lambda k: -1.0 if sides[k] is None else np.prod(sides[k]))]


def _on_each_other(a: Detection, b: Detection) -> bool:
    """Whether one centre lies on the other's footprint (its oriented top-face extent, each
    half 1 cm less, or half of it for a thin part): two views of one part (one of them
    partial), not two parts side by side (those are apart by more than half a part)."""
    for p, q in ((a, b), (b, a)):
        if q.extent is None:
            continue
        T = np.asarray(q.T_world_obj, dtype=float)
        local = T[:3, :3].T @ (np.asarray(p.position, float) - T[:3, 3])
        e = np.asarray(q.extent, float)[:2]
        half = np.maximum(e / 2 - 0.01, e / 4)
        if np.all(np.abs(local[:2]) <= half):
            return True
    return False
