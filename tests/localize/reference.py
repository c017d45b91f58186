"""Independent brute-force references for the localization tests (never imported by the package).

Dense sampling of the exact window function plus root polishing with scipy's
scalar brentq: no grid interpolation, no vectorized bracketing.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import brentq

from tactloc.geometry.profile import Profile

DENSE = 60_000


def brute_force_segments(prof: Profile, length: float, theta: float, m: int = DENSE) -> np.ndarray:
    """All crossings of phi_L = theta found by dense sampling, polished by brentq."""
    s = np.linspace(0.0, prof.perimeter, m + 1)
    g = prof.window(s, length) - theta
    idx = np.flatnonzero(np.signbit(g[:-1]) != np.signbit(g[1:]))
    roots = []
    for i in idx:  # reference code: a plain loop is the point
        f = lambda x: float(prof.window(np.array([x]), length)[0] - theta)  # noqa: E731
        roots.append(brentq(f, s[i], s[i + 1], xtol=1e-14, rtol=4 * np.finfo(float).eps))
    out = np.mod(np.array(roots), prof.perimeter)
    return np.sort(out)
