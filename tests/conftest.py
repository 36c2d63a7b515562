"""Shared test set-up.

OMPL 1.7.0's bindings segfault at interpreter exit in any process that imported
`ompl.base` (shared/STACK.md). After pytest has printed its summary we leave through
`os._exit` with pytest's own exit status, so a green run reads as green.
"""

from __future__ import annotations

import os
import sys

import numpy as np
import pytest

_EXIT_STATUS: list[int] = []


@pytest.hookimpl(trylast=True)
def pytest_sessionfinish(session, exitstatus):
    _EXIT_STATUS.append(int(exitstatus))


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    if "ompl" in sys.modules and _EXIT_STATUS:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(_EXIT_STATUS[-1])


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)
