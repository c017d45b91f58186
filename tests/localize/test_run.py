"""End-to-end localization checks: slip (consistent_until), another object, too little information."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from tactloc.api import localize, simulate_log
from tactloc.errors import InsufficientDataError, NoSolutionError, TactlocError
from tactloc.geometry.profile import Profile
from tactloc.io.log_file import read_log, write_log
from tactloc.io.results import localization_to_json
from tactloc.localize.run import equivalent_candidates
from tactloc.series import TimeSeries
from tests.conftest import SAMPLE_LOGS, SHAPES

KIDNEY = SHAPES / "kidney.yaml"


def _slipped(
    tmp_path: Path, name: str, finger: int, at_fraction: float, jump: float
) -> tuple[Path, float]:
    """A sample log whose finger's contact jumps by ``jump`` rad at a fraction of its span."""
    log = read_log(SAMPLE_LOGS / f"{name}.mcap")
    f = log.fingers[finger]
    t = (f.u.t_ns - log.t_ref_ns) / 1e9
    t_slip = float(at_fraction * t[-1])
    u = TimeSeries(f.u.t_ns, f.u.value + np.where(t > t_slip, jump, 0.0))
    fingers = list(log.fingers)
    fingers[finger] = dataclasses.replace(f, u=u)
    out = tmp_path / f"{name}-slipped.mcap"
    write_log(dataclasses.replace(log, fingers=tuple(fingers)), out)
    return out, t_slip


@pytest.mark.parametrize("fraction", [0.3, 0.5, 0.8])
def test_a_slip_is_found_and_the_consistent_part_localized(tmp_path: Path, fraction: float) -> None:
    path, t_slip = _slipped(tmp_path, "one-finger-kidney-noisy", 0, fraction, 0.3)
    rep = localize(path, KIDNEY)
    until = rep.result.consistent_until
    assert until is not None
    # the last consistent reading is the last one before the slip, give or take a sample
    assert t_slip - 0.03 <= until <= t_slip + 1e-9
    doc = localization_to_json(rep)
    assert doc["consistent_until"] == until
    assert any(
        "the readings stop fitting from t = " in n and "(a finger slipped or lost contact)" in n
        for n in doc["notes"]
    )
    best = rep.result.candidates[0].contacts[0]
    truth = rep.log_data.ground_truth.contact_s[0][0]
    assert abs(best.s_start - truth) < 5 * best.sigma_s + 1e-4


@pytest.mark.slow
def test_a_slip_of_one_of_two_fingers_is_found(tmp_path: Path) -> None:
    path, t_slip = _slipped(tmp_path, "two-finger-kidney-noisy", 1, 0.7, -0.25)
    rep = localize(path, KIDNEY)
    until = rep.result.consistent_until
    assert until is not None
    assert t_slip - 0.05 <= until <= t_slip + 1e-9
    truth = rep.log_data.ground_truth
    k0, k1 = rep.result.candidates[0].contacts
    # within 3 sigma (the latency and radius priors make sigma_s about 1 mm here)
    assert abs(k0.s_start - truth.contact_s[0][0]) < 3 * k0.sigma_s
    assert abs(k1.s_start - truth.contact_s[1][0]) < 3 * k1.sigma_s


def test_a_consistent_log_has_no_consistent_until() -> None:
    rep = localize(SAMPLE_LOGS / "one-finger-kidney-noisy.mcap", KIDNEY)
    assert rep.result.consistent_until is None
    assert localization_to_json(rep)["consistent_until"] is None


@pytest.mark.parametrize(
    ("log", "shape", "what", "why"),
    [
        (
            "two-finger-kidney-noisy",
            "ellipse",
            "pair of locations",
            "less than the 20% taken for a slip",
        ),
        ("one-finger-ellipse-clean", "clover", "location", "less than the 20% taken for a slip"),
        # here 47% of the log fits the ellipse, but only barely: not a slip
        ("one-finger-kidney-noisy", "ellipse", "location", "and only barely (best chi2 "),
        ("one-finger-kidney-noisy", "cam", "location", "as readings from another object do"),
    ],
)
def test_a_log_from_another_object_has_no_fit(log: str, shape: str, what: str, why: str) -> None:
    with pytest.raises(NoSolutionError) as info:
        localize(SAMPLE_LOGS / f"{log}.mcap", SHAPES / f"{shape}.yaml")
    assert info.value.exit_status == 3
    msg = str(info.value)
    assert msg.startswith(f"no {what} fits the readings: the best chi2 is ")
    assert "inf" not in msg.split("best chi2 is ")[1].split()[0]  # a finite best residual
    assert "the log may come from another object, or a finger slipped; " in msg
    assert why in msg
    if "taken for a slip" in why:  # the shortest prefix a slip leaves was tried, and failed
        assert "not even those up to t = " in msg
    else:
        assert "only the readings up to" in msg


def test_readings_that_fit_before_a_slip_but_nowhere_after_it_are_no_slip(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The clean two-finger ellipse log on the kidney: its first half fits a stretch of the
    kidney within the noise floor, the second half fits nowhere. A slip would leave the
    fingers rolling on the kidney, so the readings after it would fit somewhere: refused,
    both causes named; with that check off, the old answer (a slip) comes back."""
    from tactloc.localize import run

    log = SAMPLE_LOGS / "two-finger-ellipse-clean.mcap"
    with pytest.raises(
        NoSolutionError,
        match=r"only the readings up to t = [0-9.]+ s \(52% of .*\) fit, but the readings after "
        r"t = [0-9.]+ s fit nowhere either \(best chi2 [0-9.e+]+ with \d+ degrees of freedom\): "
        r"after a slip the fingers roll on on the same object, so one slip does not explain "
        r"the misfit; a finger kept slipping, or the log comes from another object",
    ) as info:
        localize(log, KIDNEY)
    assert info.value.exit_status == 3
    monkeypatch.setattr(run, "SLIP_AFTER_FRACTION", 2.0)
    assert localize(log, KIDNEY).result.consistent_until is not None


def test_an_early_slip_needs_a_lower_min_consistent(tmp_path: Path) -> None:
    path, t_slip = _slipped(tmp_path, "one-finger-kidney-noisy", 0, 0.15, 0.3)
    with pytest.raises(NoSolutionError, match=r"less than the 20% taken for a slip"):
        localize(path, KIDNEY)
    rep = localize(path, KIDNEY, min_consistent=0.1, max_candidates=None)
    assert rep.result.consistent_until is not None
    assert t_slip - 0.03 <= rep.result.consistent_until <= t_slip + 1e-9


@pytest.mark.parametrize(
    ("log", "at"),
    [
        ("one-finger-kidney-noisy", [0.02, 0.04]),
        ("one-finger-kidney-noisy", [0.02, 0.03, 0.05, 0.07, 0.1]),
        ("two-finger-kidney-noisy", [0.02, 0.04, 0.06, 0.08]),
    ],
)
def test_barely_rolling_carries_too_little_information(log: str, at: list[float]) -> None:
    with pytest.raises(
        InsufficientDataError,
        match=(
            r"^the readings carry too little information: finger 0 rolled [0-9.]+ mm of the "
            r"303.7 mm perimeter, and the \d+ feasible candidates that fit are as ambiguous as \d+ "
            r"distinct ones \(at least 20 is too many\); roll (finger [01] (forward|backward) "
            r"[0-9.]+ mm \(until u has changed by [-+][0-9.]+ rad\)( and )?)+ to tell them apart "
            r"\(`advise` says more\), or lift the `max_candidates` limit to list them all$"
        ),
    ) as info:
        localize(SAMPLE_LOGS / f"{log}.mcap", KIDNEY, at=at)
    assert info.value.exit_status == 1
    # the limit can be lifted
    rep = localize(SAMPLE_LOGS / f"{log}.mcap", KIDNEY, at=at, max_candidates=None)
    assert len(rep.result.candidates) >= 1


def test_one_very_uncertain_candidate_is_refused_in_the_singular(tmp_path: Path) -> None:
    """Two fingers on a limacon twice the bundled size: one candidate fits, its +-3 sigma
    as wide as 29 distinct locations."""
    shape = tmp_path / "big-limacon.yaml"
    text = (SHAPES / "limacon.yaml").read_text()
    shape.write_text(text.replace("curve:\n", "curve:\n  scale: 2.0\n", 1))
    doc = {
        "shape": str(shape),
        "duration": 3.0,
        "fingers": [
            {"radius": 0.00984, "start": 0.03884, "omega": 2.604},
            {"radius": 0.00984, "start": 0.31341, "omega": -2.755},
        ],
        "noise": {"u": 0.004, "angle": 0.0005},
        "seed": 27,
        "object": {"free": True, "omega": 0.0233},
    }
    simulate_log(doc, tmp_path / "big.mcap")
    with pytest.raises(
        InsufficientDataError,
        match=r"343.1 mm perimeter, and the 1 feasible candidate that fits is as ambiguous as \d+",
    ):
        localize(tmp_path / "big.mcap", shape)


def test_equivalent_candidates() -> None:
    assert equivalent_candidates(np.array([0.0, 0.001, 0.05]), 1.0) == pytest.approx(1 + 1 + 5)
    assert equivalent_candidates(np.array([]), 1.0) == 0.0


def test_circle_continua_are_not_counted_as_too_little_information(tmp_path: Path) -> None:
    """On a circle every location fits any roll: a continuum, reported, not refused."""
    from tactloc.api import simulate_log

    circle = tmp_path / "circle.yaml"
    circle.write_text("format: 1\nname: circle\ncurve:\n  type: ellipse\n  a: 0.03\n  b: 0.03\n")
    scenario = {
        "duration": 1.0,
        "fingers": [{"radius": 0.006, "start": 0.02, "omega": 2.0}],
        "noise": {"u": 0.002, "angle": 0.0005},
    }
    simulate_log(scenario, tmp_path / "c.mcap", shape=circle)
    rep = localize(tmp_path / "c.mcap", circle)
    assert rep.result.candidates[0].contacts[0].s_start_range is not None


def test_bad_limits_are_refused() -> None:
    with pytest.raises(ValueError, match=r"`min_consistent` = 1.5 must lie in \[0, 1\]"):
        localize(SAMPLE_LOGS / "one-finger-kidney-noisy.mcap", KIDNEY, min_consistent=1.5)
    with pytest.raises(ValueError, match=r"`max_candidates` = 1 must be at least 2 \(or None\)"):
        localize(SAMPLE_LOGS / "one-finger-kidney-noisy.mcap", KIDNEY, max_candidates=1)


def _random_log(rng: np.random.Generator, prof: Profile) -> object:
    from tactloc.kinematics.rolling import PiecewiseLinear
    from tactloc.simulate import FingerMotion, Scenario, simulate

    while True:
        sc = Scenario(
            fingers=(
                FingerMotion(
                    0.004,
                    float(rng.uniform(0, prof.perimeter)),
                    PiecewiseLinear.constant(float(rng.choice([-1, 1]) * rng.uniform(2.0, 3.0))),
                ),
            ),
            duration=3.0,
            noise_u=0.004,
            noise_angle=0.0005,
            seed=int(rng.integers(1 << 30)),
        )
        try:
            return simulate(sc, prof).log
        except TactlocError:  # the finger does not fit a concavity on this path: draw again
            continue


@pytest.mark.slow
def test_slips_on_random_shapes_are_found_where_they_happen() -> None:
    """Seeded random outlines and slips (a jump of the contact on the fingertip)."""
    from tactloc.localize.noise import Noise
    from tactloc.localize.readings import readings_at
    from tactloc.localize.run import localize_readings
    from tests.localize.test_one_finger_search import random_profile

    rng = np.random.default_rng(77)
    for _ in range(8):
        prof = random_profile(rng)
        log = _random_log(rng, prof)
        f = log.fingers[0]
        t = (f.u.t_ns - log.t_ref_ns) / 1e9
        t_slip = float(rng.uniform(0.3, 0.8) * t[-1])
        jump = float(rng.choice([-1, 1]) * rng.uniform(0.2, 0.5))
        u = TimeSeries(f.u.t_ns, f.u.value + np.where(t > t_slip, jump, 0.0))
        slipped = dataclasses.replace(log, fingers=(dataclasses.replace(f, u=u),))
        loc = localize_readings(
            prof, readings_at(slipped), Noise(0.004, 0.0005), max_candidates=None
        )
        assert loc.consistent_until is not None
        assert t_slip - 0.05 <= loc.consistent_until <= t_slip + 1e-9


@pytest.mark.slow
def test_logs_on_random_shapes_fit_no_other_random_shape() -> None:
    from tactloc.localize.noise import Noise
    from tactloc.localize.readings import readings_at
    from tactloc.localize.run import localize_readings
    from tests.localize.test_one_finger_search import random_profile

    rng = np.random.default_rng(78)
    for _ in range(8):
        a, b = random_profile(rng), random_profile(rng)
        log = _random_log(rng, a)
        with pytest.raises(NoSolutionError, match=r"no location fits the readings"):
            localize_readings(b, readings_at(log), Noise(0.004, 0.0005), max_candidates=None)


@pytest.mark.parametrize("log", ["one-finger-kidney-noisy", "two-finger-kidney-noisy"])
def test_thinned_seeding_then_all_readings_gives_the_same_answer(
    log: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Long logs seed on a thinned set and refit on all readings: same candidates as without."""
    from tactloc.localize import free_object, stationary

    whole = localize(SAMPLE_LOGS / f"{log}.mcap", KIDNEY)
    monkeypatch.setattr(stationary, "MAX_FIT_READINGS", 40)
    monkeypatch.setattr(free_object, "MAX_FIT_READINGS", 40)
    thin = localize(SAMPLE_LOGS / f"{log}.mcap", KIDNEY)
    a, b = whole.result, thin.result
    assert b.readings == a.readings  # every reading in the final fit
    assert len(b.candidates) == len(a.candidates)
    for ca, cb in zip(a.candidates, b.candidates, strict=True):
        assert cb.dof == ca.dof
        assert cb.chi2 == pytest.approx(ca.chi2, rel=1e-6)
        for ka, kb in zip(ca.contacts, cb.contacts, strict=True):
            # two least-squares runs from different seeds: the same minimum, to 1% of sigma
            assert kb.s_start == pytest.approx(ka.s_start, abs=0.01 * ka.sigma_s)


def test_a_refusal_says_whether_its_minima_fit_under_a_larger_noise() -> None:
    """The two-finger refusal's ``fits_under``: its best minimum refitted under another
    noise (a necessary condition for the retry's search to find anything). A wrong
    shape's does not fit under the noise refused, it does under one large enough, and
    the refusal pickles without it (to a batch's or the online worker's parent)."""
    import pickle

    from tactloc.io.shape_file import load_shape
    from tactloc.localize.free_object import localize_two_fingers
    from tactloc.localize.noise import Noise
    from tactloc.localize.readings import readings_at

    log = read_log(SAMPLE_LOGS / "two-finger-kidney-noisy.mcap")
    rd = readings_at(log)
    profile = Profile(load_shape(SHAPES / "limacon.yaml").curve)
    noise = Noise(log.setup.noise_u or 0.004, log.setup.noise_angle or 0.0005, "log")
    with pytest.raises(NoSolutionError, match="no pair of locations fits the readings") as info:
        localize_two_fingers(profile, rd, noise)
    exc = info.value
    assert exc.fits_under is not None
    assert exc.chi2 is not None
    assert exc.dof
    factor = float(np.sqrt(exc.chi2 / exc.dof))
    assert not exc.fits_under(Noise(noise.u, noise.angle, "estimated"))
    huge = Noise(noise.u * 10 * factor, noise.angle * 10 * factor, "estimated")
    assert exc.fits_under(huge)
    copy = pickle.loads(pickle.dumps(exc))
    assert str(copy) == str(exc)
    assert copy.chi2 == exc.chi2
    assert copy.fits_under is None


def test_a_refusal_refits_under_a_larger_noise_only_where_the_bound_allows_a_fit(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """``fits_under`` refits nothing when the best chi2 divided by the variances' growth
    (:func:`~tactloc.localize.noise.variance_scale`, a lower bound of chi2 under the
    other noise) is still above the limit; it refits when the bound allows a fit."""
    from tactloc.io.shape_file import load_shape
    from tactloc.localize import free_object
    from tactloc.localize.noise import Noise
    from tactloc.localize.readings import readings_at
    from tactloc.localize.result import acceptance_limit

    log = read_log(SAMPLE_LOGS / "two-finger-kidney-noisy.mcap")
    rd = readings_at(log)
    profile = Profile(load_shape(SHAPES / "limacon.yaml").curve)
    noise = Noise(log.setup.noise_u or 0.004, log.setup.noise_angle or 0.0005, "log")
    with pytest.raises(NoSolutionError) as info:
        free_object.localize_two_fingers(profile, rd, noise)
    exc = info.value
    assert exc.fits_under is not None
    assert exc.chi2 is not None
    assert exc.dof
    limit = acceptance_limit(exc.dof)
    calls: list[float] = []
    fit = free_object.fit_two_fingers

    def counted(*args: object, **kw: object) -> object:
        out = fit(*args, **kw)  # type: ignore[arg-type]
        calls.append(out.chi2)
        return out

    monkeypatch.setattr(free_object, "fit_two_fingers", counted)
    short = math.sqrt(0.5 * exc.chi2 / limit)  # the bound: chi2 at least twice the limit
    assert not exc.fits_under(Noise(noise.u * short, noise.angle * short, "estimated"))
    assert calls == []
    enough = math.sqrt(2.0 * exc.chi2 / limit)
    assert exc.fits_under(Noise(noise.u * enough, noise.angle * enough, "estimated"))
    assert len(calls) == 1


def test_a_short_two_finger_log_seeds_loosely_and_refines_its_candidates(tmp_path: Path) -> None:
    """With no more readings than the seeds' fits use, the search's fits (to the seeds'
    tolerance) are refined on the same readings: the candidates are those the fits from
    the candidates' own places (to the final tolerance) give."""
    from tactloc.io.shape_file import load_shape
    from tactloc.localize.free_object import PAIR_SEED_READINGS, localize_two_fingers
    from tactloc.localize.noise import Noise
    from tactloc.localize.readings import readings_at
    from tactloc.localize.run import candidate_seeds

    path = tmp_path / "short.mcap"
    simulate_log(
        {
            "shape": str(SHAPES / "kidney.yaml"),
            "duration": 1.2,
            "object": {"free": True, "omega": 0.3},
            "rates": {"contact": 100, "angle": 250},
            "noise": {"u": 0.003, "angle": 0.0005},
            "seed": 5,
            "fingers": [
                {"radius": 0.006, "start": {"fraction": 0.1}, "omega": 2.0},
                {"radius": 0.005, "start": {"fraction": 0.6}, "omega": -1.8},
            ],
        },
        path,
    )
    rd = readings_at(read_log(path))
    assert rd.count <= PAIR_SEED_READINGS
    profile = Profile(load_shape(SHAPES / "kidney.yaml").curve)
    noise = Noise(0.003, 0.0005, "log")
    loc = localize_two_fingers(profile, rd, noise, sigmas=False)
    seeds = candidate_seeds(loc, rd)
    assert seeds is not None
    again = localize_two_fingers(profile, rd, noise, seeds=seeds, sigmas=False)
    assert len(again.candidates) == len(loc.candidates)
    for a in loc.candidates:
        b = min(
            again.candidates,
            key=lambda c: max(abs(k.s_end - j.s_end) for k, j in zip(a.contacts, c.contacts)),
        )
        assert b.chi2 == pytest.approx(a.chi2, rel=1e-8)
        for k, j in zip(a.contacts, b.contacts, strict=True):
            assert j.s_end == pytest.approx(k.s_end, abs=1e-3 * k.sigma_s)


@pytest.mark.parametrize("log", ["one-finger-kidney-noisy", "two-finger-kidney-noisy"])
def test_a_refusal_without_diagnosis_leaves_out_the_latency_probe(
    log: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``diagnose=False`` (the slip's shortest prefix, which only asks whether the readings
    fit) refuses as ``diagnose=True`` does, with the same best chi2, without the probe."""
    from tactloc.io.shape_file import load_shape
    from tactloc.localize import pipeline
    from tactloc.localize.noise import Noise
    from tactloc.localize.readings import readings_at
    from tactloc.localize.run import _solve

    data = read_log(SAMPLE_LOGS / f"{log}.mcap")
    rd = readings_at(data)
    profile = Profile(load_shape(SHAPES / "limacon.yaml").curve)
    noise = Noise(data.setup.noise_u or 0.004, data.setup.noise_angle or 0.0005, "log")
    probes: list[object] = []
    probe = pipeline._latency_probe

    def counted(*args: object) -> object:
        probes.append(args)
        return probe(*args)  # type: ignore[arg-type]

    monkeypatch.setattr(pipeline, "_latency_probe", counted)
    kw = {"object_free": True, "method": "search", "calibrated": False, "starts": 10, "seed": 0}
    refusals = {}
    for diagnose in (True, False):
        probes.clear()
        with pytest.raises(NoSolutionError, match="fits the readings") as info:
            _solve(profile, rd, noise, priors=(), diagnose=diagnose, **kw)  # type: ignore[arg-type]
        refusals[diagnose] = (info.value.chi2, len(probes))
    assert refusals[True][1] == 1
    assert refusals[False][1] == 0
    assert refusals[False][0] == pytest.approx(refusals[True][0], rel=1e-9)
