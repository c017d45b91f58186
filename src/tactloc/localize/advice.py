r"""Active touch: the shortest further roll after which the candidates are told apart.

A roll is commanded as a contact arc length L on the object: the robot rolls
until the finger's u has changed by :math:`-L/r`, which is the same for every
candidate (the finger's own rotation is not: it depends on the curvature it
rolls over, :math:`\Delta\theta_F - \Delta\theta_B = \Phi(e, e + L) + L/r`).

**When candidates count as told apart.** Take candidate i as the truth. The
roll adds readings at the log's own rate and speed, whose observable is, for one
finger, :math:`y = \psi(e + \delta_s + (1 + \epsilon)\ell) + C` along the
roll's arc length :math:`\ell` from the current contact e (two fingers on a
free object: finger 0's minus finger 1's, the object's rotation cancelling).
Candidate j is refitted to *all* the readings, old and new: to first order its
chi2 grows by the weighted distance between the two predictions, minimized
over j's own nuisance parameters (its contacts' shifts :math:`\delta_s`, its
offset C, and each calibration the localization fitted within its prior:
effective radius, contact-angle gain, latency):

.. math::

    D = \min_p\ \sum_k w_k (y_{i,k} - y_{j,k} - A_k p)^2 + p^T \Sigma^{-1} p
      = \delta^T W \delta - b^T (A^T W A + \Sigma^{-1})^{-1} b,

summed over the readings the localization used (rows standing for them along
its roll) and the new ones. The old readings are what keeps j from absorbing
the difference by sliding or turning. The acceptance test lets j gain
:math:`A = \chi^2_{lim}(\nu + n) - \chi^2_i - n` over the truth's own chi2
and still pass (the localization's own limit,
:func:`~tactloc.localize.result.acceptance_limit`, at the new degrees of
freedom; n new readings). The separation, in noise sigmas, is

.. math::

    z = (\sqrt{D} - \sqrt{A}) / \sqrt{f}

(f: the correlated-noise inflation of the candidate's residuals): how far
beyond what the test allows the two candidates' predicted readings lie. A pair
counts as told apart when z reaches ``separation``, for the truth at its fitted
contact and :data:`TRUTH_SIGMAS` of its sigma either side (its own
uncertainty; variants beyond the linear range pulled in, :func:`_variant_sigma`). A
rejected candidate is tried at many positions around it (see :func:`_probes`): its refit
may slide beyond the reach of the linearization; with two fingers the rivals still in the
way at a prefix are refitted non-linearly (:func:`_refitted`), and one that ends on the
truth is the truth.
The roll must also leave every candidate, were it the truth, narrower than the
too-little-information refusal's ``max_candidates`` distinct locations.

**Candidates.** A point candidate is one minimum of the fit: its sigma is
the truth's uncertainty (the variants above), not an ambiguity. A continuum (an
arc or straight edge, or a contact no reading pins down) is represented by
points :data:`~tactloc.localize.run.DISTINCT_FRACTION` of the perimeter apart
along its interval: rolling must also tell those apart (the roll leaves the
arc). Candidates closer than that for every finger count as one location.
Candidates related by a rotational symmetry of the outline
(:func:`symmetry_of`: :math:`\kappa(s + D) = \kappa(s)` for all s; two fingers:
both contacts shifted by the same D) give the same readings whatever the roll:
they are reported as ``indistinguishable`` with D, not as a roll to make. With
two fingers whose angle offset is fitted (angles not calibrated), each contact
may be shifted by its own multiple of D: :math:`\psi(s + D) = \psi(s) + 2\pi/m`,
so a shift of one contact changes the observed difference by a constant, which
the fitted offset absorbs (:attr:`Symmetry.independent`).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tactloc import defaults
from tactloc._types import FloatArray
from tactloc.errors import ParameterError
from tactloc.geometry.periodic import cyclic_difference
from tactloc.geometry.profile import Profile
from tactloc.localize.noise import (
    SAMPLES,
    Factors,
    pair_theta_sigma,
    pair_variance,
    reading_variance,
    theta_sigma,
)
from tactloc.localize.pipeline import SAME_MINIMUM_POINTS, SAME_MINIMUM_RISE, SAME_MINIMUM_SIGMAS
from tactloc.localize.result import CHI2_QUANTILE, Localization

__all__ = [
    "DIRECTIONS",
    "SEPARATION",
    "Advice",
    "CandidatePair",
    "FingerRoll",
    "RollOption",
    "Symmetry",
    "next_roll",
    "next_roll_among",
    "symmetry_of",
]

#: Default margin (noise sigmas) by which every other candidate's predicted
#: readings must lie beyond what the acceptance test allows (the issue's 5).
SEPARATION = defaults.SEPARATION
#: Rows standing for the readings already taken (spread along the log's roll):
#: enough to resolve the curvature the log rolled over at the profile's
#: smoothness, few enough that thousands of pairs stay cheap.
OLD_ROWS = 32
#: Rows over the longest roll considered: the advised length is resolved to
#: ``max_roll / NEW_ROWS`` at first, then (:data:`PASSES`) to 2 / NEW_ROWS of its
#: own length.
NEW_ROWS = 96
#: Directions in the (L0, L1) plane tried with two fingers (the axes and the
#: diagonals, both signs).
DIRECTIONS = 8
#: Most representative points (continua cut into points):
#: the pairs grow with its square.
MAX_POINTS = 160
#: Curvatures agreeing to this fraction of the largest |kappa| count as equal
#: when looking for a rotational symmetry (splines and analytic curves agree to
#: ~1e-10; a drawn copy that is only nearly symmetric is not taken for symmetric).
SYMMETRY_TOLERANCE = 1e-6
#: Highest order of rotational symmetry looked for (P/m shifts, m = 2 ...).
MAX_SYMMETRY_ORDER = 64
#: Two candidates are symmetry twins when one lies within their 3 sigma of an image of
#: the other, but never farther than this fraction of the symmetry's shift from it.
TWIN_FRACTION = 0.25
#: Added to the unit diagonal of the equilibrated information matrix before
#: inverting: a parameter the readings do not determine (the shift along an arc
#: of constant curvature, where it and the offset are one) is left at its prior.
RIDGE = 1e-9
#: The truth is also tried this many of its sigmas either side of its fitted
#: contact (its own uncertainty).
TRUTH_SIGMAS = 1.0
#: Pairs evaluated at once (memory: ~pairs x rows x parameters floats).
PAIR_CHUNK = 512
#: Rolling speed (m/s) assumed when the log did not roll at all (no speed to copy).
FALLBACK_SPEED = 0.01
#: Two fingers: a roll must keep the disks this fraction of r0 + r1 apart beyond
#: touching, for every candidate, on the schedule the advice states (both at once,
#: each contact at its log speed): the margin for a candidate known only to its
#: sigma and a hand that does not keep the schedule exactly (checking every skew of
#: even 5 % of a long roll forbade most rolls that tell candidates apart: 2 of 4
#: cam trials left without one); never more than half of the clearance a
#: candidate has now.
DISK_CLEARANCE = 0.2
#: Instants of each roll's schedule at which the disks are checked.
MEET_SAMPLES = 2 * NEW_ROWS
#: With the hand's disk-centre distance given (``disk_gap``): a candidate whose own
#: distance differs from it by more than this fraction of r0 + r1 (plus 3 sigma of
#: its contacts' positions) cannot be the truth, and its disks are not checked.
DISK_GAP_TOLERANCE = 0.25


@dataclass(frozen=True)
class Symmetry:
    """The outline's rotational symmetry: shifts of ``k * shift`` (k = 1 ... order - 1)
    map its curvature onto itself. ``order`` 1: none; 0: every shift (a circle).

    ``independent``: the contacts of several fingers may be shifted by different
    multiples of ``shift`` and still give the same readings (two fingers whose
    angle offset is fitted: one contact's shift adds 2 pi k / m to the observed
    difference, and the offset absorbs it); otherwise every finger's shift is
    the same.
    """

    order: int
    shift: float
    independent: bool = False

    def shifts(self, perimeter: float) -> FloatArray:
        """The nonzero arc-length shifts D (m) of the symmetry (none for a circle: any)."""
        if self.order <= 1:
            return np.zeros(0)
        return np.arange(1, self.order, dtype=float) * (perimeter / self.order)

    def vectors(self, perimeter: float, fingers: int) -> FloatArray:
        """Every shift of the contacts the symmetry allows, shape (k, fingers), metres; the
        first row is no shift (none else for a circle: any shift, see :func:`_pairs`)."""
        one = np.r_[0.0, self.shifts(perimeter)]
        if not self.independent or fingers == 1:
            return np.repeat(one[:, None], fingers, axis=1)
        grids = np.meshgrid(*([one] * fingers), indexing="ij")
        return np.stack([g.ravel() for g in grids], axis=1)


@dataclass(frozen=True)
class FingerRoll:
    """One finger's part of a roll.

    Attributes
    ----------
    finger : int
    length : float
        Contact arc length on the object, metres; positive rolls forward
        (increasing s), negative backward.
    delta_u : float
        The change of u that marks the roll's end, :math:`-L / r` (rad).
    finger_rotation : tuple of float
        Per candidate considered (:attr:`Advice.candidates`), the finger's
        rotation the roll takes, :math:`\\Phi(e, e + L) + L/r` (rad; relative to
        the object when it is free).
    """

    finger: int
    length: float
    delta_u: float
    finger_rotation: tuple[float, ...]

    @property
    def direction(self) -> str:
        """``forward`` (increasing s) or ``backward``."""
        return "forward" if self.length >= 0 else "backward"


@dataclass(frozen=True)
class RollOption:
    """A roll and how well it tells the candidates apart.

    Attributes
    ----------
    rolls : tuple of FingerRoll
        The fingers that roll (both at once, at the log's speeds, for a
        two-finger option).
    min_separation_sigma : float
        The smallest separation (in sigma) over the pairs to tell apart
        (-inf when the disks would meet at once).
    separates_all : bool
        Whether every pair reaches the advice's ``separation``.
    disks_meet : bool
        Two fingers: whether rolling along this direction (both at once, each
        contact at its log speed) would bring the two disks together for some
        candidate before ``max_roll`` (only the rolls short of that were
        considered).
    """

    rolls: tuple[FingerRoll, ...]
    min_separation_sigma: float
    separates_all: bool
    #: two fingers: the roll is cut where the two disks would come within
    #: :data:`DISK_CLEARANCE` of meeting for some candidate (rolling farther along
    #: this direction is not offered)
    disks_meet: bool = False

    @property
    def finger(self) -> int | str:
        """The finger that rolls, or ``"both"``."""
        return self.rolls[0].finger if len(self.rolls) == 1 else "both"

    @property
    def total_length(self) -> float:
        """Sum of the fingers' |L|, metres."""
        return float(sum(abs(r.length) for r in self.rolls))


@dataclass(frozen=True)
class CandidatePair:
    """Two candidates (indices in the localization's ranked list; the same index twice for
    positions along one continuum) that no roll considered tells apart.

    ``reason`` is ``indistinguishable`` (a rotational symmetry of the outline
    maps one onto the other: ``shift`` is its D, metres) or ``not_separated``
    (no roll up to ``max_roll`` reaches the separation: ``separation_sigma`` is
    the best reached).
    """

    candidates: tuple[int, int]
    reason: str
    shift: float | None = None
    separation_sigma: float | None = None
    #: with several outlines (:func:`next_roll_among`): each candidate's outline
    shapes: tuple[int, int] | None = None
    #: ``indistinguishable``: each finger's own shift (m, from the first candidate to the
    #: second); they differ only when the symmetry is :attr:`Symmetry.independent`
    finger_shifts: tuple[float, ...] | None = None


@dataclass(frozen=True)
class Advice:
    """Which roll to make next (see the module docstring and ``docs/active-touch.md``).

    Attributes
    ----------
    separation : float
        The margin asked for, in sigma.
    sigma_theta : float
        1-sigma noise of one finger's total curvature between two readings (rad;
        two fingers: of their difference).
    max_roll : float
        The longest roll considered per finger, metres.
    candidates : tuple of int
        The candidates considered (the feasible ones; indices in the ranked list).
    candidate_ends : tuple of tuple of float
        Each one's current contact per finger (m; a continuum's fitted one).
    options : tuple of RollOption
        The separating options, shortest total first, then the others, best
        separation first.
    best_single_finger : RollOption or None
        With two fingers, the best option in which only one finger rolls.
    unseparated : tuple of CandidatePair
        Pairs no option separates, and why.
    symmetry : Symmetry
    notes : tuple of str
    """

    separation: float
    sigma_theta: float
    max_roll: float
    candidates: tuple[int, ...]
    candidate_ends: tuple[tuple[float, ...], ...]
    options: tuple[RollOption, ...]
    best_single_finger: RollOption | None
    unseparated: tuple[CandidatePair, ...]
    symmetry: Symmetry
    notes: tuple[str, ...] = ()
    #: with several outlines (:func:`next_roll_among`): each considered candidate's outline
    candidate_shapes: tuple[int, ...] = ()
    #: two fingers: the hand's disk-centre distance the disk check used (m), if given
    disk_gap: float | None = None

    @property
    def needed(self) -> bool:
        """Whether any candidates remain to be told apart by rolling (options were sought)."""
        return bool(self.options)

    @property
    def best(self) -> RollOption | None:
        """The shortest option that separates every pair that can be, or None."""
        return next((o for o in self.options if o.separates_all), None)

    def summary(self) -> str:
        """One phrase: what to roll (for messages)."""
        best = self.best
        twins = [p for p in self.unseparated if p.reason == "indistinguishable"]
        shifts = sorted({round(1000 * (p.shift or 0.0), 4) for p in twins})
        related = (
            f"{len(twins)} pair{'s' if len(twins) > 1 else ''} of candidates related by the "
            f"outline's rotational symmetry (D = {', '.join(f'{d:.4g}' for d in shifts)} mm)"
        )
        if not self.needed:
            if twins:
                return f"no roll tells them apart: {related}"
            return "no roll is needed: the candidates are told apart already"
        tail = f"; {related} stay indistinguishable" if twins else ""
        if best is None:
            top = max(o.min_separation_sigma for o in self.options)
            meet = any(o.disks_meet for o in self.options)
            reached = f"at best {top:.3g}" if math.isfinite(top) else "none reaches it"
            return (
                f"no roll of up to {1000 * self.max_roll:.4g} mm per finger tells them apart at "
                f"{self.separation:g} sigma ({reached}"
                f"{'; farther, the two disks would meet' if meet else ''}){tail}"
            )
        parts = [
            f"finger {r.finger} {r.direction} {1000 * abs(r.length):.3g} mm (until u has changed "
            f"by {r.delta_u:+.3g} rad)"
            for r in best.rolls
        ]
        return "roll " + " and ".join(parts) + " to tell them apart" + tail


def symmetry_of(profile: Profile, tolerance: float = SYMMETRY_TOLERANCE) -> Symmetry:
    """The rotational symmetry of the outline, found from its curvature (not its name).

    Shift D = P/m is a symmetry when :math:`|\\kappa(s + D) - \\kappa(s)|` stays within
    ``tolerance`` times the largest |kappa| at every grid point; the symmetry's
    order is the largest such m up to :data:`MAX_SYMMETRY_ORDER` (a circle,
    constant curvature: order 0, every shift).
    """
    kappa = profile.kappa
    scale = max(float(np.max(np.abs(kappa))), 1e-300)
    if float(np.ptp(kappa)) <= tolerance * scale:
        return Symmetry(0, 0.0)
    from tactloc.geometry.features import curvature_jumps

    p = profile.perimeter
    grid = profile.s
    # where the curvature jumps (joints of lines and arcs) a point and its shift may fall
    # on the two sides of a joint by rounding: compare away from joints, and the joints'
    # own places (a symmetry maps them onto each other)
    jumps = np.array([j[0] for j in curvature_jumps(profile)])
    near = 1e-9 * p

    def off(x: FloatArray) -> NDArray[np.bool_]:
        if jumps.size == 0:
            return np.ones(x.shape, dtype=bool)
        d = np.abs((x[:, None] - jumps[None, :] + p / 2) % p - p / 2)
        return np.asarray(np.all(d > near, axis=1))

    best = 1
    for m in range(2, MAX_SYMMETRY_ORDER + 1):  # a few dozen exact evaluations of the grid
        shifted = profile.curvature(grid + p / m)
        keep = off(grid) & off(grid + p / m)
        if float(np.max(np.abs(shifted - kappa)[keep])) > tolerance * scale:
            continue
        if jumps.size and np.any(off(jumps + p / m)):
            continue
        best = m
    return Symmetry(best, p / best)


@dataclass(frozen=True)
class _Points:
    """The candidates' representative contact sets (n centres, F fingers)."""

    candidate: np.ndarray  # (n,) index in the ranked list
    end: FloatArray  # (n, F) current contacts, m
    sigma: FloatArray  # (n, F) 1-sigma of each, m (0 for points cut from a continuum)
    chi2: FloatArray  # (n,)
    dof: FloatArray  # (n,)
    inflation: FloatArray  # (n,)
    unit: float  # spacing of the points cut from an interval, m
    #: (n, F): the direction along which the contacts are least certain (two
    #: fingers: the major axis of the fit's covariance, the valley of chi2)
    valley: FloatArray
    #: (n,): each centre's outline (an index into the atlas; 0 with one outline)
    shape: np.ndarray


def _intervals(loc: Localization, perimeter: float) -> list[tuple[int, FloatArray, FloatArray]]:
    """Per feasible candidate: (index, lo (F,), hi (F,)) of where its current contacts may be."""
    out = []
    for ci, c in enumerate(loc.candidates):
        if not c.feasible:
            continue
        ks = sorted(c.contacts, key=lambda k: k.finger)
        lo, hi = [], []
        for k in ks:
            if k.s_end_range is not None:
                a, b = k.s_end_range
            elif not math.isfinite(k.sigma_s):
                a, b = k.s_end, k.s_end + perimeter
            else:  # one minimum of the fit: its width is the truth's uncertainty, not ambiguity
                a = b = k.s_end
            lo.append(a)
            hi.append(b)
        out.append((ci, np.array(lo), np.array(hi)))
    return out


def _points(loc: Localization, perimeter: float, unit: float, dt: float) -> _Points:
    """The candidates as points ``unit`` apart along their intervals (see the module docstring)."""
    spans = _intervals(loc, perimeter)
    widths = [float(np.max(hi - lo)) for _, lo, hi in spans]
    need = sum(math.ceil(w / unit) + 1 if w > unit else 1 for w in widths)
    if need > MAX_POINTS:
        unit *= need / MAX_POINTS
    cand, end, sig, chi2, dof, infl, valley = [], [], [], [], [], [], []
    for (ci, lo, hi), width in zip(spans, widths, strict=True):
        c = loc.candidates[ci]
        ks = sorted(c.contacts, key=lambda k: k.finger)
        if width > unit:
            n = math.ceil(width / unit) + 1
            lam = np.linspace(0.0, 1.0, n)
            pts = lo[None, :] + lam[:, None] * (hi - lo)[None, :]
            s = np.zeros_like(pts)
        else:
            pts = np.array([[k.s_end for k in ks]])
            s = np.array([[k.sigma_s for k in ks]])
        tau = c.noise_correlation_time
        rho = math.exp(-dt / tau) if tau > 0 and dt > 0 else 0.0
        axis = np.ones(len(ks))
        if c.covariance is not None and len(ks) == 2:
            vals, vecs = np.linalg.eigh(np.array(c.covariance, dtype=float))
            axis = vecs[:, int(np.argmax(vals))]
        for row, srow in zip(pts, s, strict=True):
            valley.append(axis)
            cand.append(ci)
            end.append(row)
            sig.append(srow)
            chi2.append(c.chi2)
            dof.append(max(c.dof, 1))
            infl.append((1 + rho) / (1 - rho))
    return _Points(
        np.array(cand, dtype=int),
        np.mod(np.array(end, dtype=float), perimeter),
        np.array(sig, dtype=float),
        np.array(chi2, dtype=float),
        np.array(dof, dtype=float),
        np.array(infl, dtype=float),
        unit,
        np.array(valley, dtype=float).reshape(len(cand), -1),
        np.zeros(len(cand), dtype=int),
    )


@dataclass(frozen=True)
class _Atlas:
    """The outlines the points lie on (one, or a part library's), with their symmetries."""

    profiles: tuple[Profile, ...]
    symmetries: tuple[Symmetry, ...]

    def evaluate(self, which: np.ndarray, s: FloatArray) -> tuple[FloatArray, FloatArray]:
        """psi and kappa at arc lengths ``s`` (n, ...) on each point's outline ``which`` (n,)."""
        psi = np.empty(s.shape)
        kap = np.empty(s.shape)
        for g, prof in enumerate(self.profiles):
            on = which == g
            if np.any(on):
                ev = prof.evaluate(s[on].ravel())
                psi[on] = ev.psi.reshape(s[on].shape)
                kap[on] = ev.kappa.reshape(s[on].shape)
        return psi, kap


@dataclass(frozen=True)
class _Probes:
    """Where each centre's truth may be and where its refit may go.

    ``end`` (n, F) holds both; ``truth`` and ``rival`` list, per centre, the rows of
    ``end`` that stand for it as the truth (its contact and one sigma either side)
    and as the rejected candidate (its contact and the window around it).
    """

    end: FloatArray
    truth: list[np.ndarray]
    rival: list[np.ndarray]


def _probes(
    pts: _Points,
    symmetry: Symmetry,
    perimeter: float,
    window: float,
    grid: int,
    bands: Sequence[FloatArray] | None = None,
) -> _Probes:
    """Truth variants and refit positions of every centre.

    The refit of a rejected candidate may slide far beyond the reach of its
    linearized shift: it is tried at ``grid`` positions per finger over
    +-``window`` (each with its shift, offset and radius still fitted), kept to
    the positions nearer to it than to any other centre or a symmetry image of
    one (nearer to another, it would stand for that one). ``bands``: per centre, more
    positions where its refit may go (:func:`_bands`), kept unless within a distinct
    unit of another centre or a symmetry image of one.
    """
    n, f = pts.end.shape
    ends: list[FloatArray] = []
    truth: list[np.ndarray] = []
    rival: list[np.ndarray] = []
    images = pts.end[None, :, :] + symmetry.vectors(perimeter, f)[:, None, :]
    owner = np.broadcast_to(np.arange(n)[None, :], images.shape[:2])
    images, owner = images.reshape(-1, f), owner.reshape(-1)
    own_image = np.zeros(owner.shape, dtype=bool)
    own_image[:n] = True
    offsets = np.linspace(-window, window, grid) if grid > 1 else np.zeros(1)
    count = 0
    for c in range(n):
        e = pts.end[c]
        variants = _truths(pts, np.array([c]))[0]
        if f == 1:
            mesh = offsets[:, None]
        else:  # along the fit's valley (both contacts slide together), and across it a little
            axis = pts.valley[c] / np.max(np.abs(pts.valley[c]))
            normal = np.array([-axis[1], axis[0]]) / np.max(np.abs(axis[::-1]))
            across = np.array([-1.0, 0.0, 1.0]) * pts.unit * RIVAL_SPACING_PAIR
            mesh = (offsets[:, None, None] * axis + across[None, :, None] * normal).reshape(-1, 2)
        cand = e[None, :] + mesh
        dist = np.max(np.abs(cyclic_difference(cand[:, None, :], images[None, :, :], perimeter)), 2)
        nearest = np.argmin(dist, axis=1)
        keep = (owner[nearest] == c) & own_image[nearest]
        keep[np.argmin(np.max(np.abs(mesh), axis=1))] = True  # the centre itself
        cand = cand[keep]
        if bands is not None and bands[c].shape[0]:
            band = bands[c]
            gap = np.max(np.abs(cyclic_difference(band[:, None], images[None], perimeter)), 2)
            others = (owner != c) | ~own_image
            free = ~np.any((gap < pts.unit) & others[None, :], axis=1)
            # (where the straight window already reaches, its positions stand for the band)
            near = np.max(np.abs(cyclic_difference(band[:, None], cand[None], perimeter)), 2)
            free &= np.min(near, axis=1) > BAND_SPACING * pts.unit
            cand = np.concatenate([cand, band[free]])
        ends += [variants, cand]
        truth.append(np.arange(count, count + variants.shape[0]))
        count += variants.shape[0]
        rival.append(np.arange(count, count + cand.shape[0]))
        count += cand.shape[0]
    return _Probes(np.mod(np.concatenate(ends), perimeter), truth, rival)


def _pairs(
    pts: _Points, symmetry: Symmetry, perimeter: float
) -> tuple[np.ndarray, dict[tuple[int, int], tuple[float, ...]]]:
    """The ordered point pairs (truth, rejected) to tell apart, shape (n_pairs, 2), and the
    candidate pairs a symmetry relates (with each finger's shift D, from the lower index
    to the higher)."""
    n = pts.end.shape[0]
    grid_i, grid_j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    keep = grid_i.ravel() != grid_j.ravel()
    i, j = grid_i.ravel()[keep], grid_j.ravel()[keep]
    d = cyclic_difference(pts.end[j], pts.end[i], perimeter)  # (pairs, F)
    close = np.all(np.abs(d) < 0.999 * pts.unit, axis=1)  # one location to the resolution
    # within the two's uncertainty of an image, but never as far as another image could be
    # (a candidate with a sigma of a tenth of the perimeter is not every candidate's twin)
    near = TWIN_FRACTION * (symmetry.shift if symmetry.order > 1 else perimeter)
    tol = np.maximum(pts.unit, np.minimum(3 * (pts.sigma[i] + pts.sigma[j]), near))
    twin = np.zeros(i.shape, dtype=bool)
    shift = np.full(d.shape, np.nan)
    if symmetry.order == 0 and symmetry.independent:  # a circle, each finger any shift
        twin[:] = True
        shift = np.mod(d, perimeter)
    elif symmetry.order == 0:
        # any shift, the same for every finger: the fingers' shifts must agree
        spread = np.ptp(np.mod(d - d[:, :1] + perimeter / 2, perimeter) - perimeter / 2, axis=1)
        twin = spread <= np.min(tol, axis=1)
        shift = np.repeat(np.mod(d[:, :1], perimeter), d.shape[1], axis=1)
    for dd in symmetry.vectors(perimeter, d.shape[1])[1:]:
        off = np.abs(cyclic_difference(d, dd[None, :], perimeter))
        hit = np.all(off <= tol, axis=1) & ~twin
        twin |= hit
        shift[hit] = dd
    twins: dict[tuple[int, int], tuple[float, ...]] = {}
    for a, b, s in zip(pts.candidate[i[twin]], pts.candidate[j[twin]], shift[twin], strict=True):
        key = (int(min(a, b)), int(max(a, b)))
        if key[0] != key[1]:
            back = np.mod(perimeter - s, perimeter)
            twins.setdefault(key, tuple(float(x) for x in (s if key == (a, b) else back)))
    need = ~close & ~twin
    return np.stack([i[need], j[need]], axis=1), twins


@dataclass(frozen=True)
class _Model:
    """The case's observables and their nuisance parameters.

    Parameters, in order: each finger's contact shift, the offset (one per
    stream), then per finger with a prior: the effective radius's epsilon, the
    contact angle's gain, the contact stream's latency (s).
    """

    kind: str  # "one", "free", "pair"
    radii: tuple[float, ...]
    #: per finger, the prior precision (1/sigma^2) of (epsilon, gain, latency); 0: not fitted
    precision: tuple[tuple[float, float, float], ...]

    @property
    def fingers(self) -> int:
        return len(self.radii)

    @property
    def streams(self) -> int:
        return 2 if self.kind == "pair" else 1

    def _calibration(self) -> list[tuple[int, int, float]]:
        """(finger, which: 0 eps / 1 gain / 2 latency, precision) of the fitted ones."""
        return [
            (g, k, self.precision[g][k])
            for g in range(self.fingers)
            for k in range(3)
            if self.precision[g][k] > 0
        ]

    def parameters(self) -> int:
        return self.fingers + self.streams + len(self._calibration())

    def prior(self) -> FloatArray:
        """Prior precision of each parameter (0: none), shape (m,)."""
        return np.array(
            [0.0] * (self.fingers + self.streams) + [p for _, _, p in self._calibration()]
        )


def log_factors(loc: Localization) -> tuple[Factors, ...]:
    """Per finger, the (u, angle) variance of the localization's readings relative to one
    sample's, on average (:attr:`~tactloc.localize.result.LastReading.u_variance`): the
    further readings a roll adds are sampled as the log's were, and the candidates'
    chi2 were computed with the same factors. Empty when the document does not say."""
    last = loc.last
    if last is None or not last.u_variance or len(last.u_variance) != len(last.angle_variance):
        return ()
    return tuple(zip(last.u_variance, last.angle_variance, strict=True))


def _predict(
    atlas: _Atlas,
    which: np.ndarray,
    model: _Model,
    end: FloatArray,
    ell: FloatArray,
    rate: FloatArray,
    noise: object,
    factors: tuple[Factors, ...] = (),
) -> tuple[FloatArray, FloatArray, FloatArray]:
    r"""Observables, Jacobians and variances of each point along the rows.

    The calibration columns, per finger (signs aside): epsilon
    :math:`\kappa(s)\,\ell`; gain (u recorded as (1 + g) u enters both the
    observable and the arc length) :math:`(\kappa(s) + 1/r)\,\ell`; latency
    :math:`(\kappa(s) + 1/r)\,d\ell/dt`.

    Parameters
    ----------
    which : ndarray, shape (n,)
        Each point's outline in ``atlas``.
    end : ndarray, shape (n, F)
        The points' current contacts.
    ell : ndarray, shape (F, R)
        Each finger's arc length from its current contact at each row.
    rate : ndarray, shape (F, R)
        d ell / dt at each row, m/s.
    factors : tuple of (q_u, q_a), one per finger
        The readings' variance relative to one sample's (:func:`log_factors`: as the
        log's own readings were interpolated; empty: every reading a sample).

    Returns
    -------
    y : (n, R, q), A : (n, R, q, m), var : (n, R, q)
    """
    from tactloc.localize.noise import Noise

    assert isinstance(noise, Noise)
    n, f = end.shape
    r = ell.shape[1]
    s = end[:, :, None] + ell[None, :, :]  # (n, F, R)
    psi, kap = atlas.evaluate(which, s)
    psi0, _ = atlas.evaluate(which, end)
    phi = psi - psi0[:, :, None]  # Phi(e, e + ell)
    m = model.parameters()
    q = model.streams
    y = np.zeros((n, r, q))
    a = np.zeros((n, r, q, m))
    var = np.zeros((n, r, q))
    q_of = factors if len(factors) == f else (SAMPLES,) * f
    if model.kind == "one":
        y[:, :, 0] = phi[:, 0]
        a[:, :, 0, 0] = kap[:, 0]
        a[:, :, 0, 1] = 1.0
        var[:, :, 0] = reading_variance(noise, model.radii[0], kap[:, 0], q_of[0])
    elif model.kind == "free":
        y[:, :, 0] = phi[:, 0] - phi[:, 1]
        a[:, :, 0, 0] = kap[:, 0]
        a[:, :, 0, 1] = -kap[:, 1]
        a[:, :, 0, 2] = 1.0
        var[:, :, 0] = pair_variance(
            noise, (model.radii[0], model.radii[1]), kap[:, 0], kap[:, 1], (q_of[0], q_of[1])
        )
    else:
        for g in range(2):
            y[:, :, g] = phi[:, g]
            a[:, :, g, g] = kap[:, g]
            a[:, :, g, 2 + g] = 1.0
            var[:, :, g] = reading_variance(noise, model.radii[g], kap[:, g], q_of[g])
    sign = (1.0, -1.0) if model.kind == "free" else (1.0, 1.0)
    col = f + q
    for g, term, _ in model._calibration():
        stream = g if model.kind == "pair" else 0
        rolled = kap[:, g] + 1.0 / model.radii[g]
        column = (kap[:, g] * ell[g], rolled * ell[g], rolled * rate[g])[term]
        a[:, :, stream, col] = sign[g] * column
        col += 1
    return y, a, var


def _direction_set(fingers: tuple[int, ...], count: int) -> FloatArray:
    """Unit directions (max |component| 1) of the rolls tried, shape (k, F_all)."""
    if count == 1:
        return np.array([[1.0], [-1.0]])
    if len(fingers) == 1:
        out = np.zeros((2, 2))
        out[0, fingers[0]] = 1.0
        out[1, fingers[0]] = -1.0
        return out
    ang = np.arange(DIRECTIONS) * (2 * np.pi / DIRECTIONS)
    d = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    d[np.abs(d) < 1e-12] = 0.0
    return np.asarray(d / np.max(np.abs(d), axis=1, keepdims=True))


def _rows(
    loc: Localization, rolled: FloatArray, roll: FloatArray, new_total: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The rows standing for the log's readings and the roll's: each finger's arc length from
    its current contact (F, R), its rate (F, R, m/s), and the readings each row stands for
    (R,); R = OLD_ROWS + NEW_ROWS, the old rows first."""
    tau_old = (np.arange(OLD_ROWS) + 0.5) / OLD_ROWS - 1.0
    tau_new = (np.arange(NEW_ROWS) + 0.5) / NEW_ROWS
    ell = np.concatenate([rolled[:, None] * tau_old[None, :], roll[:, None] * tau_new[None, :]], 1)
    span = max(loc.t_end - loc.t_start, 1e-9)
    duration = max(new_total / max(loc.readings, 1) * span, 1e-9)
    rate = np.concatenate(
        [
            np.repeat(rolled[:, None] / span, OLD_ROWS, 1),
            np.repeat(roll[:, None] / duration, NEW_ROWS, 1),
        ],
        axis=1,
    )
    count = np.concatenate(
        [np.full(OLD_ROWS, loc.readings / OLD_ROWS), np.full(NEW_ROWS, new_total / NEW_ROWS)]
    )
    return ell, rate, count


def _separations(
    atlas: _Atlas,
    which: np.ndarray,
    loc: Localization,
    model: _Model,
    ends: FloatArray,
    pairs: np.ndarray,
    reference: tuple[FloatArray, FloatArray, FloatArray],
    rolled: FloatArray,
    roll: FloatArray,
    new_total: float,
    reach: float,
    unit: float,
    own: tuple[np.ndarray, FloatArray],
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Separation (sigma) of every probe pair after each prefix of the roll, (pairs, NEW_ROWS),
    the same where only the slides beyond ``reach`` count (see below), and the 1-sigma
    of each contact of the rows ``own[0]`` of ``ends`` (noise inflations ``own[1]``)
    fitted to the readings up to each prefix, (len(own[0]), NEW_ROWS, F).

    A rival whose refit slides farther than ``reach`` (beyond its linearization:
    another probe stands for where it goes) or onto the truth (within ``unit``
    of it or of a symmetry image: the two are one location then) does not count
    (+inf). The second array counts the far slides (only the merges are +inf):
    with two fingers, where every probe of a rival slides far (a long, flat valley
    that runs out of the window), no other probe stands for it, and its linearized
    separation is all there is.

    ``ends`` (n, F): the probes' current contacts; ``pairs`` (pairs, 2): rows of
    ``ends`` (truth, rival); ``reference``: per pair, the truth candidate's chi2,
    degrees of freedom and noise inflation; ``rolled`` (F,): the log's signed roll
    per finger; ``roll`` (F,): this option's longest roll; ``new_total``: the
    readings that roll adds.
    """
    from scipy.special import chdtri

    ell, rate, count = _rows(loc, rolled, roll, new_total)
    y, a, var = _predict(atlas, which, model, ends, ell, rate, loc.noise, log_factors(loc))
    w = count[None, :, None] / var  # (n, R, q)
    rivals = np.unique(np.r_[pairs[:, 1], own[0]])
    slot = np.zeros(ends.shape[0], dtype=int)
    slot[rivals] = np.arange(rivals.size)
    # per rival: the information of the old rows plus each prefix of the new ones
    ar, wr = a[rivals], w[rivals]
    info = np.cumsum(np.einsum("nrq,nrqa,nrqb->nrab", wr, ar, ar), axis=1)[:, OLD_ROWS - 1 :]
    info = info + np.diag(model.prior())[None, None]
    scale = np.maximum(np.einsum("nkaa->nka", info), 1e-300)
    norm = 1.0 / np.sqrt(scale)  # equilibrate before inverting
    eq = info * norm[..., :, None] * norm[..., None, :] + RIDGE * np.eye(info.shape[-1])
    inv = np.linalg.inv(eq)
    with np.errstate(over="ignore", invalid="ignore"):  # a parameter no reading sees: inf
        inv = inv * norm[..., :, None] * norm[..., None, :]
    diag = np.einsum("nkaa->nka", inv[slot[own[0]], 1:, :, :])[:, :, : model.fingers]
    sigma = np.sqrt(np.maximum(diag, 0.0) * own[1][:, None, None])
    new_count = np.cumsum(count[OLD_ROWS:])[None, :]  # (1, NEW)
    chi2, dof, infl = reference
    dofs, dof_class = np.unique(dof, return_inverse=True)  # (not `which`: the probes' outline)
    limits = chdtri(dofs[:, None] + new_count, 1.0 - CHI2_QUANTILE)  # (unique dof, NEW)
    out = np.empty((pairs.shape[0], NEW_ROWS))
    raw = np.empty_like(out)
    for lo in range(0, pairs.shape[0], PAIR_CHUNK):
        part = slice(lo, lo + PAIR_CHUNK)
        ii, jj = pairs[part, 0], pairs[part, 1]
        delta = y[ii] - y[jj]  # (p, R, q)
        wj = w[jj]
        s0 = np.cumsum(np.sum(wj * delta**2, axis=2), axis=1)[:, OLD_ROWS - 1 :]
        b = np.cumsum(np.einsum("prq,prqa->pra", wj * delta, a[jj]), axis=1)[:, OLD_ROWS - 1 :]
        x = np.einsum("pkab,pkb->pka", inv[slot[jj]], b)  # the rival's fitted parameters
        d = np.maximum(s0 - np.einsum("pka,pka->pk", b, x), 0.0)
        slide = x[:, 1:, : model.fingers]  # (p, NEW, F)
        moved = ends[jj][:, None, :] + slide
        merged = _merged(atlas, which[ii], which[jj], moved, ends[ii], unit)
        far = np.max(np.abs(slide), axis=2) > reach
        # the chi2 the rival may gain and still pass: the limit less the truth's own chi2
        allowed = np.maximum(limits[dof_class[part]] - chi2[part, None] - new_count, 0.0)
        z = (np.sqrt(d[:, 1:]) - np.sqrt(allowed)) / np.sqrt(infl[part, None])
        out[part] = np.where(merged | far, np.inf, z)
        raw[part] = np.where(merged, np.inf, z)
    return out, raw, sigma


def _merged(
    atlas: _Atlas,
    which_t: np.ndarray,
    which_r: np.ndarray,
    moved: FloatArray,
    truth: FloatArray,
    unit: float,
) -> NDArray[np.bool_]:
    """Whether each refitted rival ``moved`` (p, K, F) lies within ``unit`` of its truth
    ``truth`` (p, F) or of a symmetry image of it (one location then), (p, K); across
    outlines (``which_t`` != ``which_r``) never."""
    merged = np.zeros(moved.shape[:2], dtype=bool)
    for g, (prof, sym) in enumerate(zip(atlas.profiles, atlas.symmetries, strict=True)):
        on = (which_t == g) & (which_r == g)
        if not np.any(on):
            continue
        for shift in sym.vectors(prof.perimeter, moved.shape[2]):
            gap = cyclic_difference(moved[on], truth[on][:, None, :] + shift, prof.perimeter)
            merged[on] |= np.max(np.abs(gap), axis=2) < unit
    return merged


#: Two fingers: the rivals a linearized refit leaves in the way at a prefix of the roll
#: are refitted non-linearly (:func:`_refitted`) when there are at most this many probe
#: pairs of them (earlier prefixes, with more, are left to the linear test) ...
NONLINEAR_PAIRS = 512
#: ... at up to this many prefixes per roll tried (evenly spread, the shortest first);
#: the passes then narrow the roll around the one found.
NONLINEAR_TRIES = 6
#: Levenberg-Marquardt steps of a non-linear refit at most (a slide along a curved valley
#: onto the truth took 5-12 Gauss-Newton steps in the cases measured; a slide of 4 cm to
#: another minimum on the limacon, 20-50).
NONLINEAR_STEPS = 50
#: A refit has converged when its contacts move less than this fraction of the
#: distinct unit in a step.
NONLINEAR_XTOL = 1e-3
#: Runs of a refit: the readings' weights (their variance depends on the curvature under
#: the rival) are held within a run, so that a step that lowers the linearized misfit
#: lowers the misfit (with the weights moving along, a refit could fail every step and
#: keep its start), and refreshed where the run ended.
NONLINEAR_RUNS = 2
#: The damping a refit starts from (relative to the contacts' reduced normal matrix:
#: a Gauss-Newton first step) and returns to after steps that lower the misfit; after a
#: failed step it is at least 1e-3.
NONLINEAR_DAMPING = 1e-9


def _projected(
    atlas: _Atlas,
    which: np.ndarray,
    model: _Model,
    e: FloatArray,
    y_t: FloatArray,
    rows: tuple[FloatArray, FloatArray, FloatArray],
    noise: object,
    factors: tuple[Factors, ...],
    var: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    r"""The misfit of candidates at contacts ``e`` (p, F) to readings ``y_t`` (p, R, q)
    over ``rows`` (:func:`_rows`, cut to R), their offset and calibrations fitted (the
    contacts held):

    .. math:: D(e) = \min_p \sum_k w_k (y_{t,k} - y_k(e) - A_k p)^2 + p^T \Sigma^{-1} p,

    with the contacts' normal matrix and right side with the linear parameters
    eliminated (:math:`S = N_{ss} - N_{sl} N_{ll}^{-1} N_{ls}`, :math:`g = r_s - N_{sl}
    N_{ll}^{-1} r_l`: a step in the contacts alone, the offset re-fitted, which a damping
    of the whole system would bend when a contact that does not roll and the offset are
    nearly one) and the readings' variances, shapes (p,), (p, F, F), (p, F), (p, R, q).
    ``var``: the variances to weigh with (default: the candidates' own at ``e``)."""
    ell, rate, count = rows
    f = model.fingers
    y, a, own = _predict(atlas, which, model, e, ell, rate, noise, factors)
    var = own if var is None else var
    w = count[None, :, None] / var
    res = y_t - y
    normal = np.einsum("prq,prqa,prqb->pab", w, a, a) + np.diag(model.prior())[None]
    rhs = np.einsum("prq,prq,prqa->pa", w, res, a)
    lin = normal[:, f:, f:]
    lin = (
        lin
        + RIDGE * np.eye(lin.shape[1]) * np.max(np.einsum("paa->pa", lin), axis=1)[:, None, None]
    )
    both = np.linalg.solve(lin, np.concatenate([rhs[:, f:, None], normal[:, f:, :f]], axis=2))
    x, cross = both[:, :, 0], both[:, :, 1:]
    d = np.einsum("prq,prq->p", w, res**2) - np.einsum("pa,pa->p", rhs[:, f:], x)
    reduced = normal[:, :f, :f] - np.einsum("pla,plb->pab", normal[:, f:, :f], cross)
    grad = rhs[:, :f] - np.einsum("pla,pl->pa", normal[:, f:, :f], x)
    return np.maximum(d, 0.0), reduced, grad, var


#: A truth variant (:data:`TRUTH_SIGMAS` either side of a centre) is pulled in towards the
#: centre until its misfit to the centre's readings on the log is at most this many
#: times TRUTH_SIGMAS^2 (the chi2 a variant that far along a straight valley has): a
#: sigma beyond the linear range (a two-finger fit's valley that curves, sigma_s
#: of metres on an outline of 17 cm) would otherwise put the "truth" where no
#: reading of the log fits.
VARIANT_MISFIT = 4.0
#: Halvings of an over-long variant's offset at most.
VARIANT_HALVINGS = 12


def _variant_sigma(
    atlas: _Atlas, pts: _Points, model: _Model, loc: Localization, rolled: FloatArray
) -> FloatArray:
    """Per centre, the sigma (n, F) whose :data:`TRUTH_SIGMAS` either side its truth
    variants are tried at: its own, halved until both variants fit the log as a variant
    should (:data:`VARIANT_MISFIT`); 0 where it has none."""
    ell, rate, count = _rows(loc, rolled, np.zeros_like(rolled), 0.0)
    rows = (ell[:, :OLD_ROWS], rate[:, :OLD_ROWS], count[:OLD_ROWS])
    factors = log_factors(loc)
    sig = np.where(np.isfinite(pts.sigma), pts.sigma, 0.0)
    use = np.all(sig > 0, axis=1)
    if not np.any(use):
        return sig
    idx = np.nonzero(use)[0]
    y_c, _, _ = _predict(atlas, pts.shape[idx], model, pts.end[idx], *rows[:2], loc.noise, factors)
    scale = np.ones(idx.size)
    limit = VARIANT_MISFIT * TRUTH_SIGMAS**2
    for _ in range(VARIANT_HALVINGS):
        worst = np.zeros(idx.size)
        for sign in (1.0, -1.0):
            along = sig[idx] * np.where(pts.valley[idx] < 0, -1.0, 1.0)
            at = pts.end[idx] + sign * TRUTH_SIGMAS * scale[:, None] * along
            d = _projected(atlas, pts.shape[idx], model, at, y_c, rows, loc.noise, factors)[0]
            worst = np.maximum(worst, d)
        over = worst > limit
        if not np.any(over):
            break
        scale[over] *= 0.5
    sig[idx] *= scale[:, None]
    return sig


def _refitted(
    atlas: _Atlas,
    which: np.ndarray,
    loc: Localization,
    model: _Model,
    ends: FloatArray,
    pairs: np.ndarray,
    reference: tuple[FloatArray, FloatArray, FloatArray],
    rows: tuple[FloatArray, FloatArray, FloatArray],
    prefix: int,
    unit: float,
    spread: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    r"""Separation (sigma) of probe pairs at one prefix of the roll, the rival refitted
    non-linearly, shape (pairs,), +inf where the refit reaches the truth (one location);
    and where each refit ended, (pairs, F) (m, not wrapped).

    The linearized refit of :func:`_separations` moves a rival along the tangent of its
    chi2 valley; where the valley curves (two fingers, a long valley of contact pairs)
    it neither reaches the truth nor separates from it, and holds the advised roll at
    several times what the localization needs. Here the rival's contacts are refitted
    by Levenberg-Marquardt to the truth's predicted readings (old rows and the first
    ``prefix + 1`` new ones) with its offset and calibrations eliminated at each
    position (:math:`D(e) = \min_p \sum_k w_k (y_{i,k} - y_k(e) - A_k p)^2 + p^T
    \Sigma^{-1} p`, p the linear parameters), from the probe's position; a step is taken
    only where it lowers D.

    A rival that ends within :data:`~tactloc.localize.pipeline.SAME_MINIMUM_SIGMAS` of
    the truth (``spread`` (pairs, F): the truth's sigma after the prefix) with no rise of D
    on the line between them beyond
    :data:`~tactloc.localize.pipeline.SAME_MINIMUM_RISE` is one minimum with it, as the
    localization decides (a flat valley along which the refit was still creeping).

    ``rows``: :func:`_rows` of the roll; ``reference``: per pair, the truth centre's
    chi2, degrees of freedom and noise inflation.
    """
    from scipy.special import chdtri

    ell, rate, count = rows
    r_end = OLD_ROWS + prefix + 1
    ell, rate, count = ell[:, :r_end], rate[:, :r_end], count[:r_end]
    ii, jj = pairs[:, 0], pairs[:, 1]
    factors = log_factors(loc)
    y_t, _, _ = _predict(atlas, which[ii], model, ends[ii], ell, rate, loc.noise, factors)
    f = model.fingers

    def solved(
        e: FloatArray, idx: np.ndarray, var: FloatArray | None = None
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        return _projected(
            atlas, which[jj[idx]], model, e, y_t[idx], (ell, rate, count), loc.noise, factors,
            var,
        )  # fmt: skip

    e = ends[jj].copy()
    every = np.arange(e.shape[0])
    for _ in range(NONLINEAR_RUNS):  # the weights held within a run, refreshed between
        d, normal, rhs, var = solved(e, every)
        damping = np.full(e.shape[0], NONLINEAR_DAMPING)
        going = np.ones(e.shape[0], dtype=bool)
        eye = np.eye(f)
        for _ in range(NONLINEAR_STEPS):
            idx = np.nonzero(going)[0]
            if idx.size == 0:
                break
            nm = normal[idx]
            diag = np.maximum(np.einsum("paa->pa", nm), 1e-300)[:, :, None] * eye
            step = np.linalg.solve(nm + (damping[idx, None, None] + RIDGE) * diag,
                                   rhs[idx][..., None])[..., 0]  # fmt: skip
            trial = e[idx] + step
            d_t, n_t, r_t, _ = solved(trial, idx, var[idx])
            better = d_t < d[idx]
            up = idx[better]
            e[up], d[up], normal[up], rhs[up] = trial[better], d_t[better], n_t[better], r_t[better]
            damping[up] = np.maximum(damping[up] / 3.0, NONLINEAR_DAMPING)
            damping[idx[~better]] = np.maximum(damping[idx[~better]] * 4.0, 1e-3)
            small = np.max(np.abs(step), axis=1) < NONLINEAR_XTOL * unit
            going[idx[small | (damping[idx] > 1e8)]] = False
    d = solved(e, every)[0]  # at the weights where the refit ended
    merged = _merged(atlas, which[ii], which[jj], e[:, None, :], ends[ii], unit)[:, 0]
    chi2, dof, infl = reference
    new = float(np.sum(count[OLD_ROWS:]))
    # one minimum by the localization's own rule: within SAME_MINIMUM_SIGMAS of the truth
    # (its sigma after the prefix) and no rise of chi2 on the line between them
    gap = e - ends[ii]
    for g, prof in enumerate(atlas.profiles):  # each pair on its truth's outline
        on = which[ii] == g
        gap[on] = cyclic_difference(e[on], ends[ii[on]], prof.perimeter)
    near = np.all(np.abs(gap) <= SAME_MINIMUM_SIGMAS * spread, axis=1)
    near &= ~merged & (which[ii] == which[jj])
    if np.any(near):
        idx = np.nonzero(near)[0]
        top = d[idx] + SAME_MINIMUM_RISE * (1.0 + chi2[idx] + new + d[idx])
        flat = np.ones(idx.size, dtype=bool)
        for t in SAME_MINIMUM_POINTS:
            d_t = solved(ends[ii[idx]] + t * gap[idx], idx)[0]
            flat &= d_t <= top
        merged[idx[flat]] = True
    allowed = np.maximum(chdtri(dof + new, 1.0 - CHI2_QUANTILE) - chi2 - new, 0.0)
    z = (np.sqrt(d) - np.sqrt(allowed)) / np.sqrt(infl)
    return np.where(merged, np.inf, z), e


#: A rejected candidate's refit is tried at positions one distinct unit apart
#: over the window (the reach of its linearized shift), at most
#: :data:`MAX_RIVAL_GRID` of them; with two fingers along the valley of its fit
#: (its covariance's major axis: both contacts slide together) and
#: :data:`RIVAL_SPACING_PAIR` units either side of it; at most
#: :data:`MAX_PROBE_PAIRS` probe pairs per roll (the window is thinned to fit).
RIVAL_SPACING_PAIR = 1.0
MAX_RIVAL_GRID = 129
MAX_PROBE_PAIRS = 30_000


def _rival_grid(window: float, spacing: float, fingers: int, pairs: int) -> int:
    """Positions of a rival's window along its valley (odd, at least 3)."""
    grid = min(2 * math.ceil(window / spacing) + 1, MAX_RIVAL_GRID)
    per = 3 if fingers == 1 else 9  # truth variants x (across the valley: 3)
    while grid > 3 and pairs * per * grid > MAX_PROBE_PAIRS:
        grid -= 2
    return max(grid, 3)


#: Passes that re-centre the refit window and the roll's resolution on the
#: length found (the window must reach as far as the roll goes); a pass whose wider
#: window finds rivals the length found before does not separate doubles the roll.
PASSES = 4


def _apart(
    a: FloatArray, b: FloatArray, symmetry: Symmetry, perimeter: float, unit: float
) -> np.ndarray:
    """Whether contact sets ``a`` and ``b`` (n, F) are distinct locations: some finger at least
    ``unit`` apart, from ``a`` and from each of its symmetry images."""
    out = np.ones(a.shape[0], dtype=bool)
    for shift in symmetry.vectors(perimeter, a.shape[1]):
        d = np.abs(cyclic_difference(b, a + shift[None, :], perimeter))
        out &= np.max(d, axis=1) >= unit
    return out


def _joined(parts: list[_Points]) -> _Points:
    """The centres of several outlines in one set (their units agree)."""
    return _Points(
        np.concatenate([q.candidate for q in parts]),
        np.concatenate([q.end for q in parts]),
        np.concatenate([q.sigma for q in parts]),
        np.concatenate([q.chi2 for q in parts]),
        np.concatenate([q.dof for q in parts]),
        np.concatenate([q.inflation for q in parts]),
        max(q.unit for q in parts),
        np.concatenate([q.valley for q in parts]),
        np.concatenate([q.shape for q in parts]),
    )


def _pairs_among(
    atlas: _Atlas, pts: _Points
) -> tuple[np.ndarray, dict[tuple[int, int, int], tuple[float, ...]]]:
    """:func:`_pairs` within each outline, and every pair across outlines (two hypotheses
    whatever their positions); twins keyed by (outline, candidate, candidate)."""
    out: list[np.ndarray] = []
    twins: dict[tuple[int, int, int], tuple[float, ...]] = {}
    for g, (prof, sym) in enumerate(zip(atlas.profiles, atlas.symmetries, strict=True)):
        idx = np.nonzero(pts.shape == g)[0]
        if idx.size == 0:
            continue
        pairs, tw = _pairs(_subset(pts, idx), sym, prof.perimeter)
        out.append(idx[pairs] if pairs.size else np.zeros((0, 2), dtype=int))
        twins.update({(g, a, b): s for (a, b), s in tw.items()})
    i, j = np.meshgrid(np.arange(pts.shape.size), np.arange(pts.shape.size), indexing="ij")
    across = pts.shape[i.ravel()] != pts.shape[j.ravel()]
    out.append(np.stack([i.ravel()[across], j.ravel()[across]], axis=1))
    return np.concatenate(out).astype(int), twins


def _subset(pts: _Points, idx: np.ndarray) -> _Points:
    """The centres ``idx`` of ``pts``."""
    return dataclasses.replace(
        pts,
        candidate=pts.candidate[idx],
        end=pts.end[idx],
        sigma=pts.sigma[idx],
        chi2=pts.chi2[idx],
        dof=pts.dof[idx],
        inflation=pts.inflation[idx],
        valley=pts.valley[idx],
        shape=pts.shape[idx],
    )


#: Two fingers: the whole torus of contact pairs is scanned at this many positions per
#: finger at most (one distinct unit apart below it) for where a rival still fits the
#: log's readings (:func:`_bands`); at most :data:`BAND_PROBES` of them per centre
#: are kept, evenly spread.
BAND_GRID = 128
BAND_PROBES = 64
#: ... and at most this many over all centres (each pair of centres multiplies them).
BAND_BUDGET = 256
#: The band is scanned for at most this many centres (more, as the 64 candidates of a
#: two-finger clover localization, and the pairs to check grow too many: the straight
#: windows only).
BAND_MAX_CENTRES = 16
#: Band positions this many distinct units from the straight window's are added (nearer,
#: the window's positions stand for them: a refit slides that far within its reach).
BAND_SPACING = 2.0
#: How much more than the acceptance test allows now a rival's misfit on the log's
#: readings may be and still pass after the roll: the headroom the 0.999 limit gains
#: over the readings' own chi2 when they quadruple (a rival whose new readings fit as
#: well as the truth's).
BAND_GROWTH = 4.0


def _bands(
    atlas: _Atlas, pts: _Points, model: _Model, loc: Localization, rolled: FloatArray
) -> list[FloatArray]:
    r"""Per centre (two fingers), the contact pairs anywhere on the outline where a rival
    still fits the log's readings, were the centre the truth, shape (k, 2) each.

    A two-finger fit's valley can be long and curved (on an ellipse a contact's
    sigma reaches a tenth of the perimeter), and a rival's refit after the roll
    slides along it far beyond the straight line of the fit's covariance. So the
    torus is scanned: at each grid position x, the old rows' misfit to the centre's
    predicted readings with x's own nuisance parameters fitted (its contacts'
    shifts within a grid step, the offset, the calibrations within their priors),

    .. math:: D(x) = \min_p \sum_k n_k w_k (y_c - y_x - A_x p)_k^2 + p^T \Sigma^{-1} p,

    is kept where a rival there could still pass after the roll: D within what
    the acceptance test allows now plus what its limit gains when the readings
    grow :data:`BAND_GROWTH`-fold.
    """
    from scipy.special import chdtri

    n, f = pts.end.shape
    out: list[FloatArray] = [np.zeros((0, f))] * n
    ell, rate, count = _rows(loc, rolled, np.zeros_like(rolled), 0.0)
    rows = (ell[:, :OLD_ROWS], rate[:, :OLD_ROWS], count[:OLD_ROWS])
    for g in range(len(atlas.profiles)):
        idx = np.nonzero(pts.shape == g)[0]
        if idx.size == 0:
            continue
        grid, misfit = _torus_misfit(atlas, g, model, loc, rows, pts.end[idx], pts.unit)
        for c, d in zip(idx, misfit, strict=True):
            dof = float(pts.dof[c])
            now = float(chdtri(dof, 1.0 - CHI2_QUANTILE)) - float(pts.chi2[c])
            later = float(chdtri(BAND_GROWTH * dof, 1.0 - CHI2_QUANTILE)) - BAND_GROWTH * dof
            gain = later - (float(chdtri(dof, 1.0 - CHI2_QUANTILE)) - dof)
            fits = np.nonzero(d <= max(now, 0.0) + max(gain, 0.0))[0]
            most = min(BAND_PROBES, max(8, BAND_BUDGET // n))
            if fits.size > most:
                fits = fits[np.linspace(0, fits.size - 1, most).round().astype(int)]
            out[int(c)] = grid[fits]
    return out


def _torus_misfit(
    atlas: _Atlas,
    g: int,
    model: _Model,
    loc: Localization,
    rows: tuple[FloatArray, FloatArray, FloatArray],
    truths: FloatArray,
    unit: float,
) -> tuple[FloatArray, FloatArray]:
    r"""Two fingers: the torus of contact pairs of outline ``g`` at :data:`BAND_GRID`
    positions per finger at most (one distinct ``unit`` apart below it), shape (N, 2), and
    each position's misfit to the readings predicted for each of ``truths`` (n, 2) over
    ``rows`` (:func:`_rows`, cut), its nuisance parameters fitted (its contacts' shifts
    within about a grid step, the offset, the calibrations within their priors), (n, N):

    .. math:: D(x) = \min_p \sum_k n_k w_k (y_c - y_x - A_x p)_k^2 + p^T \Sigma^{-1} p.
    """
    ell, rate, count = rows
    f = model.fingers
    prof = atlas.profiles[g]
    k = int(min(BAND_GRID, max(8, math.ceil(prof.perimeter / unit))))
    step = prof.perimeter / k
    axis = np.arange(k) * step
    grid = np.stack(np.meshgrid(axis, axis, indexing="ij"), -1).reshape(-1, 2)
    factors = log_factors(loc)
    yx, ax, var = _predict(atlas, np.full(grid.shape[0], g), model, grid, ell, rate, loc.noise,
                           factors)  # fmt: skip
    w = count[None, :, None] / var  # (N, R, q)
    reg = model.prior()
    reg[:f] = 1.0 / step**2  # the shifts: within about a grid step
    normal = np.einsum("nrqa,nrq,nrqb->nab", ax, w, ax) + np.diag(reg)[None]
    inv = np.linalg.inv(normal)
    ayx = np.einsum("nrqa,nrq,nrq->na", ax, w, yx)
    yc, _, _ = _predict(atlas, np.full(truths.shape[0], g), model, truths, ell, rate, loc.noise,
                        factors)  # fmt: skip
    out = np.empty((truths.shape[0], grid.shape[0]))
    for c, y in enumerate(yc):
        r = y[None] - yx  # (N, R, q)
        b = np.einsum("nrqa,nrq,rq->na", ax, w, y) - ayx
        out[c] = np.einsum("nrq,nrq->n", w, r**2) - np.einsum("na,nab,nb->n", b, inv, b)
    return grid, np.maximum(out, 0.0)


def _all_probes(
    atlas: _Atlas,
    pts: _Points,
    window: float,
    grid: int,
    bands: Sequence[FloatArray] | None = None,
) -> tuple[_Probes, np.ndarray]:
    """Every outline's probes (:func:`_probes`, each within its own outline) in one set, and
    the outline of each probe."""
    ends: list[FloatArray] = []
    truth: list[np.ndarray] = [np.zeros(0, dtype=int)] * pts.end.shape[0]
    rival: list[np.ndarray] = [np.zeros(0, dtype=int)] * pts.end.shape[0]
    which: list[np.ndarray] = []
    count = 0
    for g, (prof, sym) in enumerate(zip(atlas.profiles, atlas.symmetries, strict=True)):
        idx = np.nonzero(pts.shape == g)[0]
        if idx.size == 0:
            continue
        one = _probes(
            _subset(pts, idx), sym, prof.perimeter, min(window, prof.perimeter / 2), grid,
            None if bands is None else [bands[int(c)] for c in idx],
        )  # fmt: skip
        for k, c in enumerate(idx):
            truth[c] = one.truth[k] + count
            rival[c] = one.rival[k] + count
        ends.append(one.end)
        which.append(np.full(one.end.shape[0], g))
        count += one.end.shape[0]
    return _Probes(np.concatenate(ends), truth, rival), np.concatenate(which)


def _possible(
    sigma: FloatArray, gap: FloatArray, touch: float, disk_gap: float | None
) -> NDArray[np.bool_]:
    """Which centres (contacts' sigmas ``sigma`` (n, 2), disk-centre distances ``gap`` (n,))
    could be the truth given the hand's disk-centre distance ``disk_gap`` (all without it):
    within :data:`DISK_GAP_TOLERANCE` of ``touch`` = r0 + r1, plus 3 sigma of their
    contacts."""
    if disk_gap is None:
        return np.ones(gap.shape, dtype=bool)
    sig = np.where(np.isfinite(sigma), sigma, 0.0)
    slack = DISK_GAP_TOLERANCE * touch + 3.0 * np.sum(sig[:, :2], axis=1)
    return np.asarray(np.abs(gap - disk_gap) <= slack)


def _could_be_truth(
    atlas: _Atlas, pts: _Points, radii: tuple[float, ...], disk_gap: float | None
) -> NDArray[np.bool_]:
    """Two fingers: which centres (n,) could be the truth by the hand's disk distance
    (:func:`_possible`)."""
    out = np.ones(pts.end.shape[0], dtype=bool)
    if disk_gap is None:
        return out
    r = np.array([float(radii[0]), float(radii[1])])
    for g, prof in enumerate(atlas.profiles):
        on = np.nonzero(pts.shape == g)[0]
        if on.size:
            ev = prof.evaluate(pts.end[on].ravel())
            c = (ev.point + np.tile(r, on.size)[:, None] * ev.normal_out).reshape(on.size, 2, 2)
            gap = np.linalg.norm(c[:, 0] - c[:, 1], axis=1)
            out[on] = _possible(pts.sigma[on], gap, float(r.sum()), disk_gap)
    return out


def _meeting(
    atlas: _Atlas,
    pts: _Points,
    radii: tuple[float, ...],
    roll: FloatArray,
    speeds: FloatArray,
    disk_gap: float | None = None,
    clearance: float = DISK_CLEARANCE,
) -> NDArray[np.bool_]:
    """Two fingers: for each prefix (k + 1) / NEW_ROWS of ``roll`` (F,), whether the two
    disks would come within ``clearance`` of meeting for any centre, (NEW_ROWS,).

    The roll is executed as the advice says: both fingers at once, each contact
    moving at its log speed ``speeds[f]`` (m/s: u changing at its log rate,
    which a hand that watches u keeps steady) until it has rolled its share.
    Disk centres alpha(s) + r n_out(s) are evaluated on a grid of NEW_ROWS + 1
    fractions of each finger's roll (a separable distance table per centre);
    the schedule, the same for every centre, is looked up in it. With
    ``disk_gap`` (the hand's current disk-centre distance, m) only the centres
    whose own distance agrees with it (:data:`DISK_GAP_TOLERANCE`) count.
    """
    n_rows = NEW_ROWS
    frac = np.arange(n_rows + 1) / n_rows
    r = np.array([float(radii[0]), float(radii[1])])
    touch = float(r[0] + r[1])
    close = np.zeros((n_rows + 1, n_rows + 1), dtype=bool)  # for some centre
    for g, prof in enumerate(atlas.profiles):
        on = np.nonzero(pts.shape == g)[0]
        if not on.size:
            continue
        s = pts.end[on][:, :, None] + roll[None, :2, None] * frac[None, None, :]  # (n, 2, N+1)
        ev = prof.evaluate(s.ravel())
        rad = np.broadcast_to(r[None, :, None], s.shape).reshape(-1, 1)
        centre = (ev.point + rad * ev.normal_out).reshape(*s.shape, 2)
        gaps = np.linalg.norm(centre[:, 0, :, None, :] - centre[:, 1, None, :, :], axis=3)
        now = gaps[:, 0, 0]
        limit = touch + np.minimum(clearance * touch, 0.5 * np.maximum(now - touch, 0.0))
        possible = _possible(pts.sigma[on], now, touch, disk_gap)
        close |= np.any(gaps[possible] < limit[possible, None, None], axis=0)
    if not np.any(close):
        return np.zeros(n_rows, dtype=bool)
    # prefix k: finger f's grid index at time t is t / step_f (step_f: the time one grid
    # step takes it), capped at k + 1; its duration is the slower finger's
    ends = (np.arange(n_rows) + 1)[:, None]  # (N, 1)
    step = np.abs(roll[:2]) / n_rows / speeds[:2]  # (2,) s per grid step (0: does not roll)
    dur = ends * np.max(step)
    t = dur * np.linspace(0.0, 1.0, MEET_SAMPLES)[None, :]  # (N, M)
    idx = [
        np.minimum(np.floor(t / step[f] + 1e-9).astype(int), ends) if step[f] > 0
        else np.zeros(t.shape, dtype=int)
        for f in range(2)
    ]  # fmt: skip
    return np.asarray(np.any(close[idx[0], idx[1]], axis=1))


#: Two fingers: a roll the non-linear refits shortened is checked against the whole torus
#: (:func:`_no_rival_left`), and the rivals found there refitted, at most this many
#: (more: not checked, the linear answer stands).
VERIFY_REFITS = 4096


def _truths(pts: _Points, idx: np.ndarray) -> tuple[FloatArray, np.ndarray]:
    """The centres ``idx`` as the truth, each at its contact and :data:`TRUTH_SIGMAS` of its
    sigma either side (as :func:`_probes` tries them), shape (k, F), and the centre of each.

    Either side is along the fit's valley: with two fingers each contact's sigma signed as
    the major axis of the covariance is (both contacts move together, or against each
    other when they are anti-correlated; across the valley a sigma each way is a misfit
    of many, a truth no reading of the log fits)."""
    ends, of = [], []
    for c in idx:
        e = pts.end[c]
        sig = pts.sigma[c] * np.where(pts.valley[c] < 0, -1.0, 1.0)
        if TRUTH_SIGMAS > 0 and np.all(np.abs(sig) > 0) and np.all(np.isfinite(sig)):
            ends += [e, e + TRUTH_SIGMAS * sig, e - TRUTH_SIGMAS * sig]
            of += [c] * 3
        else:
            ends.append(e)
            of.append(c)
    return np.array(ends), np.array(of, dtype=int)


def _basin_floors(misfit: FloatArray) -> NDArray[np.bool_]:
    """Which positions of the torus grid of :func:`_torus_misfit` are the floor of their
    basin, per truth: no lower than any of their 8 neighbours (the torus wraps), shape
    (n, N) as ``misfit`` (n, N), N = k * k. A flat floor keeps all its positions."""
    n, size = misfit.shape
    k = math.isqrt(size)
    grid = misfit.reshape(n, k, k)
    low = np.ones(grid.shape, dtype=bool)
    for da in (-1, 0, 1):
        for db in (-1, 0, 1):
            if da or db:
                low &= grid <= np.roll(grid, (da, db), axis=(1, 2))
    return low.reshape(n, size)


def _no_rival_left(
    atlas: _Atlas,
    pts: _Points,
    model: _Model,
    loc: Localization,
    rows: tuple[FloatArray, FloatArray, FloatArray],
    prefix: int,
    separation: float,
    spread: FloatArray,
    possible: NDArray[np.bool_] | None = None,
) -> bool:
    """Whether, after ``prefix + 1`` of the roll's rows (``rows``: :func:`_rows`), no contact
    pair anywhere on the torus would still pass the acceptance test were any centre (or a
    truth variant of one: ``pts.sigma`` as :func:`_variant_sigma` gives it) the truth:
    every basin of :func:`_torus_misfit` (its floor on the grid, :func:`_basin_floors`)
    within ``separation`` of passing and apart from the centre is refitted
    (:func:`_refitted`) and must merge with it or separate. A refit descends from
    where it starts, so the floor of a basin stands for every position in it: on an
    ellipse, tens of thousands of positions along the valleys the log's readings
    leave came down to a few hundred floors, where the positions themselves were
    past :data:`VERIFY_REFITS` and the check gave up (the refits' shorter roll lost).

    The probes stand for the candidates' windows and the bands of the log's readings
    (positions that fit the log); a roll the refits make shorter than the linearized
    test's can leave a location that was none of those (a contact the roll does not move,
    left to the log's readings alone), so such a roll is checked against every
    position. ``spread`` (n, NEW_ROWS, F): each centre's sigma after each prefix;
    ``possible`` (n,): the centres that could be the truth (default: all).
    """
    from scipy.special import chdtri

    ell, rate, count = rows
    r_end = OLD_ROWS + prefix + 1
    cut = (ell[:, :r_end], rate[:, :r_end], count[:r_end])
    new = float(np.sum(count[OLD_ROWS:r_end]))
    ends: list[FloatArray] = []
    pairs: list[np.ndarray] = []
    which: list[np.ndarray] = []
    owner: list[np.ndarray] = []
    count_ = 0
    for g, (prof, sym) in enumerate(zip(atlas.profiles, atlas.symmetries, strict=True)):
        idx = np.nonzero((pts.shape == g) & (True if possible is None else possible))[0]
        if idx.size == 0:
            continue
        truth, of = _truths(pts, idx)
        grid, misfit = _torus_misfit(atlas, g, model, loc, cut, truth, pts.unit)
        limit = chdtri(pts.dof[of] + new, 1.0 - CHI2_QUANTILE)
        allowed = np.maximum(limit - pts.chi2[of] - new, 0.0)
        z = (np.sqrt(misfit) - np.sqrt(allowed)[:, None]) / np.sqrt(pts.inflation[of])[:, None]
        z = np.where(_basin_floors(misfit), z, np.inf)  # one start per basin
        for e, c, zc in zip(truth, of, z, strict=True):
            near = np.nonzero(zc < separation)[0]
            if near.size == 0:
                continue
            here = np.broadcast_to(e, (near.size, 2))
            near = near[_apart(here, grid[near], sym, prof.perimeter, pts.unit)]
            if near.size == 0:
                continue
            ends += [e[None], grid[near]]
            which.append(np.full(near.size + 1, g))
            rivals = count_ + 1 + np.arange(near.size)
            pairs.append(np.stack([np.full(near.size, count_), rivals], axis=1))
            owner.append(np.full(near.size, c))
            count_ += near.size + 1
    if not pairs:
        return True
    pair = np.concatenate(pairs)
    if pair.shape[0] > VERIFY_REFITS:
        return False
    own = np.concatenate(owner)
    ref = (pts.chi2[own], pts.dof[own], pts.inflation[own])
    z_refit, _ = _refitted(
        atlas, np.concatenate(which), loc, model, np.concatenate(ends), pair, ref, rows, prefix,
        pts.unit, spread[own, prefix],
    )  # fmt: skip
    return bool(np.all(z_refit >= separation))


def _refit_subset(
    atlas: _Atlas,
    which: np.ndarray,
    loc: Localization,
    model: _Model,
    ends: FloatArray,
    pairs: np.ndarray,
    reference: tuple[FloatArray, FloatArray, FloatArray],
    rows: tuple[FloatArray, FloatArray, FloatArray],
    unit: float,
    spread: FloatArray,
    sel: np.ndarray,
    prefix: int,
) -> FloatArray:
    """:func:`_refitted` of the probe pairs ``sel`` at ``prefix`` (``spread`` (pairs, NEW_ROWS,
    F): each pair's truth's sigma after each prefix), their separations."""
    ref = (reference[0][sel], reference[1][sel], reference[2][sel])
    return _refitted(
        atlas, which, loc, model, ends, pairs[sel], ref, rows, prefix, unit, spread[sel, prefix]
    )[0]


def _first_refitted(
    sep: FloatArray,
    own: np.ndarray,
    centre_pairs: int,
    separation: float,
    usable: NDArray[np.bool_],
    refit: Callable[[np.ndarray, int], FloatArray],
) -> tuple[int, FloatArray] | None:
    """The first of up to :data:`NONLINEAR_TRIES` prefixes (among ``usable``, (NEW_ROWS,),
    where at most :data:`NONLINEAR_PAIRS` probe pairs are in the way) at which every probe
    pair in the way (linearized separation ``sep`` (pairs, NEW_ROWS) under
    ``separation``) separates or merges when refitted (``refit(pairs, prefix)``), and
    each centre pair's separation there (``own``: each probe pair's centre pair);
    None when none does."""
    blocking = sep < separation
    count = np.sum(blocking, axis=0)
    tries = np.nonzero(usable & (count <= NONLINEAR_PAIRS))[0]
    if tries.size > NONLINEAR_TRIES:
        tries = tries[np.linspace(0, tries.size - 1, NONLINEAR_TRIES).round().astype(int)]
    for k in tries:
        sel = np.nonzero(blocking[:, k])[0]
        column = sep[:, k].copy()
        if sel.size:
            column[sel] = refit(sel, int(k))
            if np.any(column[sel] < separation):
                continue
        per_centre = np.full(centre_pairs, np.inf)
        np.minimum.at(per_centre, own, column)
        return int(k), per_centre
    return None


#: Two fingers, a roll of one finger that the linearized test passed: the prefixes checked
#: against the whole torus (:func:`_held_finger_checked`) at most.
HELD_FINGER_CHECKS = 4


def _held_finger_checked(ok: NDArray[np.intp], clear: Callable[[int], bool]) -> NDArray[np.intp]:
    """The prefixes of ``ok`` (increasing row indices where the linearized test separates
    every pair) from the first one ``clear`` passes on: ``ok[0]``, then the first at
    least twice as long as the last one tried, :data:`HELD_FINGER_CHECKS` at most
    (none: empty). ``clear(j)``: whether no rival is left after row ``j``.

    A roll of one finger leaves the other where the log's readings alone put it: the
    probes stand for the candidates' windows and the log's bands, and a contact pair
    that none of them stands for (the rolling finger's contact as the truth's, the
    other anywhere along the valley its readings leave) can still fit after the roll
    (an ellipse: after an advised 11 mm of finger 0 alone, a pair with finger 1 34 mm,
    5 sigma, from the truth's fitted within 11.5 of the truth's chi2). So such a roll
    stands only where no contact pair anywhere on the torus is left
    (:func:`_no_rival_left`), as a roll the refits shortened does.
    """
    j, tried = 0, 0
    while j < ok.size and tried < HELD_FINGER_CHECKS:
        if clear(int(ok[j])):
            return ok[j:]
        tried += 1
        j = int(np.searchsorted(ok, 2 * int(ok[j]) + 1))
    return ok[:0]


def _option_length(
    atlas: _Atlas,
    loc: Localization,
    model: _Model,
    pts: _Points,
    cpairs: np.ndarray,
    direction: FloatArray,
    max_roll: float,
    separation: float,
    rolled: FloatArray,
    reads_per_second: float,
    speeds: FloatArray,
    width_limit: float,
    bands: Sequence[FloatArray] | None = None,
    disk_gap: float | None = None,
    variants: FloatArray | None = None,
    possible: NDArray[np.bool_] | None = None,
) -> tuple[float, float, bool, FloatArray, bool]:
    """The shortest roll along ``direction`` that separates every centre pair and leaves
    every centre's own +-3 sigma narrower than ``width_limit`` distinct units (two
    fingers: and keeps the disks apart for every centre, :func:`_meeting`). ``variants``:
    the centres' sigmas for their truth variants (:func:`_variant_sigma`); ``possible``:
    the centres that could be the truth (:func:`_could_be_truth`; default all).

    Returns (fraction of ``max_roll``, its smallest separation, whether it
    separates all, each centre pair's best separation along the way, whether
    the disks would meet along it).
    """
    nf = pts.end.shape[1]
    at = pts if variants is None else dataclasses.replace(pts, sigma=variants)
    base = float(np.max(np.abs(rolled))) + pts.unit
    if nf == 1:  # the whole outline: a location no candidate stands for may fit later
        base = max(p.perimeter for p in atlas.profiles) / 2
    window, span = base, max_roll
    best = np.full(cpairs.shape[0], -np.inf)
    found = (1.0, -math.inf, False)
    meets = separated = False
    verified: tuple[float, float, bool] | None = None  # a pass's roll the torus check cleared
    for _ in range(PASSES):
        reach = min(window, base) if nf == 1 else window  # one finger: half the outline at most
        grid = _rival_grid(reach, pts.unit, nf, cpairs.shape[0])
        probes, which = _all_probes(atlas, at, window, grid, bands)
        rows, owner = [], []
        for k, (ct, cc) in enumerate(cpairs):
            tt, rr = np.meshgrid(probes.truth[ct], probes.rival[cc], indexing="ij")
            tt, rr = tt.ravel(), rr.ravel()
            g = int(pts.shape[ct])
            if g == pts.shape[cc]:
                prof, sym = atlas.profiles[g], atlas.symmetries[g]
                apart = _apart(probes.end[tt], probes.end[rr], sym, prof.perimeter, pts.unit)
            else:  # on two outlines: always two hypotheses
                apart = np.ones(tt.shape, dtype=bool)
            rows.append(np.stack([tt[apart], rr[apart]], axis=1))
            owner.append(np.full(int(np.count_nonzero(apart)), k))
        pairs = np.concatenate(rows) if rows else np.zeros((0, 2), dtype=int)
        own = np.concatenate(owner) if owner else np.zeros(0, dtype=int)
        truth_centre = cpairs[own, 0]
        roll = direction * span
        duration = float(np.max(np.abs(roll) / speeds))
        sep, raw, sigma = _separations(
            atlas,
            which,
            loc,
            model,
            probes.end,
            pairs,
            (pts.chi2[truth_centre], pts.dof[truth_centre], pts.inflation[truth_centre]),
            rolled,
            roll,
            reads_per_second * duration,
            max(2 * reach / max(grid - 1, 1), pts.unit),
            pts.unit,
            (np.array([t[0] for t in probes.truth]), pts.inflation),
        )
        per_centre = np.full((cpairs.shape[0], NEW_ROWS), np.inf)
        np.minimum.at(per_centre, own, sep)
        if nf == 2:  # where every probe slid far (one finger: the window is the outline)
            sep = np.where(np.isinf(per_centre)[own], raw, sep)
            per_centre[:] = np.inf
            np.minimum.at(per_centre, own, sep)
        cut = NEW_ROWS
        if nf == 2:  # only the prefixes that keep the disks apart (for every centre)
            meet = _meeting(atlas, pts, model.radii, roll, speeds, disk_gap)
            if np.any(meet):
                meets, cut = True, int(np.argmax(meet))
                per_centre[:, cut:] = -np.inf
        best = np.maximum(best, np.max(per_centre, axis=1, initial=-np.inf))
        worst = np.min(per_centre, axis=0, initial=np.inf)
        worst[cut:] = -np.inf
        # and each candidate, were it the truth, pinned down to fewer than the refusal's
        # `max_candidates` distinct locations (its +-3 sigma counted as the refusal counts)
        narrow = np.all(6 * np.max(sigma, axis=2) < width_limit * pts.unit, axis=0)
        ok = np.nonzero((worst >= separation) & narrow)[0]
        hit = None
        checked = False  # a roll of one finger the whole torus cleared
        if nf == 2:  # an earlier prefix where the rivals in the way refit onto the truth
            usable = narrow.copy()
            usable[min(int(ok[0]) if ok.size else cut, cut) :] = False
            rows_ = _rows(loc, rolled, roll, reads_per_second * duration)
            reference = (pts.chi2[truth_centre], pts.dof[truth_centre], pts.inflation[truth_centre])
            refit = functools.partial(
                _refit_subset, atlas, which, loc, model, probes.end, pairs, reference, rows_,
                pts.unit, sigma[truth_centre],
            )  # fmt: skip
            hit = _first_refitted(sep, own, cpairs.shape[0], separation, usable, refit)
            if hit is not None and not _no_rival_left(
                atlas, at, model, loc, rows_, hit[0], separation, sigma, possible
            ):
                hit = None
            if hit is not None:
                per_centre[:, hit[0]] = hit[1]
                worst[hit[0]] = float(np.min(hit[1], initial=np.inf))
                ok = np.array([hit[0]])
            elif ok.size and np.any(direction == 0):

                def clear(
                    j: int,
                    rows_: tuple[FloatArray, FloatArray, FloatArray] = rows_,
                    spread: FloatArray = sigma,
                ) -> bool:
                    return _no_rival_left(
                        atlas, at, model, loc, rows_, j, separation, spread, possible
                    )

                ok = _held_finger_checked(ok, clear)
                checked = bool(ok.size)
        k = int(ok[0]) if ok.size else int(np.argmax(worst))
        length = span * (k + 1) / NEW_ROWS
        now = (length / max_roll, float(worst[k]), bool(ok.size))
        if verified is not None and (not ok.size or now[0] >= verified[0]):
            found = verified  # a shorter roll, checked against the whole torus, stands
            break
        found = now
        if hit is not None or checked:
            verified = now
        if not ok.size:
            if not separated or span >= max_roll:
                break
            # the wider window found rivals the roll found before does not separate: longer
            span = min(max_roll, 2.0 * span)
            window = max(window, base + span)
            continue
        separated = True
        wider = base + length
        finer = min(max_roll, 2.0 * length)
        if wider <= 1.05 * window and finer >= 0.95 * span:
            break
        window, span = max(window, wider), finer
    return (*found, best, meets)


def next_roll(
    profile: Profile,
    loc: Localization,
    *,
    separation: float = SEPARATION,
    fingers: tuple[int, ...] | None = None,
    max_roll: float | None = None,
    rolled: tuple[float, ...] | None = None,
    symmetry_tolerance: float = SYMMETRY_TOLERANCE,
    max_candidates: int = defaults.MAX_CANDIDATES,
    disk_gap: float | None = None,
) -> Advice:
    """The shortest further rolls after which the candidates of ``loc`` are told apart.

    Parameters
    ----------
    profile : Profile
        The outline the localization was computed on.
    loc : Localization
    separation : float
        Margin in sigma beyond the acceptance limit every pair must reach.
    fingers : tuple of int, optional
        The fingers that may roll (default: all of the localization's).
    max_roll : float, optional
        Longest roll per finger considered, metres (default: the perimeter).
    rolled : tuple of float, optional
        Each finger's signed arc length rolled over the readings localized on
        (default: the localization's :attr:`~Localization.rolled`, else the
        best candidate's start-to-end difference).
    symmetry_tolerance : float
        As in :func:`symmetry_of`.
    max_candidates : int
        The roll must also leave every candidate (were it the truth) narrower
        than this many distinct locations, as the too-little-information
        refusal counts them (:func:`~tactloc.localize.run.equivalent_candidates`),
        so that rolling as advised is not refused again.
    disk_gap : float, optional
        Two fingers: the distance between the two disk centres now (m), as the
        hand's own kinematics gives it. A roll must keep the disks apart for
        every candidate that could be the truth; without it every candidate
        counts, and a candidate whose fingers sit side by side (which the hand
        would rule out at once) can forbid every roll. With it, only
        candidates whose disks are that far apart count
        (:data:`DISK_GAP_TOLERANCE`).

    Returns
    -------
    Advice

    Raises
    ------
    ParameterError
        A separation, finger or roll out of range.
    """
    return next_roll_among(
        [(profile, loc)],
        separation=separation,
        fingers=fingers,
        max_roll=max_roll,
        rolled=rolled,
        symmetry_tolerance=symmetry_tolerance,
        max_candidates=max_candidates,
        disk_gap=disk_gap,
    )


def next_roll_among(
    outlines: Sequence[tuple[Profile, Localization]],
    *,
    separation: float = SEPARATION,
    fingers: tuple[int, ...] | None = None,
    max_roll: float | None = None,
    rolled: tuple[float, ...] | None = None,
    symmetry_tolerance: float = SYMMETRY_TOLERANCE,
    max_candidates: int = defaults.MAX_CANDIDATES,
    between_outlines: bool = False,
    disk_gap: float | None = None,
) -> Advice:
    """:func:`next_roll` for the candidates of one log on several outlines (which part is it):
    the roll after which the candidates of only one outline can remain.

    ``outlines`` pairs each profile with the log's localization on it (the same
    readings, noise and priors: :func:`tactloc.recognition.recognize` makes
    them so; the first one's are used). Candidates on two outlines are always
    two hypotheses; on one outline as in :func:`next_roll`. The advice's
    ``candidate_shapes`` gives each considered candidate's outline (an index
    into ``outlines``), and each :class:`CandidatePair` its ``shapes``. With
    ``between_outlines`` only candidates on different outlines must be told
    apart (which part it is, not where on it).
    """
    if not outlines:
        raise ParameterError("`outlines` must hold at least one (profile, localization)",
                             parameters=("outlines",))  # fmt: skip
    _profile, loc = outlines[0]
    p = min(prof.perimeter for prof, _ in outlines)
    nf = loc.fingers
    if not (math.isfinite(separation) and separation >= 0):
        raise ParameterError(
            f"`separation` = {separation!r} must be a finite number of sigma >= 0",
            parameters=("separation",),
        )
    if max_roll is None:
        max_roll = max(prof.perimeter for prof, _ in outlines)
    if not (math.isfinite(max_roll) and max_roll > 0):
        raise ParameterError(
            f"`max_roll` = {max_roll!r} must be a positive length (m)", parameters=("max_roll",)
        )
    if disk_gap is not None and not (math.isfinite(disk_gap) and disk_gap > 0):
        raise ParameterError(
            f"`disk_gap` = {disk_gap!r} must be the disk centres' distance, a positive length (m)",
            parameters=("disk_gap",),
        )
    fingers = tuple(range(nf)) if fingers is None else tuple(sorted(set(fingers)))
    if not fingers or any(f < 0 or f >= nf for f in fingers):
        raise ParameterError(
            f"`fingers` = {list(fingers)} must name fingers of the localization's "
            f"{nf} (0{' or 1' if nf == 2 else ''})",
            parameters=("fingers",),
        )
    feasible = [c for c in loc.candidates if c.feasible]
    first = (feasible or list(loc.candidates))[0]
    ks = sorted(first.contacts, key=lambda k: k.finger)
    radii = tuple(k.radius for k in ks)
    if rolled is None:
        rolled = loc.rolled or tuple(float(cyclic_difference(k.s_end, k.s_start, p)) for k in ks)
    rolled_arr = np.array(rolled, dtype=float)
    span = max(loc.t_end - loc.t_start, 0.0)
    dt = span / max(loc.readings - 1, 1)
    from tactloc.localize.run import DISTINCT_FRACTION

    independent = nf > 1 and all(_offset_fitted(lg) for _, lg in outlines)
    atlas = _Atlas(
        tuple(prof for prof, _ in outlines),
        tuple(
            dataclasses.replace(symmetry_of(prof, symmetry_tolerance), independent=independent)
            for prof, _ in outlines
        ),
    )
    unit = DISTINCT_FRACTION * p
    parts = []
    for g, (prof, lg) in enumerate(outlines):
        one = _points(lg, prof.perimeter, unit, dt)
        parts.append(dataclasses.replace(one, shape=np.full(one.end.shape[0], g)))
    pts = _joined(parts)
    kind = "one" if nf == 1 else ("free" if loc.object_free else "pair")

    def per_finger(values: tuple[float, ...], g: int) -> float:
        return float(values[min(g, len(values) - 1)]) if values else 0.0

    def precision(sigma: float) -> float:
        return 1.0 / sigma**2 if sigma > 0 else 0.0

    model = _Model(
        kind,
        radii,
        tuple(
            (
                precision(per_finger(loc.radius_sigma, g)),
                precision(per_finger(loc.gain_sigma, g)),
                precision(per_finger(loc.latency_sigma, g)),
            )
            for g in range(nf)
        ),
    )
    pairs, twins = _pairs_among(atlas, pts)
    if between_outlines:
        pairs = pairs[pts.shape[pairs[:, 0]] != pts.shape[pairs[:, 1]]]
        twins = {}
    truth = _could_be_truth(atlas, pts, radii, disk_gap) if nf == 2 else None
    if truth is not None:  # a centre the hand's disk distance rules out is no truth to
        pairs = pairs[truth[pairs[:, 0]]]  # tell apart from (but a rival still)
    sigma_t = max(
        theta_sigma(prof, loc.noise, radii[0])
        if nf == 1
        else pair_theta_sigma(prof, loc.noise, (radii[0], radii[1]))
        for prof in atlas.profiles
    )
    keys = list(dict.fromkeys(zip(pts.shape.tolist(), pts.candidate.tolist(), strict=True)))
    considered = tuple(int(c) for _, c in keys)
    speeds = np.abs(rolled_arr) / span if span > 0 else np.zeros(nf)
    notes: list[str] = []
    if not np.any(speeds > 0):
        speeds = np.full(nf, FALLBACK_SPEED)
        notes.append(
            f"the log did not roll: the new readings are counted at {FALLBACK_SPEED:g} m/s and "
            "the log's reading rate"
        )
    speeds = np.where(speeds > 0, speeds, np.max(speeds))
    rate = loc.readings / span if span > 0 else float(loc.readings)
    options: list[tuple[RollOption, FloatArray]] = []
    best_pair = np.full(pairs.shape[0], -np.inf)
    finite = np.where(np.isfinite(pts.sigma), pts.sigma, np.inf)
    wide = bool(np.any(6 * np.max(finite, axis=1) >= max_candidates * pts.unit))
    if wide:
        notes.append(
            f"a candidate's +-3 sigma spans {max_candidates} or more distinct locations "
            f"({100 * DISTINCT_FRACTION:g} % of the perimeter each, as the too-little-information "
            "refusal counts them): the roll must also pin it down"
        )
    wide = wide and not between_outlines
    scan = nf == 2 and 0 < pts.end.shape[0] <= BAND_MAX_CENTRES and pairs.shape[0] > 0
    bands = _bands(atlas, pts, model, loc, rolled_arr) if scan else None
    variants = _variant_sigma(atlas, pts, model, loc, rolled_arr) if pairs.shape[0] else None
    for d in _direction_set(fingers, nf) if pairs.shape[0] or wide else ():
        frac, worst, ok, best, meets = _option_length(
            atlas, loc, model, pts, pairs, d, max_roll, separation, rolled_arr, rate, speeds,
            max_candidates, bands, disk_gap, variants, truth,
        )  # fmt: skip
        best_pair = np.maximum(best_pair, best)
        length = d * max_roll * frac
        opt = RollOption(
            rolls=tuple(
                _finger_roll(outlines, keys, g, float(length[g]), radii[g])
                for g in range(nf)
                if length[g] != 0.0
            ),
            min_separation_sigma=worst,
            separates_all=ok,
            disks_meet=meets,
        )
        options.append((opt, d))
    single = [o for o, d in options if np.count_nonzero(d) == 1]
    ordered = sorted(
        (o for o, _ in options),
        key=lambda o: (not o.separates_all, o.total_length if o.separates_all else 0.0,
                       -o.min_separation_sigma),
    )  # fmt: skip
    best_single = None
    if nf == 2 and single:
        best_single = sorted(
            single,
            key=lambda o: (not o.separates_all, o.total_length if o.separates_all else 0.0,
                           -o.min_separation_sigma),
        )[0]  # fmt: skip
    many = len(outlines) > 1
    unseparated: list[CandidatePair] = [
        CandidatePair(
            (a, b),
            "indistinguishable",
            shift=next((x for x in shifts if x != 0.0), 0.0),
            shapes=(g, g) if many else None,
            finger_shifts=shifts,
        )
        for (g, a, b), shifts in sorted(twins.items())
    ]
    if pairs.shape[0]:
        missed: dict[tuple[int, int, int, int], float] = {}
        for (a, b), z in zip(pairs, best_pair, strict=True):
            if z >= separation:
                continue
            ka = (int(pts.shape[a]), int(pts.candidate[a]))
            kb = (int(pts.shape[b]), int(pts.candidate[b]))
            lo, hi = min(ka, kb), max(ka, kb)
            key = (*lo, *hi)
            missed[key] = min(missed.get(key, math.inf), float(z))
        unseparated += [
            CandidatePair(
                (ca, cb), "not_separated", separation_sigma=z, shapes=(ga, gb) if many else None
            )
            for (ga, ca, gb, cb), z in sorted(missed.items())
        ]
    return Advice(
        separation=float(separation),
        sigma_theta=float(sigma_t),
        max_roll=float(max_roll),
        candidates=considered,
        candidate_ends=tuple(
            tuple(
                float(k.s_end)
                for k in sorted(outlines[g][1].candidates[c].contacts, key=lambda k: k.finger)
            )
            for g, c in keys
        ),
        candidate_shapes=tuple(g for g, _ in keys) if many else (),
        options=tuple(ordered),
        best_single_finger=best_single,
        unseparated=tuple(unseparated),
        symmetry=atlas.symmetries[0],
        notes=tuple(notes),
        disk_gap=disk_gap,
    )


def _offset_fitted(loc: Localization) -> bool:
    """Whether the localization fitted its fingers' angle offset (not calibrated angles);
    a localization that does not say (read from an older document) counts as fitted."""
    said = [c.fitted for c in loc.candidates if c.fitted is not None]
    if not said:
        return True
    return any(n.startswith("offset") for f in said for n in f.names)


def _finger_roll(
    outlines: Sequence[tuple[Profile, Localization]],
    keys: list[tuple[int, int]],
    finger: int,
    length: float,
    radius: float,
) -> FingerRoll:
    """Finger ``finger``'s roll of ``length`` with the rotation each candidate (outline,
    index) needs on its own outline."""
    rot = []
    for g, c in keys:
        prof, lg = outlines[g]
        e = next(k.s_end for k in lg.candidates[c].contacts if k.finger == finger)
        rot.append(float(prof.total_curvature(e, e + length)) + length / radius)
    return FingerRoll(
        finger=finger,
        length=float(length),
        delta_u=float(-length / radius),
        finger_rotation=tuple(rot),
    )
