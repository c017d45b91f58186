r"""Two-finger continua: contacts on straight edges (or arcs) that the readings cannot place.

Rolling along a piece of constant curvature (a straight edge; an arc, when
the fit has an offset that absorbs the tangent's turn) tells nothing of where
on the piece the contact is. A two-finger fit there has an unbounded
covariance in that direction, and stands for a continuum of equally good
pairs:

* one contact free along its piece, the other fixed by the curved part it
  rolls on: a one-parameter family (``dimension`` 1), its two end pairs the
  contacts when the free one is at either end of its piece;
* both free (two edges): a box (``dimension`` 2), each contact anywhere along
  its range independently (the readings relate the fingers only through the
  tangent angles' difference, constant on two edges);
* both on arcs with the offset known (calibrated angles): shifts along the
  valley kappa_0 ds = kappa_1 dsigma keep psi(s) - psi(sigma); a one-parameter
  family along the covariance's major axis, ending where a contact leaves
  its piece.

Each free contact reports the range of its starts and of its ends
(``s_start_range``, ``s_end_range``, as one-finger continua do); the
candidate its :class:`Family`. Candidates that stand for the same continuum
(fits stopped at different places along one flat valley) are merged.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from tactloc._types import FloatArray
from tactloc.geometry.features import constant_pieces
from tactloc.geometry.periodic import cyclic_difference
from tactloc.geometry.profile import Profile
from tactloc.localize.readings import Readings
from tactloc.localize.result import Candidate, Family

__all__ = ["FREE_FRACTION", "INSIDE_FRACTION", "pair_continua", "piece_seeds"]

#: A contact is free along its piece when its sigma exceeds this fraction of the
#: piece's slack (its length less the roll): the readings do not place it there.
FREE_FRACTION = 0.25
#: A roll lies on a piece when at least this fraction of it does (a fit stopped
#: anywhere along the flat valley may overhang the piece's end a little).
INSIDE_FRACTION = 0.8


def piece_seeds(profile: Profile, readings: Readings) -> FloatArray:
    """Fit seeds (S, 2) in the pair search's coordinates (each finger's ``s + r u``):
    one per pair of constant-curvature pieces, one for each finger, long enough for that
    finger's roll, with the roll centred on the piece; (0, 2) when the outline has none.

    Rolling only along such pieces leaves the readings a flat valley of equally good
    pairs (a continuum) that seeds from a few instants' equations find only in part
    (seen on the plate: one of the four antiparallel edge pairs, or none).
    """
    edges, arcs = constant_pieces(profile)
    pieces = [(a, b) for a, b in edges] + [(a, b) for a, b, _ in arcs]
    if not pieces:
        return np.empty((0, 2))
    per_finger = []
    for i in range(2):
        ru = readings.radii[i] * readings.u[i]
        extent = float(np.ptp(ru))
        # the path is s_k = ref - r u_k: centred on the piece when ref - mid(r u) = mid(piece)
        mid_ru = 0.5 * (float(np.max(ru)) + float(np.min(ru)))
        per_finger.append([0.5 * (a + b) + mid_ru for a, b in pieces if b - a >= extent])
    if not per_finger[0] or not per_finger[1]:
        return np.empty((0, 2))
    grid = np.array(np.meshgrid(per_finger[0], per_finger[1], indexing="ij"))
    return np.asarray(grid.reshape(2, -1).T, dtype=float)


def _piece_of(
    pieces: list[tuple[float, float, float]], lo: float, length: float, p: float
) -> tuple[float, float, float] | None:
    """The constant piece (a, b, kappa) holding most of the roll [lo, lo + length]
    (cyclic), if any."""
    for a, b, kappa in pieces:  # a handful
        start = a + float(np.mod(lo - a, p))  # lo moved into [a, a + P)
        if start - p >= a - length:
            start -= p
        overlap = min(b, start + length) - max(a, start)
        if overlap >= INSIDE_FRACTION * max(length, 1e-300) and b - a >= length:
            return a, b, kappa
    return None


def pair_continua(profile: Profile, candidates: list[Candidate]) -> list[Candidate]:
    """The candidates with the contacts the readings cannot place made continua (see the
    module docstring); duplicates of one continuum merged (the best chi2 kept)."""
    edges, arcs = constant_pieces(profile)
    pieces = [(a, b, 0.0) for a, b in edges] + list(arcs)
    if not pieces:
        return candidates
    out: list[Candidate] = []
    keys: list[tuple[object, ...]] = []
    for c in candidates:
        if len(c.contacts) != 2 or not c.feasible:
            out.append(c)
            keys.append(())
            continue
        made = _continuum(profile, pieces, c)
        if made is None:
            out.append(c)
            keys.append(())
            continue
        cand, key = made
        same = [i for i, k in enumerate(keys) if k == key]
        if same:
            if cand.chi2 < out[same[0]].chi2:
                out[same[0]] = cand
            continue
        out.append(cand)
        keys.append(key)
    return _absorbed(profile, out)


#: A point candidate within this many of its sigmas of a family (and every fixed
#: contact within this many combined sigmas) is a fit stopped at the family's edge.
ABSORB_SIGMAS = 3.0


def _absorbed(profile: Profile, cands: list[Candidate]) -> list[Candidate]:
    """Without the point candidates that lie on a family: a fit in a flat valley that
    settled where the edge meets a fillet (the valley's end), with a linearized sigma
    that the flat valley beside it belies (cf. one finger's continua)."""
    p = profile.perimeter
    families = [c for c in cands if c.family is not None]
    if not families:
        return cands

    def on(c: Candidate, f: Candidate) -> bool:
        for kc, kf in zip(c.contacts, f.contacts, strict=True):
            reach = ABSORB_SIGMAS * kc.sigma_s if math.isfinite(kc.sigma_s) else math.inf
            if kf.s_end_range is not None:
                lo, hi = kf.s_end_range
                d = float(np.mod(kc.s_end - lo, p))
                if not (d <= hi - lo + reach or p - d <= reach):
                    return False
            elif abs(float(cyclic_difference(kc.s_end, kf.s_end, p))) > reach + (
                ABSORB_SIGMAS * kf.sigma_s
            ):
                return False
        return True

    return [
        c for c in cands
        if c.family is not None or not any(on(c, f) for f in families)
    ]  # fmt: skip


def _continuum(
    profile: Profile, pieces: list[tuple[float, float, float]], c: Candidate
) -> tuple[Candidate, tuple[object, ...]] | None:
    p = profile.perimeter
    spans = []  # per contact: (lo, length, forward)
    for k in c.contacts:
        delta = float(cyclic_difference(k.s_end, k.s_start, p))
        lo = k.s_start if delta >= 0 else k.s_end
        spans.append((lo, abs(delta), delta >= 0))
    held = [_piece_of(pieces, lo, ln, p) for lo, ln, _ in spans]
    free = []
    for k, piece, (_, ln, _) in zip(c.contacts, held, spans, strict=True):
        slack = (piece[1] - piece[0] - ln) if piece is not None else 0.0
        # on a straight edge nothing in the readings places the roll (a fit's finite
        # sigma there comes from where it stopped: at the edge's end, where the fillet
        # begins); on an arc the offset, when known, may (then the sigma says so)
        free.append(
            piece is not None
            and slack > 0
            and (
                piece[2] == 0.0 or not math.isfinite(k.sigma_s) or k.sigma_s > FREE_FRACTION * slack
            )
        )
    if not any(free):
        return None
    cov = np.asarray(c.covariance, dtype=float) if c.covariance is not None else None
    # (two straight edges leave psi(s0) - psi(s1) constant wherever both contacts are on
    # them: the readings do not couple the two, whatever the covariance of a fit that
    # stopped where one path reaches a fillet says)
    straight = all(h is not None and h[2] == 0.0 for h in held)
    coupled = (
        all(free)
        and not straight
        and cov is not None
        and bool(np.all(np.isfinite(cov)))
        and _rank_one(cov)
    )
    contacts = list(c.contacts)
    ranges: list[tuple[float, float] | None] = [None, None]
    for i, k in enumerate(c.contacts):
        if not free[i]:
            continue
        a, b, _ = held[i]  # type: ignore[misc]
        _, ln, forward = spans[i]
        start_lo, start_hi = (a, b - ln) if forward else (a + ln, b)
        ranges[i] = (start_lo, start_hi)
        shift = float(cyclic_difference(k.s_end, k.s_start, p))
        contacts[i] = dataclasses.replace(
            k,
            sigma_s=math.inf,
            s_start_range=(
                float(profile.wrap(start_lo)),
                float(profile.wrap(start_lo)) + start_hi - start_lo,
            ),
            s_end_range=(
                float(profile.wrap(start_lo + shift)),
                float(profile.wrap(start_lo + shift)) + start_hi - start_lo,
            ),
        )
    if all(free) and not coupled:
        family = Family(2, None)
    elif all(free):
        family = _along_valley(profile, c, cov, ranges)  # type: ignore[arg-type]
    else:
        i = free.index(True)
        j = 1 - i
        end_shift = [float(cyclic_difference(k.s_end, k.s_start, p)) for k in c.contacts]
        r = ranges[i]
        assert r is not None
        pair_lo, pair_hi = [0.0, 0.0], [0.0, 0.0]
        pair_lo[i] = float(profile.wrap(r[0] + end_shift[i]))
        pair_hi[i] = float(profile.wrap(r[1] + end_shift[i]))
        pair_lo[j] = pair_hi[j] = c.contacts[j].s_end
        family = Family(1, ((pair_lo[0], pair_lo[1]), (pair_hi[0], pair_hi[1])))
    # one continuum: the same pieces for the free contacts, the same place for a fixed one
    key = tuple(
        held[i] if free[i] else ("at", round(c.contacts[i].s_end / (1e-3 * p))) for i in range(2)
    )
    cand = dataclasses.replace(c, contacts=tuple(contacts), family=family, fitted=None)
    return cand, key


def _rank_one(cov: np.ndarray) -> bool:
    """Whether the 2x2 covariance is long in one direction only (a valley, not a plain)."""
    w = np.linalg.eigvalsh(cov)
    return bool(w[1] > 0 and w[0] <= 1e-6 * w[1])


def _along_valley(
    profile: Profile,
    c: Candidate,
    cov: np.ndarray,
    ranges: list[tuple[float, float] | None],
) -> Family:
    """The one-parameter family along the covariance's major axis v: the shifts t v that
    keep both contacts' starts within their ranges; its end pairs (current contacts)."""
    p = profile.perimeter
    _, vecs = np.linalg.eigh(cov)
    v = vecs[:, 1]
    lo_t, hi_t = -math.inf, math.inf
    for i, k in enumerate(c.contacts):
        r = ranges[i]
        if r is None or abs(v[i]) < 1e-12:
            continue
        d0 = float(cyclic_difference(r[0], k.s_start, p))
        d1 = d0 + (r[1] - r[0])
        t0, t1 = sorted((d0 / v[i], d1 / v[i]))
        lo_t, hi_t = max(lo_t, t0), min(hi_t, t1)
    if not lo_t <= hi_t:
        lo_t = hi_t = 0.0
    ends = []
    for t in (lo_t, hi_t):
        ends.append(
            tuple(float(profile.wrap(k.s_end + t * v[i])) for i, k in enumerate(c.contacts))
        )
    return Family(1, (ends[0], ends[1]))  # type: ignore[arg-type]
