"""Run every benchmark group and write the figures to benchmarks/bench-<UTC time>.json."""

from __future__ import annotations

import datetime as dt
import subprocess
import sys
from pathlib import Path


def main() -> int:
    here = Path(__file__).resolve().parent
    stamp = dt.datetime.now(dt.UTC).strftime("%Y%m%dT%H%M%SZ")
    out = here / f"bench-{stamp}.json"
    exe = Path(sys.executable).with_name("takeapart")
    res = subprocess.run(
        [str(exe), "bench", "--json", *sys.argv[1:]], capture_output=True, text=True
    )
    if res.returncode != 0:
        sys.stderr.write(res.stderr)
        return res.returncode
    out.write_text(res.stdout)
    print(out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
