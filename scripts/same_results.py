"""Do two runs' results.json agree in everything but wall times?

    python scripts/same_results.py BEFORE/results.json AFTER/results.json [...pairs]

Prints every differing key (a path into the JSON) and exits 1 if any differ. Wall-time keys
(`wall_s`, `loop_wall_s`, `wall_parts_s`, `speedup`, `planning_wall_s`) are left out: they
measure the machine, not the run. Floats must be equal exactly (a reproducible run repeats
bit for bit)."""

from __future__ import annotations

import json
import sys

from takeapart.bench.loop import differences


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
