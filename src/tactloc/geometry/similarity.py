"""Whether two outlines are the same up to a rigid motion, a scale, or a change of start.

Outlines are compared by their curvature as a function of the fraction of the
perimeter travelled, :math:`\\hat\\kappa(x) = P\\,\\kappa(x P)`: equal (up to a
cyclic shift of x, the start point) exactly when the outlines are similar
(congruent after scaling by the ratio of perimeters). Scaling the object by
(1 + a) gives the readings of finger radii r / (1 + a), so with a fitted radius
two such outlines cannot be told apart by rolling unless the radius prior is
narrow.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tactloc._types import FloatArray
from tactloc.geometry.profile import Profile

__all__ = ["CONGRUENT_SCALE", "SIMILARITY_TOLERANCE", "Similarity", "similarity"]

#: Normalized curvatures agreeing to this fraction of their largest magnitude
#: count as equal (sampling and spline fits of one drawing agree far better;
#: outlines that differ visibly do not).
SIMILARITY_TOLERANCE = 1e-4
#: Samples of the normalized curvature compared.
SAMPLES = 2048
#: Perimeter ratios within this of 1 are one size (congruent): the profiles of one outline,
#: however drawn or mirrored, agree in perimeter to ~1e-14, and a part scaled by 1e-9 is
#: a tenth of a nanometre on 10 cm.
CONGRUENT_SCALE = 1e-9


@dataclass(frozen=True)
class Similarity:
    """``b`` is ``a`` scaled by ``scale`` (perimeter ratio P_b / P_a), its start point
    ``shift`` (fraction of the perimeter) along ``a`` from ``a``'s."""

    scale: float
    shift: float

    @property
    def congruent(self) -> bool:
        """The same size: the same outline (drawn from another start point, or twice)."""
        return abs(self.scale - 1.0) <= CONGRUENT_SCALE


def _normalized(profile: Profile, x: FloatArray) -> FloatArray:
    p = profile.perimeter
    return np.asarray(profile.curvature(np.mod(x, 1.0) * p) * p, dtype=float)


def similarity(
    a: Profile, b: Profile, tolerance: float = SIMILARITY_TOLERANCE
) -> Similarity | None:
    """How ``b`` is a scaled copy of ``a`` (see the module docstring), or None when it is not.

    The shift is found by circular cross-correlation of the normalized curvatures
    on :data:`SAMPLES` points, refined by a parabola through the peak, and then
    checked exactly: every sample must agree within ``tolerance`` of the largest
    normalized curvature.
    """
    x = (np.arange(SAMPLES) + 0.5) / SAMPLES
    ka = _normalized(a, x)
    kb = _normalized(b, x)
    scale = max(float(np.max(np.abs(ka))), 1e-300)
    if float(np.ptp(ka)) <= tolerance * scale:  # circles: any shift
        ok = float(np.max(np.abs(kb - ka))) <= tolerance * scale
        return Similarity(b.perimeter / a.perimeter, 0.0) if ok else None
    corr = np.fft.irfft(np.conj(np.fft.rfft(ka - ka.mean())) * np.fft.rfft(kb - kb.mean()), SAMPLES)
    k = int(np.argmax(corr))
    c0, c1, c2 = corr[(k - 1) % SAMPLES], corr[k], corr[(k + 1) % SAMPLES]
    den = c0 - 2 * c1 + c2
    frac = 0.5 * (c0 - c2) / den if den < 0 else 0.0
    # kb(x) = ka(x + d), so b's start lies a fraction d along a from a's start
    d = ((k + frac) / SAMPLES) % 1.0
    for shift in (-d, d):  # the sign convention of the correlation, checked exactly
        off = float(np.max(np.abs(_normalized(a, x - shift) - kb)))
        if off <= tolerance * scale:
            return Similarity(b.perimeter / a.perimeter, float(np.mod(-shift, 1.0)))
    return None
