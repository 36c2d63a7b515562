"""Trial statistics: mean ± standard deviation and Welch's two-sided t-test (the paper's
Table II: "a two-sided Welch t-test on the 5 trial aggregates").

The sign convention is the paper's: t > 0 when the default planner's mean is the larger
(t = 24.28 for path length, 48.8 m default against 17.9 m GMM-informed).
"""

from __future__ import annotations

import math

import numpy as np
from scipy import special


def summary(values) -> dict:
    """mean, sample standard deviation (ddof 1; 0 for one value) and the values."""
    v = [float(x) for x in values if x is not None and math.isfinite(float(x))]
    if not v:
        return {"mean": None, "std": None, "n": 0, "values": []}
    a = np.asarray(v)
    return {
        "mean": float(a.mean()),
        "std": float(a.std(ddof=1)) if len(a) > 1 else 0.0,
        "n": len(a),
        "values": v,
    }


def welch(default, informed) -> dict:
    """Welch's two-sided t-test, default against GMM-informed: t, p and the degrees of
    freedom (Welch-Satterthwaite). t and p are None when either side has fewer than two
    values or both have zero variance (the test is undefined)."""
    a = np.asarray([float(x) for x in default if x is not None], float)
    b = np.asarray([float(x) for x in informed if x is not None], float)
    a, b = a[np.isfinite(a)], b[np.isfinite(b)]
    if len(a) < 2 or len(b) < 2:
        return {"t": None, "p": None, "df": None}
    va, vb = a.var(ddof=1) / len(a), b.var(ddof=1) / len(b)
    scale = max(float(np.abs(a).max()), float(np.abs(b).max()), 1e-300)
    if va + vb <= (1e-12 * scale) ** 2:  # both constant (to rounding)
        return {"t": None, "p": None, "df": None}
    # scipy.stats.ttest_ind(a, b, equal_var=False) computes the same, but warns when one
    # side is constant to rounding (a deterministic planner), where the test is well defined
    t = (a.mean() - b.mean()) / np.sqrt(va + vb)
    df = (va + vb) ** 2 / (va**2 / (len(a) - 1) + vb**2 / (len(b) - 1))
    p = 2.0 * special.stdtr(df, -abs(t))
    return {"t": float(t), "p": float(p), "df": float(df)}
