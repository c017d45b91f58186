"""The typed reports the library returns: a result with what it was computed from.

A :class:`LocalizationReport` is what ``localize`` returns and what
:func:`tactloc.io.results.read_localization` reads back from JSON (then without
the runtime fields); a :class:`PlanReport` likewise for grasp plans. Every layer
above the core (plan-grasp, plot, the Foxglove writers) takes these, never a
JSON dict.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from tactloc import defaults
from tactloc.geometry.profile import Profile
from tactloc.localize.readings import Readings
from tactloc.localize.result import Candidate, Localization
from tactloc.series import TactileLog

if TYPE_CHECKING:  # the planner is imported where a plan is made, not by every command
    from tactloc.grasp.plan import GraspPlan
    from tactloc.localize.advice import Advice

__all__ = [
    "AdviceReport",
    "AdvisedRolls",
    "LocalizationReport",
    "PlanReport",
    "Recognition",
    "ShapeFit",
]


@dataclass(frozen=True)
class LocalizationReport:
    """A localization of one log on one outline (the ``kind: localization`` document).

    Attributes
    ----------
    log : str
        The log's path as given.
    shape, shape_sha256 : str
        The outline's name and the sha256 of its definition.
    perimeter : float
        Metres.
    result : Localization
    notes : tuple of str
        What the user should know (also printed as warnings).
    profile, log_data, readings
        What it was computed from, in the process that computed it (None when
        read back from JSON).
    advice : Advice or None
        With ``advise``: the roll that would tell the candidates apart.
    """

    log: str
    shape: str
    shape_sha256: str
    perimeter: float
    result: Localization
    notes: tuple[str, ...] = ()
    profile: Profile | None = None
    log_data: TactileLog | None = None
    readings: Readings | None = None
    #: which roll would tell the candidates apart (``localize --advise``)
    advice: Advice | None = None

    @property
    def feasible(self) -> tuple[Candidate, ...]:
        """The feasible candidates, best first."""
        return tuple(c for c in self.result.candidates if c.feasible)

    def check_shape(self, shape: str, shape_sha256: str, where: str) -> None:
        """Refuse (:class:`~tactloc.errors.ResultError`) a localization computed on another
        outline than ``shape`` (``where`` names the document in the message)."""
        from tactloc.errors import ResultError

        if self.shape_sha256 != shape_sha256:
            raise ResultError(
                f"{where}: the localization was computed on outline {self.shape!r} "
                f"(sha256 {self.shape_sha256[:12]}...), not on {shape!r} "
                f"(sha256 {shape_sha256[:12]}...); localize again with this shape"
            )

    def grasp_start(self, shape: str, shape_sha256: str, where: str) -> Candidate:
        """The candidate a grasp on outline ``shape`` is planned from: the best feasible one.

        Raises
        ------
        ResultError
            When the localization was computed on another outline, is not a
            two-finger localization, or has no feasible candidate (``where``
            names the document in the message).
        """
        from tactloc.errors import ResultError

        self.check_shape(shape, shape_sha256, where)
        if self.result.fingers != 2:
            raise ResultError(
                f"{where}: a grasp needs a two-finger localization, not {self.result.fingers} "
                "finger"
            )
        if not self.feasible:
            raise ResultError(f"{where}: the localization has no feasible candidate to plan from")
        best = self.feasible[0]
        free = [k.finger for k in best.contacts if k.s_start_range is not None]
        if free:
            from tactloc.errors import InsufficientDataError

            which = " and ".join(f"finger {i}" for i in free)
            raise InsufficientDataError(
                f"{where}: the best candidate does not place {which}: it rolled only along a "
                "straight edge (or an arc), anywhere on which the readings fit equally; roll "
                "it onto a fillet or a corner of another curvature first"
            )
        return best


@dataclass(frozen=True)
class PlanReport:
    """A grasp plan on one outline (the ``kind: grasp_plan`` document).

    Attributes
    ----------
    shape, shape_sha256 : str
    perimeter : float
    plan : GraspPlan
    t_ref_ns : int
        The recording's time reference (ns); the plan starts ``t_start`` s after it.
    t_start : float
    ambiguous : bool
        The localization planned from had more than one feasible candidate.
    resolution : int
        Grid samples over the perimeter the plan was computed at.
    profile : Profile or None
        The outline's profile at that resolution, in the process that planned
        (None when read back from JSON).
    """

    shape: str
    shape_sha256: str
    perimeter: float
    plan: GraspPlan
    t_ref_ns: int = 0
    t_start: float = 0.0
    ambiguous: bool = False
    resolution: int = defaults.RESOLUTION
    profile: Profile | None = None
    #: the 2x2 covariance (m^2) of the start contacts (finger 0's, finger 1's), from the
    #: localization planned from (None when it did not give one)
    start_covariance: tuple[tuple[float, float], tuple[float, float]] | None = None
    #: the localization planned from, its planned-from candidate alone: what a replan
    #: (``plan-grasp --replan``) continues from
    start_localization: LocalizationReport | None = None
    #: what the user should know (a replan that could not keep the targets or the time)
    notes: tuple[str, ...] = ()


@dataclass(frozen=True)
class AdviceReport:
    """Which roll to make next for a localization (the ``kind: next_roll`` document).

    Attributes
    ----------
    localization : LocalizationReport
        The localization advised on (its candidates are the advice's).
    advice : Advice
    refusal : str or None
        The too-little-information refusal the localization ended in, when it
        did (``localize --advise``: the candidates are those it refused to list).
    """

    localization: LocalizationReport
    advice: Advice
    refusal: str | None = None


@dataclass(frozen=True)
class AdvisedRolls:
    """What a figure needs of a ``next_roll`` document (or a localization's ``advice``):
    each candidate's current contacts and the best option's signed roll per finger (m)."""

    ends: tuple[tuple[float, ...], ...]
    rolls: tuple[tuple[int, float], ...]
    summary: str


@dataclass(frozen=True)
class ShapeFit:
    """How one shape (or its mirror image) fits the log.

    ``status``: ``fits`` (a localization), ``refused`` (too little information:
    not rejected either), ``rejected`` (no location fits: the acceptance test
    rejects the shape) or ``error`` (the shape file is bad: left out).
    """

    name: str
    source: str
    sha256: str
    flipped: bool
    status: str
    report: LocalizationReport | None = None
    reason: str | None = None
    exit_status: int = 0
    score: float | None = None
    parameters: tuple[str, ...] = ()


@dataclass(frozen=True)
class Recognition:
    """The shapes ranked for one log (the ``kind: recognition`` document)."""

    log: str
    shapes: tuple[ShapeFit, ...]
    recognized: ShapeFit | None
    duplicates: tuple[tuple[str, str], ...] = ()
    #: (shape a, shape b, b's perimeter / a's) of outlines that are scaled copies
    similar: tuple[tuple[str, str, float], ...] = ()
    notes: tuple[str, ...] = ()
    #: when several shapes fit: the roll after which only one can (candidate_shapes index
    #: into :attr:`fitting`)
    advice: Advice | None = None

    @property
    def fitting(self) -> tuple[ShapeFit, ...]:
        """The shapes that fit, best score first."""
        return tuple(s for s in self.shapes if s.status == "fits")


@dataclass(frozen=True)
class FollowUpdate:
    """One line of ``tactloc localize --follow``: the localization as it stands.

    Attributes
    ----------
    report : LocalizationReport
        The candidates (empty while ``insufficient`` before any search, and once ``lost``).
    state : str
        ``insufficient``, ``unique``, ``ambiguous`` or ``lost``
        (:class:`tactloc.localize.online.Localizer`).
    t : float or None
        The last instant the candidates account for, s after ``t_ref_ns``.
    final : bool
        The input has ended: this is the localization of the whole input.
    reason : str or None
        Why ``insufficient`` (after a search) or ``lost``.
    lost_at : float or None
        From when nothing fits (s after ``t_ref_ns``), when ``lost``.
    """

    report: LocalizationReport
    state: str
    t: float | None
    final: bool = False
    reason: str | None = None
    lost_at: float | None = None
