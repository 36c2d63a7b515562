"""The data set on disk: depth PNGs, the split, one sample's files, ultralytics' data.yaml, the
parallel writer and the reader of a split (layout in `takeapart.perception.dataset`).
"""

from __future__ import annotations

import io
import json
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

from takeapart.errors import UserError
from takeapart.fileio import atomic_write_bytes, atomic_write_json, atomic_write_text
from takeapart.perception.camera import CameraIntrinsics
from takeapart.perception.dataset_records import (
    CLASSES,
    DEPTH_SCALE,
    SPLITS,
    DatasetConfig,
    Sample,
)
from takeapart.perception.scene_randomizer import SceneRandomizer


def encode_depth_png(depth: np.ndarray) -> bytes:
    """16-bit PNG of a depth image (metres) in units of 0.1 mm; 0 stays 0 (no return)."""
    d = np.asarray(depth, dtype=np.float64)
    d = np.where(np.isfinite(d) & (d > 0), d, 0.0)
    units = np.clip(np.rint(d / DEPTH_SCALE), 0, 65535).astype(np.uint16)
    buf = io.BytesIO()
    Image.fromarray(units).save(buf, format="PNG")
    return buf.getvalue()


def decode_depth_png(path: str | Path) -> np.ndarray:
    """Depth in metres from a PNG written by `encode_depth_png`."""
    with Image.open(path) as im:
        return np.asarray(im, dtype=np.float64) * DEPTH_SCALE


def _png(arr: np.ndarray) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(arr).save(buf, format="PNG")
    return buf.getvalue()


def intrinsics_dict(K: CameraIntrinsics) -> dict:
    """The intrinsics as a plain mapping (for JSON side files)."""
    return {
        "width": K.width,
        "height": K.height,
        "fx": K.fx,
        "fy": K.fy,
        "cx": K.cx,
        "cy": K.cy,
        "near": K.near,
        "far": K.far,
    }


def split_assignment(count: int, seed: int, fractions: Sequence[float]) -> list[str]:
    """The split of each image index: a seeded permutation cut at the fractions (the
    validation and test splits get at least one image each when count >= 3)."""
    n_val = int(round(count * fractions[1]))
    n_test = int(round(count * fractions[2]))
    if count >= 3:
        n_val, n_test = max(n_val, 1), max(n_test, 1)
    n_train = max(count - n_val - n_test, 0)
    perm = np.random.default_rng([int(seed), 2**31 - 1]).permutation(count)
    out = [""] * count
    for rank, i in enumerate(perm):
        out[int(i)] = "train" if rank < n_train else "val" if rank < n_train + n_val else "test"
    return out


def write_sample(out: Path, split: str, sample: Sample) -> None:
    stem = f"{sample.index:05d}"
    f = sample.frame
    atomic_write_bytes(out / "images" / split / f"{stem}.png", _png(f.rgb))
    atomic_write_text(out / "labels" / split / f"{stem}.txt", sample.label_text())
    atomic_write_bytes(out / "depth" / split / f"{stem}.png", encode_depth_png(f.depth))
    atomic_write_bytes(out / "masks" / split / f"{stem}.png", _png(sample.masks))
    meta = {
        "index": sample.index,
        "split": split,
        "robot": sample.robot,
        "camera": f.camera,
        "T_world_camera": np.asarray(f.T_world_camera).tolist(),
        "intrinsics": intrinsics_dict(f.intrinsics),
        "light_direction": list(sample.light_direction),
        "shadow": sample.shadow,
        "present": list(sample.present),
        "T_world_pack": None if sample.T_world_pack is None else sample.T_world_pack.tolist(),
        "instances": [
            {
                "body": i.body,
                "label": i.label,
                "class_id": i.class_id,
                "area_px": i.area_px,
                "T_world_obj": i.T_world_obj.tolist(),
                "size": list(i.size),
            }
            for i in sample.instances
        ],
    }
    atomic_write_json(out / "meta" / split / f"{stem}.json", meta)


def write_data_yaml(out: Path) -> Path:
    lines = [
        "# ultralytics data file written by `takeapart detector dataset`",
        f"path: {json.dumps(str(out.resolve()))}",
        "train: images/train",
        "val: images/val",
        "test: images/test",
        "names:",
        *[f"  {i}: {name}" for i, name in enumerate(CLASSES)],
    ]
    return atomic_write_text(out / "data.yaml", "\n".join(lines) + "\n")


def _worker(args: tuple) -> list[dict]:
    out, cfg, indices, splits = args
    rows = []
    with SceneRandomizer(cfg) as scene:
        for i in indices:
            s = scene.sample(cfg.seed, i)
            write_sample(Path(out), splits[i], s)
            rows.append({"index": i, "split": splits[i], "labels": [x.label for x in s.instances]})
    return rows


def write_dataset(
    out: str | Path,
    config: DatasetConfig,
    jobs: int = 1,
    progress: Callable[[int, int], None] | None = None,
) -> dict:
    """Render ``config.count`` images into ``out`` (layout in the module docstring) and
    return the summary also written to ``out/dataset.json``."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise UserError(f"dataset: --out {out}: exists and is not a folder")
    if out.exists() and any((out / "images").glob("*/*.png")):
        raise UserError(f"dataset: --out {out}: holds a data set already; choose an empty folder")
    splits = split_assignment(config.count, config.seed, config.split)
    rows: list[dict] = []
    if jobs <= 1:
        with SceneRandomizer(config) as scene:
            for i in range(config.count):
                s = scene.sample(config.seed, i)
                write_sample(out, splits[i], s)
                rows.append(
                    {"index": i, "split": splits[i], "labels": [x.label for x in s.instances]}
                )
                if progress is not None:
                    progress(i + 1, config.count)
    else:
        import multiprocessing as mp

        chunks = [list(range(k, config.count, jobs)) for k in range(jobs)]
        with mp.get_context("spawn").Pool(jobs) as pool:
            for part in pool.imap_unordered(
                _worker, [(str(out), config, ch, splits) for ch in chunks]
            ):
                rows.extend(part)
                if progress is not None:
                    progress(len(rows), config.count)
        rows.sort(key=lambda r: r["index"])
    per_split = {s: sum(r["split"] == s for r in rows) for s in SPLITS}
    per_class = {
        s: {c: sum(r["labels"].count(c) for r in rows if r["split"] == s) for c in CLASSES}
        for s in SPLITS
    }
    write_data_yaml(out)
    summary = {
        "out": str(out),
        "data_yaml": str(out / "data.yaml"),
        "count": config.count,
        "seed": config.seed,
        "width": config.width,
        "height": config.height,
        "split_fractions": list(config.split),
        "pack_yaw_deg": config.pack_yaw_deg,
        "pack_shift_m": config.pack_shift_m,
        "max_distractors": config.max_distractors,
        "splits": per_split,
        "instances": per_class,
        "classes": list(CLASSES),
    }
    atomic_write_json(out / "dataset.json", summary)
    return summary


@dataclass(frozen=True)
class GroundTruthImage:
    """One image of a written split, read back for evaluation."""

    stem: str
    image_path: Path
    rgb: np.ndarray
    depth: np.ndarray
    masks: np.ndarray  # (H, W) uint8 instance index + 1
    meta: dict

    @property
    def intrinsics(self) -> CameraIntrinsics:
        return CameraIntrinsics(**self.meta["intrinsics"])

    @property
    def T_world_camera(self) -> np.ndarray:
        return np.asarray(self.meta["T_world_camera"], dtype=float)

    def instance_masks(self) -> list[np.ndarray]:
        return [self.masks == k + 1 for k in range(len(self.meta["instances"]))]


def load_split(root: str | Path, split: str = "test") -> list[GroundTruthImage]:
    """The images of one split of a data set written by `write_dataset`."""
    root = Path(root)
    if root.name == "data.yaml" or root.suffix in (".yaml", ".yml"):
        root = root.parent
    img_dir = root / "images" / split
    if not img_dir.is_dir():
        raise UserError(f"{root}: no '{split}' split (expected {img_dir}/)")
    out = []
    for p in sorted(img_dir.glob("*.png")):
        stem = p.stem
        meta_p = root / "meta" / split / f"{stem}.json"
        if not meta_p.exists():
            raise UserError(f"{meta_p}: missing (the data set was not written by takeapart)")
        with Image.open(p) as im:
            rgb = np.asarray(im.convert("RGB"))
        with Image.open(root / "masks" / split / f"{stem}.png") as im:
            masks = np.asarray(im)
        depth = decode_depth_png(root / "depth" / split / f"{stem}.png")
        out.append(GroundTruthImage(stem, p, rgb, depth, masks, json.loads(meta_p.read_text())))
    return out


def _stderr_progress(done: int, total: int) -> None:
    if done == total or done % 25 == 0:
        print(f"rendered {done}/{total}", file=sys.stderr, flush=True)
