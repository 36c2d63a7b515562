"""The NPZ demonstration format: one file, many demonstrations (layout in
`takeapart.learning.demos`); read with allow_pickle=False.
"""

from __future__ import annotations

import io
import os
import zipfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from takeapart.errors import UserError
from takeapart.fileio import atomic_write_bytes
from takeapart.learning.demo_record import (
    FORMAT,
    FORMAT_VERSION,
    FRAME_NAMES,
    DemoFormatError,
    Demonstration,
    _rename,
    _rewrap,
    joint_columns_of,
)


def save_npz(path: str | os.PathLike[str], demos: Sequence[Demonstration]) -> Path:
    """Write demonstrations to one NPZ file (atomically)."""
    demos = list(demos)
    if not demos:
        raise UserError(f"{path}: no demonstrations to write")
    names = [_rename(d, i) for i, d in enumerate(demos)]
    offsets = np.concatenate([[0], np.cumsum([d.n_samples for d in demos])]).astype(np.int64)
    arrays = {
        "format": np.array(FORMAT),
        "version": np.array(FORMAT_VERSION, dtype=np.int64),
        "names": np.array(names, dtype=str),
        "robots": np.array([d.robot for d in demos], dtype=str),
        "stages": np.array([d.stage for d in demos], dtype=str),
        "offsets": offsets,
        "t": np.concatenate([d.t for d in demos]),
        "T_base_ee": np.concatenate([d.T_base_ee for d in demos]),
    }
    for f in FRAME_NAMES:
        arrays[f"T_base_{f}"] = np.stack([getattr(d, f"T_base_{f}") for d in demos])
    if joint_columns_of(path, demos):
        arrays["q"] = np.concatenate([d.q for d in demos])
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return atomic_write_bytes(path, buf.getvalue())


def load_npz(path: str | os.PathLike[str]) -> list[Demonstration]:
    """Read the demonstrations of an NPZ file (format in the module docstring)."""
    path = Path(path)
    src = str(path)
    if not path.is_file():
        raise DemoFormatError(src, "file", "does not exist or is not a file")
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as exc:
        raise DemoFormatError(
            src, "file", f"not a readable NPZ archive (truncated or corrupt?): {exc}"
        ) from exc

    def get(key: str) -> np.ndarray:
        if key not in data:
            raise DemoFormatError(src, key, f"missing (the file has {sorted(data)})")
        return data[key]

    fmt = get("format")
    if fmt.shape != () or str(fmt) != FORMAT:
        raise DemoFormatError(src, "format", f"expected '{FORMAT}', got {fmt!r}")
    version = get("version")
    if version.shape != () or not np.issubdtype(version.dtype, np.integer):
        raise DemoFormatError(src, "version", f"expected an integer, got {version!r}")
    if int(version) != FORMAT_VERSION:
        raise DemoFormatError(
            src, "version", f"format version {int(version)}, this reader knows {FORMAT_VERSION}"
        )
    names, robots, stages = get("names"), get("robots"), get("stages")
    offsets = get("offsets")
    m = names.shape[0] if names.ndim == 1 else -1
    for key, arr in (("names", names), ("robots", robots), ("stages", stages)):
        if arr.ndim != 1 or arr.dtype.kind != "U" or arr.shape[0] != m:
            raise DemoFormatError(src, key, f"expected ({m},) strings, got {arr.dtype} "
                                  f"{arr.shape}")
    if m < 1:
        raise DemoFormatError(src, "names", "the file holds no demonstrations")
    if (offsets.shape != (m + 1,) or not np.issubdtype(offsets.dtype, np.integer)
            or offsets[0] != 0 or np.any(np.diff(offsets) < 0)):
        raise DemoFormatError(src, "offsets", f"expected ({m + 1},) non-decreasing integers "
                              f"from 0, got {offsets.dtype} {offsets.shape}")
    t, T = get("t"), get("T_base_ee")
    s = int(offsets[-1])
    if t.shape != (s,):
        raise DemoFormatError(src, "t", f"expected shape ({s},) (offsets[-1]), got {t.shape}")
    if T.shape != (s, 4, 4):
        raise DemoFormatError(src, "T_base_ee", f"expected shape ({s}, 4, 4), got {T.shape}")
    q = data.get("q")
    if q is not None and (q.shape != (s, 6) or not np.issubdtype(q.dtype, np.floating)):
        raise DemoFormatError(src, "q", f"expected ({s}, 6) floats, got {q.dtype} {q.shape}")
    frames = {}
    for f in FRAME_NAMES:
        F = get(f"T_base_{f}")
        if F.shape != (m, 4, 4):
            raise DemoFormatError(src, f"T_base_{f}", f"expected shape ({m}, 4, 4), got "
                                  f"{F.shape}")
        frames[f] = F
    demos = []
    for i in range(m):
        a, b = int(offsets[i]), int(offsets[i + 1])
        name = str(names[i])
        try:
            demos.append(Demonstration(
                str(robots[i]), str(stages[i]), t[a:b], T[a:b],
                frames["start"][i], frames["goal"][i], frames["obstacle"][i], name,
                None if q is None else q[a:b],
            ))
        except DemoFormatError as exc:
            raise _rewrap(path, name, exc) from None
    return demos
