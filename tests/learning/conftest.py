"""Shared fixtures: one TP-GMM trained on synthetic demonstrations in moving frames."""

from __future__ import annotations

import numpy as np
import pytest

from takeapart.learning.synthetic import synthetic_demos
from takeapart.learning.train import train_tpgmm


@pytest.fixture(scope="session")
def train_demos():
    return synthetic_demos(12, np.random.default_rng(2024), robot="ur10e_1", stage="pick")


@pytest.fixture(scope="session")
def trained(train_demos):
    """(model, BIC table) with K chosen by BIC over 2..8."""
    return train_tpgmm(train_demos, range(2, 9), rng=np.random.default_rng(5))
