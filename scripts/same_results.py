"""Do two runs' results.json agree in everything but wall times?

    python scripts/same_results.py BEFORE/results.json AFTER/results.json [...pairs]

Prints every differing key (a path into the JSON) and exits 1 if any differ. Wall-time keys
(`wall_s`, `loop_wall_s`, `wall_parts_s`, `speedup`, `planning_wall_s`) are left out: they
measure the machine, not the run. Floats must be equal exactly (a reproducible run repeats
bit for bit)."""

from __future__ import annotations

import json
import sys

WALL_KEYS = {"wall_s", "loop_wall_s", "wall_parts_s", "speedup", "planning_wall_s"}


def differences(a, b, path: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            if k in WALL_KEYS:
                continue
            if k not in a or k not in b:
                out.append(f"{path}/{k}: only in {'after' if k in b else 'before'}")
                continue
            out += differences(a[k], b[k], f"{path}/{k}")
        return out
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{path}: {len(a)} items before, {len(b)} after"]
        out = []
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            out += differences(x, y, f"{path}[{i}]")
        return out
    return [] if a == b else [f"{path}: {a!r} before, {b!r} after"]


def main(argv: list[str]) -> int:
    if len(argv) < 2 or len(argv) % 2:
        print(__doc__, file=sys.stderr)
        return 2
    bad = 0
    for before, after in zip(argv[::2], argv[1::2], strict=True):
        with open(before) as f:
            a = json.load(f)
        with open(after) as f:
            b = json.load(f)
        diff = differences(a, b)
        print(f"{before} vs {after}: {'same' if not diff else f'{len(diff)} differences'}")
        for d in diff[:20]:
            print(f"  {d}")
        bad += bool(diff)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
