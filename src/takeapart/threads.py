"""The BLAS thread counts every process of takeapart runs with: one, unless the environment
says otherwise.

One place for both the command line (`cli.main`) and each sweep trial's process
(`experiments.sweep.TRIAL_ENV`), so that a command runs its numpy as a sweep's trials do. The
loop's matrices are small: on 2 busy cores OpenBLAS's threads only wait for onnxruntime's and
each other (the detector's 5 x 32 by 32 x 5120 mask product took 5-23 ms with them, 0.15 ms
without). The default job's results are the same either way (tests/runtime/
test_same_results.py passes under both). Imports nothing: it must run before numpy is first
imported.
"""

from __future__ import annotations

import os

BLAS_THREADS = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def single_threaded_blas(env: dict[str, str] | os._Environ = os.environ) -> None:
    """Default the BLAS thread counts to one; must run before numpy is first imported."""
    for k, v in BLAS_THREADS.items():
        env.setdefault(k, v)
