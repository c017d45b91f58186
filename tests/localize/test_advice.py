"""Which roll tells the candidates apart (issue 17, part 1): the core, against the geometry."""

from __future__ import annotations

import numpy as np
import pytest

from tactloc.api import localize
from tactloc.errors import InsufficientDataError, ParameterError
from tactloc.geometry.curves import ellipse_curve
from tactloc.geometry.profile import Profile
from tactloc.io.shape_file import load_shape
from tactloc.localize.advice import DISK_GAP_TOLERANCE, next_roll, symmetry_of
from tests.active_touch_trials import run_trial
from tests.conftest import SAMPLE_LOGS, SHAPES

KIDNEY = SHAPES / "kidney.yaml"
ELLIPSE = SHAPES / "ellipse.yaml"
#: The one-finger kidney log's first 0.4 s: seven candidates.
SHORT = [float(x) for x in np.linspace(0.01, 0.4, 40)]


def _profile(name: str, resolution: int = 4096) -> Profile:
    return Profile(load_shape(SHAPES / f"{name}.yaml").curve, resolution)


def _spied(monkeypatch: pytest.MonkeyPatch, name: str) -> list[tuple[tuple[object, ...], object]]:
    """Every call of ``tactloc.localize.advice.<name>`` from now on: its arguments and
    what it returned (the function itself still runs)."""
    from tactloc.localize import advice as adv

    calls: list[tuple[tuple[object, ...], object]] = []
    real = getattr(adv, name)

    def spy(*args: object) -> object:
        out = real(*args)
        calls.append((args, out))
        return out

    monkeypatch.setattr(adv, name, spy)
    return calls


@pytest.mark.parametrize(("name", "order"), [("ellipse", 2), ("clover", 4), ("kidney", 1)])
def test_the_symmetry_is_found_from_the_curvature(name: str, order: int) -> None:
    prof = _profile(name)
    sym = symmetry_of(prof)
    assert sym.order == order
    assert sym.shift == pytest.approx(prof.perimeter / order, rel=1e-12)
    # an independent check: the curvature repeats after the shift, and after no smaller one
    s = np.linspace(0, prof.perimeter, 997, endpoint=False)
    assert np.max(np.abs(prof.curvature(s + sym.shift) - prof.curvature(s))) < 1e-6 * np.max(
        np.abs(prof.kappa)
    )


def test_a_circle_is_symmetric_under_every_shift() -> None:
    assert symmetry_of(Profile(ellipse_curve(0.03, 0.03), 1024)).order == 0


def test_the_eggs_twins_are_indistinguishable_with_half_the_perimeter() -> None:
    rep = localize(SAMPLE_LOGS / "one-finger-ellipse-clean.mcap", ELLIPSE)
    assert sum(c.feasible for c in rep.result.candidates) == 2
    advice = next_roll(rep.profile, rep.result)
    assert not advice.needed
    assert advice.best is None
    (pair,) = advice.unseparated
    assert pair.reason == "indistinguishable"
    assert pair.candidates == (0, 1)
    assert pair.shift == pytest.approx(rep.perimeter / 2, rel=1e-9)
    assert "rotational symmetry (D = 127.6 mm)" in advice.summary()


def test_an_ambiguous_kidney_gets_a_roll_that_separates_all() -> None:
    rep = localize(SAMPLE_LOGS / "one-finger-kidney-noisy.mcap", KIDNEY, at=SHORT,
                   max_candidates=None)  # fmt: skip
    assert sum(c.feasible for c in rep.result.candidates) >= 3
    advice = next_roll(rep.profile, rep.result)
    best = advice.best
    assert best is not None
    assert best.separates_all
    assert advice.unseparated == ()
    assert best.min_separation_sigma >= advice.separation
    (roll,) = best.rolls
    r = rep.result.candidates[0].contacts[0].radius
    assert roll.delta_u == pytest.approx(-roll.length / r)
    assert 0 < abs(roll.length) < rep.perimeter
    # the finger's rotation each candidate needs: Phi over the roll plus L / r
    for c, rot in zip(advice.candidates, roll.finger_rotation, strict=True):
        e = rep.result.candidates[c].contacts[0].s_end
        phi = float(rep.profile.total_curvature(e, e + roll.length))
        assert rot == pytest.approx(phi + roll.length / r, abs=1e-9)
    # both directions are offered, the shorter first
    assert {o.rolls[0].direction for o in advice.options} == {"forward", "backward"}
    sep = [abs(o.rolls[0].length) for o in advice.options if o.separates_all]
    assert sep == sorted(sep)
    # a roll capped below what is needed separates nothing, and says so
    capped = next_roll(rep.profile, rep.result, max_roll=abs(roll.length) / 8)
    assert capped.best is None
    assert capped.unseparated
    assert all(p.reason == "not_separated" for p in capped.unseparated)
    assert "no roll of up to" in capped.summary()


def test_two_fingers_get_pairs_of_rolls_and_the_best_single_finger_roll() -> None:
    at = [float(x) for x in np.linspace(0.01, 0.6, 60)]
    rep = localize(SAMPLE_LOGS / "two-finger-kidney-noisy.mcap", KIDNEY, at=at, max_candidates=None)
    assert sum(c.feasible for c in rep.result.candidates) >= 2
    advice = next_roll(rep.profile, rep.result)
    assert any(o.finger == "both" for o in advice.options)
    assert advice.best_single_finger is not None
    assert len(advice.best_single_finger.rolls) == 1
    only1 = next_roll(rep.profile, rep.result, fingers=(1,))
    assert all(o.finger == 1 for o in only1.options)


def test_the_refusal_says_which_roll_tells_the_candidates_apart() -> None:
    with pytest.raises(
        InsufficientDataError,
        match=r"; roll finger 0 (forward|backward) [0-9.]+ mm \(until u has changed by [-+][0-9.]+ "
        r"rad\) to tell them apart \(`advise` says more\), or lift the `max_candidates` limit",
    ) as info:
        localize(SAMPLE_LOGS / "one-finger-kidney-noisy.mcap", KIDNEY, at=[0.02, 0.04])
    assert info.value.advice is not None
    assert info.value.advice.best is not None
    with pytest.raises(InsufficientDataError) as again:
        localize(SAMPLE_LOGS / "one-finger-kidney-noisy.mcap", KIDNEY, at=[0.02, 0.04],
                 advise=True, separation=3.0)  # fmt: skip
    report = again.value.report
    assert report is not None
    assert report.advice.separation == 3.0
    assert report.refusal is not None
    assert "too little information" in report.refusal


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"separation": -1.0}, r"`separation` = -1.0 must be a finite number of sigma >= 0"),
        ({"max_roll": 0.0}, r"`max_roll` = 0.0 must be a positive length \(m\)"),
        ({"fingers": (1,)}, r"`fingers` = \[1\] must name fingers of the localization's 1 \(0\)"),
    ],
)
def test_bad_parameters_are_refused(options: dict[str, object], match: str) -> None:
    rep = localize(SAMPLE_LOGS / "one-finger-ellipse-clean.mcap", ELLIPSE)
    with pytest.raises(ParameterError, match=match):
        next_roll(rep.profile, rep.result, **options)  # type: ignore[arg-type]


def test_the_advised_roll_leaves_one_location_in_the_simulator() -> None:
    """A few of the benchmark's trials (benchmarks/active_touch.py runs the full counts)."""
    prof = _profile("cam", 8192)
    rng = np.random.default_rng(11)
    done = 0
    for _ in range(6):
        trial = run_trial(prof, rng, 1)
        if trial.outcome != "advised":
            continue
        done += 1
        assert trial.resolved, trial
        assert not trial.wrong
    assert done >= 3


def _two_finger_log(name: str, starts: tuple[float, float], omegas: tuple[float, float],
                    duration: float, seed: int) -> tuple[Profile, object, object]:  # fmt: skip
    """(profile, readings, localization) of a short simulated two-finger log (free object)."""
    from tactloc.kinematics.rolling import PiecewiseLinear
    from tactloc.localize.readings import readings_at
    from tactloc.localize.run import localize_readings
    from tactloc.simulate import FingerMotion, Scenario, simulate
    from tests.active_touch_trials import NOISE

    prof = _profile(name, 8192)
    p = prof.perimeter
    scenario = Scenario(
        fingers=tuple(
            FingerMotion(0.005, f * p, PiecewiseLinear.constant(w))
            for f, w in zip(starts, omegas, strict=True)
        ),
        duration=duration,
        object_omega=PiecewiseLinear.constant(0.3),
        object_free=True,
        contact_rate=100.0,
        angle_rate=100.0,
        noise_u=NOISE.u,
        noise_angle=NOISE.angle,
        seed=seed,
    )
    rd = readings_at(simulate(scenario, prof).log)
    loc = localize_readings(prof, rd, NOISE, object_free=True, max_candidates=None)
    return prof, rd, loc


def test_two_fingers_whose_offset_is_fitted_have_twins_shifted_finger_by_finger() -> None:
    """psi(s + P/4) = psi(s) + pi/2 on the clover: shifting one contact alone changes the
    observed difference psi(s) - psi(sigma) by a constant, which the fitted offset absorbs."""
    prof, _, loc = _two_finger_log("clover", (0.31, 0.83), (2.3, -1.7), 0.4, 4)
    p = prof.perimeter
    s = np.linspace(0, p, 501)
    assert np.allclose(prof.evaluate(s + p / 4).psi - prof.evaluate(s).psi, np.pi / 2, atol=1e-9)
    advice = next_roll(prof, loc, fingers=(1,))  # one direction pair: the twins are the point
    assert advice.symmetry.order == 4
    assert advice.symmetry.independent
    twins = [q for q in advice.unseparated if q.reason == "indistinguishable"]
    alone = [q for q in twins if q.finger_shifts is not None and q.finger_shifts[0] == 0.0]
    assert alone, twins  # finger 1 shifted, finger 0 not
    for q in alone:
        a, b = (loc.candidates[i] for i in q.candidates)
        ea, eb = ([k.s_end for k in sorted(c.contacts, key=lambda k: k.finger)] for c in (a, b))
        shift = np.mod(eb[1] - ea[1], p)
        tol = max(0.01 * p, 3 * sum(k.sigma_s for k in (*a.contacts, *b.contacts)))
        assert min(abs(shift - k * p / 4) for k in range(1, 4)) < tol
        assert min(abs(q.finger_shifts[1] - k * p / 4) for k in range(1, 4)) < 1e-9 * p
    # no pair that only a symmetry relates is left to a roll
    shifts = advice.symmetry.vectors(p, 2)
    for q in advice.unseparated:
        if q.reason != "not_separated" or q.candidates[0] == q.candidates[1]:
            continue
        a, b = (loc.candidates[i] for i in q.candidates)
        ea, eb = (np.array([k.s_end for k in sorted(c.contacts, key=lambda k: k.finger)])
                  for c in (a, b))  # fmt: skip
        gap = np.abs((eb[None, :] - ea[None, :] - shifts + p / 2) % p - p / 2)
        assert np.min(np.max(gap, axis=1)) > 0.01 * p, q


def test_two_finger_refit_positions_cover_every_pair_that_fits_far_from_the_candidates(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """On the ellipse a two-finger valley is long and curved: every contact pair at which
    the log's readings fit (brute force over the torus, the offset fitted) is among the
    refit positions, however far from the candidates' straight valley lines."""
    from scipy.special import chdtri

    from tactloc.geometry.periodic import cyclic_difference
    from tactloc.localize import advice as adv
    from tactloc.localize.free_object import _pair_chi2
    from tests.active_touch_trials import NOISE

    prof, rd, loc = _two_finger_log("ellipse", (0.1, 0.6), (2.3, -1.7), 0.5, 2)
    p = prof.perimeter
    seen: list[np.ndarray] = []
    real = adv._bands

    class ScannedError(Exception):
        pass

    def spy(*args: object) -> list[np.ndarray]:
        seen.extend(real(*args))  # type: ignore[arg-type]
        raise ScannedError  # the band is what is checked here, not the rolls (slow unthinned)

    monkeypatch.setattr(adv, "_bands", spy)
    monkeypatch.setattr(adv, "BAND_PROBES", 10**6)  # every position: the criterion itself
    monkeypatch.setattr(adv, "BAND_BUDGET", 10**6)
    with pytest.raises(ScannedError):
        next_roll(prof, loc)
    assert seen, "no band was scanned"
    band = np.concatenate(seen)
    k = 128
    axis = np.arange(k) * (p / k)
    ends = np.stack(np.meshgrid(axis, axis, indexing="ij"), -1).reshape(-1, 2)
    u_last = np.array([rd.u[0][-1], rd.u[1][-1]])
    chi2 = _pair_chi2(prof, rd, NOISE, ends + 0.005 * u_last[None, :], False)
    dof = min(c.dof for c in loc.candidates)
    fits = ends[chi2 <= chdtri(dof, 1e-3)]
    cands = np.array([[k.s_end for k in sorted(c.contacts, key=lambda k: k.finger)]
                      for c in loc.candidates])  # fmt: skip
    far = np.min(np.max(np.abs(cyclic_difference(fits[:, None], cands[None], p)), 2), 1)
    fits = fits[far > 0.05 * p]
    assert fits.shape[0] > 0  # the case has such pairs
    gap = np.min(np.max(np.abs(cyclic_difference(fits[:, None], band[None], p)), 2), 1)
    step = p / min(adv.BAND_GRID, 100)  # the band's grid: one distinct unit (1 %) apart
    assert np.all(gap <= 0.75 * step), np.max(gap) / p


def _schedule(
    ends: np.ndarray, lengths: np.ndarray, speeds: np.ndarray, k: int = 4001
) -> np.ndarray:
    """Contacts (k, 2) while each finger's contact moves at its speed until it has rolled
    its length (the schedule the advice states)."""
    dur = float(np.max(np.abs(lengths) / speeds))
    t = np.linspace(0.0, dur, k)[:, None]
    return ends[None, :] + np.sign(lengths) * np.minimum(speeds * t, np.abs(lengths))


def test_two_finger_rolls_stop_short_of_the_disks_meeting() -> None:
    """Every option keeps the disks apart for every candidate the hand's disk distance
    allows when both roll at once, each contact at its log speed (checked with the
    simulator's own test, ``disks_conflict``); the directions that bring the contacts
    together are cut (``disks_meet``); without the hand's distance every candidate
    counts, and no option may bring any candidate's disks together."""
    from tactloc.kinematics.rolling import disk_centre, disks_conflict

    at = [float(x) for x in np.linspace(0.01, 0.6, 60)]
    rep = localize(SAMPLE_LOGS / "two-finger-kidney-noisy.mcap", KIDNEY, at=at, max_candidates=None)
    loc, prof = rep.result, rep.profile
    feas = [c for c in loc.candidates if c.feasible]
    radii = tuple(k.radius for k in sorted(feas[0].contacts, key=lambda k: k.finger))
    speeds = np.abs(np.array(loc.rolled)) / (loc.t_end - loc.t_start)
    ends = [np.array([k.s_end for k in sorted(c.contacts, key=lambda k: k.finger)]) for c in feas]
    truth = rep.log_data.ground_truth
    assert truth is not None
    now = [float(np.interp(loc.t_end * 1e9 + rep.readings.t_ref_ns, truth.contact_t_ns[g],
                           truth.contact_s[g])) for g in range(2)]  # fmt: skip
    gap = float(np.linalg.norm(disk_centre(prof, [now[0]], radii[0])[0]
                               - disk_centre(prof, [now[1]], radii[1])[0]))  # fmt: skip

    def apart(e: np.ndarray) -> float:
        c = [disk_centre(prof, [e[g]], radii[g])[0] for g in range(2)]
        return float(np.linalg.norm(c[0] - c[1]))

    # with the hand's distance, every candidate within the tolerance's fixed part is checked
    near = [e for e in ends if abs(apart(e) - gap) < DISK_GAP_TOLERANCE * sum(radii)]
    for hand, checked in ((None, ends), (gap, near)):
        advice = next_roll(prof, loc, disk_gap=hand)
        assert advice.disk_gap == hand
        assert any(o.disks_meet for o in advice.options)
        assert checked
        for o in advice.options:
            lengths = np.zeros(2)
            for r in o.rolls:
                lengths[r.finger] = r.length
            for e in checked:
                path = _schedule(e, lengths, speeds)
                assert disks_conflict(prof, path[:, 0], path[:, 1], radii) is None, (o, e)
        # rolling on along a cut direction does bring them together for some candidate
        cut = next(o for o in advice.options if o.disks_meet and len(o.rolls) == 2)
        direction = np.zeros(2)
        for r in cut.rolls:
            direction[r.finger] = np.sign(r.length)
        far = direction * prof.perimeter
        assert any(
            disks_conflict(prof, *_schedule(e, far, speeds).T, radii) is not None for e in checked
        )
    with pytest.raises(ParameterError, match=r"`disk_gap` = -0.01 must be the disk centres' "):
        next_roll(prof, loc, disk_gap=-0.01)


def test_candidates_of_different_degrees_of_freedom_are_advised_alike() -> None:
    """A candidate that left spikes out has fewer degrees of freedom: its acceptance limit
    after the roll is its own (the limits are looked up per dof class), and the advice
    is otherwise the same."""
    import dataclasses

    rep = localize(SAMPLE_LOGS / "one-finger-kidney-noisy.mcap", KIDNEY, at=SHORT,
                   max_candidates=None)  # fmt: skip
    loc = rep.result
    plain = next_roll(rep.profile, loc)
    cands = list(loc.candidates)
    cands[0] = dataclasses.replace(cands[0], dof=cands[0].dof - 1)
    cands[2] = dataclasses.replace(cands[2], dof=cands[2].dof - 2)
    mixed = next_roll(rep.profile, dataclasses.replace(loc, candidates=tuple(cands)))
    assert plain.best is not None
    assert mixed.best is not None
    (a,), (b,) = plain.best.rolls, mixed.best.rolls
    assert a.direction == b.direction
    assert abs(b.length) == pytest.approx(abs(a.length), rel=0.1)
    assert mixed.unseparated == plain.unseparated


@pytest.mark.slow
def test_two_fingers_rolled_as_advised_are_told_apart_in_the_simulator() -> None:
    """One of the benchmark's two-finger trials (benchmarks/active_touch.py --fingers 2
    runs the full counts): both fingers roll at once as the advice states, each contact
    at its log speed, given the hand's disk distance; one location remains."""
    prof = _profile("ellipse", 8192)
    trial = run_trial(prof, np.random.default_rng([7, 3]), 2)
    assert trial.outcome == "advised", trial.outcome
    assert trial.advice is not None
    assert trial.advice.disk_gap is not None
    assert trial.resolved
    assert not trial.wrong


def test_the_added_readings_are_as_noisy_as_the_logs_own() -> None:
    """The advice gives the readings a roll adds the log's own variance factors (what
    interpolation at the instants left of each stream's noise): halving every factor
    advises what halving the noise's variance does, and a shorter roll than factors of 1."""
    import dataclasses

    from tactloc.localize.advice import log_factors

    rep = localize(SAMPLE_LOGS / "one-finger-kidney-noisy.mcap", KIDNEY, at=SHORT,
                   max_candidates=None)  # fmt: skip
    loc = rep.result
    assert loc.last is not None
    assert len(loc.last.u_variance) == 1
    assert 0.0 < loc.last.angle_variance[0] <= 1.0  # the angle is interpolated at u's instants
    assert log_factors(loc) == ((loc.last.u_variance[0], loc.last.angle_variance[0]),)

    def advised(factors: float | None, scale: float = 1.0) -> float:
        last = loc.last
        assert last is not None
        if factors is None:
            last = dataclasses.replace(last, u_variance=(), angle_variance=())
        else:
            last = dataclasses.replace(last, u_variance=(factors,), angle_variance=(factors,))
        noise = dataclasses.replace(loc.noise, u=loc.noise.u * scale, angle=loc.noise.angle * scale)
        best = next_roll(rep.profile, dataclasses.replace(loc, last=last, noise=noise)).best
        assert best is not None
        return abs(best.rolls[0].length)

    ones = advised(1.0)
    assert advised(None) == pytest.approx(ones)  # a document without them: samples
    half = advised(0.5)
    assert half == pytest.approx(advised(1.0, scale=np.sqrt(0.5)), rel=1e-6)
    assert half < ones


def test_candidates_on_two_copies_of_one_outline_are_never_told_apart() -> None:
    """Across outlines two candidates are always two hypotheses, even at the same arc
    length: the same localization on two copies of the kidney (another profile of the same
    curve) leaves every pair unseparated. (A bug once took each probe's outline from the
    candidates' degrees of freedom instead: the copies' twins then merged, and a roll was
    advised that "separated" identical parts.)"""
    from tactloc.localize.advice import next_roll_among

    rep = localize(SAMPLE_LOGS / "one-finger-kidney-noisy.mcap", KIDNEY, at=SHORT,
                   max_candidates=None)  # fmt: skip
    copy = Profile(load_shape(KIDNEY).curve)
    advice = next_roll_among([(rep.profile, rep.result), (copy, rep.result)], between_outlines=True)
    assert advice.best is None
    feasible = sum(c.feasible for c in rep.result.candidates)
    assert len(advice.unseparated) >= feasible
    assert all(p.reason == "not_separated" for p in advice.unseparated)


def test_a_non_linear_refit_ends_at_a_minimum_of_the_misfit(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The two-finger rivals in the way are refitted to the truth's predicted readings
    (``advice._refitted``). Checked with scipy's Levenberg-Marquardt on the same rows
    (every parameter fitted at once, not the offset and calibrations eliminated),
    started where each refit ended: a refit that merged lies in the truth's basin (the
    fit goes on to the truth), any other at a minimum (the fit neither moves it nor lowers
    its misfit), never above where it started."""
    from scipy.optimize import least_squares
    from scipy.special import chdtri

    from tactloc.geometry.periodic import cyclic_difference
    from tactloc.localize import advice as adv
    from tactloc.localize.result import CHI2_QUANTILE

    prof, _, loc = _two_finger_log("limacon", (0.1, 0.6), (2.3, -1.7), 0.4, 3)
    calls = _spied(monkeypatch, "_refitted")
    next_roll(prof, loc)
    assert calls, "no pair was refitted"
    (atlas, which, _, model, ends, pairs, reference, rows, prefix, unit, _), (z, end) = calls[0]
    r_end = adv.OLD_ROWS + prefix + 1
    ell, rate, count = (x[..., :r_end] for x in rows)
    factors = adv.log_factors(loc)
    prior, f = model.prior(), model.fingers
    chi2, dof, infl = reference
    new = float(np.sum(count[adv.OLD_ROWS :]))
    merged = 0
    picked = np.linspace(0, pairs.shape[0] - 1, 30).round().astype(int)
    for q in picked:
        i, j = pairs[q]
        y_t, _, _ = adv._predict(atlas, which[[i]], model, ends[[i]], ell, rate, loc.noise, factors)

        def residuals(p: np.ndarray, j: int = j, y_t: np.ndarray = y_t, q: int = q) -> np.ndarray:
            at = (end[q] + p[:f])[None]
            y, a, var = adv._predict(atlas, which[[j]], model, at, ell, rate, loc.noise, factors)
            r = np.sqrt(count[None, :, None] / var) * (
                y_t - y - np.einsum("prqa,a->prq", a[..., f:], p[f:])
            )
            return np.r_[r.ravel(), np.sqrt(prior[f:]) * p[f:]]

        fit = least_squares(residuals, np.zeros(prior.size), method="lm", xtol=1e-12, ftol=1e-12)
        moved = end[q] + fit.x[:f]
        gap = np.max(np.abs(cyclic_difference(moved, ends[i], prof.perimeter)))
        if np.isinf(z[q]):
            merged += 1
            assert gap < unit, (q, gap)
            continue
        allowed = max(float(chdtri(dof[q] + new, 1.0 - CHI2_QUANTILE)) - chi2[q] - new, 0.0)
        ours = (z[q] * np.sqrt(infl[q]) + np.sqrt(allowed)) ** 2
        assert ours == pytest.approx(2 * fit.cost, rel=1e-3, abs=1e-6), q
        start = adv._projected(atlas, which[[j]], model, ends[[j]], y_t, (ell, rate, count),
                               loc.noise, factors)[0][0]  # fmt: skip
        assert ours <= start * (1 + 1e-9), q
    assert 0 < merged < picked.size  # the case has both kinds


def test_non_linear_refits_only_shorten_the_advice(monkeypatch: pytest.MonkeyPatch) -> None:
    """With the refits off (no prefix tried), the linearized test alone advises at least as
    long a roll, in every direction."""
    from tactloc.localize import advice as adv

    prof, _, loc = _two_finger_log("limacon", (0.2, 0.7), (2.3, -1.7), 0.4, 1)
    with_refits = next_roll(prof, loc)
    monkeypatch.setattr(adv, "NONLINEAR_TRIES", 0)
    linear = next_roll(prof, loc)

    def lengths(a: object) -> dict[tuple[tuple[int, int], ...], float]:
        out = {}
        for o in a.options:  # type: ignore[attr-defined]
            if o.separates_all:
                key = tuple((r.finger, int(np.sign(r.length))) for r in o.rolls)
                out[key] = o.total_length
        return out

    a, b = lengths(with_refits), lengths(linear)
    assert set(b) <= set(a)
    assert all(a[k] <= b[k] * (1 + 1e-9) for k in b)
    assert sum(a.values()) < sum(b.values())  # and shorter somewhere on this case


def test_a_roll_the_refits_shorten_is_checked_against_the_whole_torus(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A roll the non-linear refits make shorter must leave no contact pair anywhere that
    still passes (``advice._no_rival_left``): right after the log (the first row of the
    roll) the other candidates still fit, so it refuses there; further on, some shortened
    roll stands. Refitting from each basin's floor only gives the same verdicts as
    refitting from every position."""
    from tactloc.localize import advice as adv

    prof, _, loc = _two_finger_log("limacon", (0.2, 0.7), (2.3, -1.7), 0.4, 1)
    real = adv._no_rival_left
    calls = _spied(monkeypatch, "_no_rival_left")
    next_roll(prof, loc)
    assert calls, "no roll was shortened"
    atlas, pts, model, _, rows, _, separation, spread, possible = calls[0][0]
    assert sum(c.feasible for c in loc.candidates) > 1
    assert not real(atlas, pts, model, loc, rows, 0, separation, spread, possible)  # type: ignore[arg-type]
    assert any(out for _, out in calls)  # and some shortened roll stood
    # one refit from each basin's floor (advice._basin_floors) gives the verdict that a
    # refit from every position that may still pass gives, with fewer refits
    refits = _spied(monkeypatch, "_refitted")
    monkeypatch.setattr(adv, "VERIFY_REFITS", 1 << 20)
    for args, out in (next(c for c in calls if c[1]), next(c for c in calls if not c[1])):
        refits.clear()
        assert adv._no_rival_left(*args) == out  # type: ignore[arg-type]
        floors = sum(int(a[5].shape[0]) for a, _ in refits)  # type: ignore[attr-defined]
        with monkeypatch.context() as m:
            m.setattr(adv, "_basin_floors", lambda misfit: np.ones(misfit.shape, dtype=bool))
            refits.clear()
            assert adv._no_rival_left(*args) == out  # type: ignore[arg-type]
            every = sum(int(a[5].shape[0]) for a, _ in refits)  # type: ignore[attr-defined]
        assert floors < every


def test_the_truth_variants_lie_along_the_fits_valley() -> None:
    """With two fingers the truth is tried a sigma either side along the major axis of its
    fit's covariance: anti-correlated contacts move against each other (a sigma of each
    the same way would be across the valley, where no reading of the log fits)."""
    from tactloc.localize import advice as adv

    pts = adv._Points(
        candidate=np.array([0, 1]),
        end=np.array([[0.10, 0.20], [0.30, 0.05]]),
        sigma=np.array([[0.002, 0.003], [0.001, 0.004]]),
        chi2=np.array([10.0, 11.0]),
        dof=np.array([12.0, 12.0]),
        inflation=np.ones(2),
        unit=0.002,
        valley=np.array([[1.0, -0.7], [0.4, 1.0]]),
        shape=np.zeros(2, dtype=int),
    )
    ends, of = adv._truths(pts, np.array([0, 1]))
    assert of.tolist() == [0, 0, 0, 1, 1, 1]
    assert np.allclose(ends[:3], [[0.10, 0.20], [0.102, 0.197], [0.098, 0.203]])
    assert np.allclose(ends[3:], [[0.30, 0.05], [0.301, 0.054], [0.299, 0.046]])


def test_a_candidate_the_hands_disk_distance_rules_out_is_no_truth_to_tell_apart() -> None:
    """Given the hand's disk-centre distance, a centre whose disks are much nearer (or
    farther) cannot be the truth: its pairs as the truth are dropped, as a rival it stays.
    Checked against the disk centres alpha(s) + r n_out(s) computed here."""
    from tactloc.localize import advice as adv

    prof = _profile("kidney")
    p = prof.perimeter
    end = np.array([[0.1 * p, 0.6 * p], [0.3 * p, 0.31 * p]])
    pts = adv._Points(
        candidate=np.array([0, 1]), end=end, sigma=np.full((2, 2), 1e-4),
        chi2=np.ones(2), dof=np.ones(2), inflation=np.ones(2), unit=0.01 * p,
        valley=np.ones((2, 2)), shape=np.zeros(2, dtype=int),
    )  # fmt: skip
    r = 0.005
    ev = prof.evaluate(end.ravel())
    centres = (ev.point + r * ev.normal_out).reshape(2, 2, 2)
    gaps = np.linalg.norm(centres[:, 0] - centres[:, 1], axis=1)
    assert gaps[0] > 3 * gaps[1]
    assert adv._could_be_truth(adv._Atlas((prof,), (adv.symmetry_of(prof),)), pts, (r, r),
                               float(gaps[0])).tolist() == [True, False]  # fmt: skip
    atlas = adv._Atlas((prof,), (adv.symmetry_of(prof),))
    assert adv._could_be_truth(atlas, pts, (r, r), None).tolist() == [True, True]


def test_held_finger_rolls_are_checked_from_the_first_passing_prefix_doubling() -> None:
    """``advice._held_finger_checked``: the first prefix the whole-torus check clears, and
    those after it, trying the first of the linearized test's, then at least twice as
    long each time, HELD_FINGER_CHECKS at most."""
    from tactloc.localize import advice as adv

    ok = np.arange(2, 41)
    tried: list[int] = []

    def from_ten(j: int) -> bool:
        tried.append(j)
        return j >= 10

    assert adv._held_finger_checked(ok, from_ten).tolist() == list(range(11, 41))
    assert tried == [2, 5, 11]
    tried.clear()
    assert adv._held_finger_checked(ok, lambda j: tried.append(j) or False).size == 0
    assert tried == [2, 5, 11, 23][: adv.HELD_FINGER_CHECKS]


@pytest.mark.slow
def test_a_roll_of_one_of_two_fingers_leaves_no_pair_that_still_fits(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """One of the benchmark's two-finger ellipse trials (seed 14): the linearized test
    passes 11 mm of finger 0 alone, and after it a pair with finger 1 34 mm (5 sigma) from
    the truth's still fit within 11.5 of the truth's chi2 (the simulator, at the full
    counts of benchmarks/active_touch.py). A roll of one finger is now checked against the
    whole torus, and every one offered as separating has passed that check."""
    import tests.active_touch_trials as trials
    from tactloc.localize import advice as adv

    seen: dict[str, object] = {}

    class CapturedError(Exception):
        """The trial's localization, taken where the advice would be asked for."""

    def capture(profile: Profile, loc: object, **kw: object) -> None:
        seen.update(profile=profile, loc=loc, kw=kw)
        raise CapturedError

    monkeypatch.setattr(trials, "next_roll", capture)
    prof = _profile("ellipse", 8192)
    with pytest.raises(CapturedError):
        run_trial(prof, np.random.default_rng([14, 3]), 2)
    checks = _spied(monkeypatch, "_no_rival_left")
    advice = next_roll(prof, seen["loc"], **seen["kw"])  # type: ignore[arg-type]
    assert checks
    assert not all(out for _, out in checks)  # some roll of one finger was refused
    assert advice.best is not None
    assert advice.best.separates_all

    def short_of_finger_0(a: object) -> bool:  # the 11 mm of finger 0 alone
        return any(
            len(o.rolls) == 1 and o.rolls[0].finger == 0 and abs(o.rolls[0].length) < 0.02
            for o in a.options  # type: ignore[attr-defined]
            if o.separates_all
        )

    assert not short_of_finger_0(advice)
    # without the check, the linearized test alone offers it
    monkeypatch.setattr(adv, "_held_finger_checked", lambda ok, clear: ok)
    assert short_of_finger_0(next_roll(prof, seen["loc"], **seen["kw"]))  # type: ignore[arg-type]


def test_basin_floors_are_the_grid_minima_of_the_wrapping_torus() -> None:
    """``advice._basin_floors``: a position is a floor when no 8-neighbour (indices taken
    modulo the grid: the torus wraps) is lower; against a loop over every neighbour."""
    from tactloc.localize import advice as adv

    k = 12
    i, j = np.meshgrid(np.arange(k), np.arange(k), indexing="ij")

    def well(ci: float, cj: float) -> np.ndarray:
        di = np.minimum(np.abs(i - ci), k - np.abs(i - ci))
        dj = np.minimum(np.abs(j - cj), k - np.abs(j - cj))
        return np.asarray(di**2 + dj**2, dtype=float)

    rng = np.random.default_rng(4)
    two = np.minimum(well(0, 11), well(6, 5) + 3.0)  # one well across both seams
    flat = np.maximum(well(3, 3) - 2.0, 0.0)  # a flat floor of five positions
    noisy = rng.normal(size=(k, k))
    misfit = np.stack([two.ravel(), flat.ravel(), noisy.ravel()])
    floors = adv._basin_floors(misfit)
    for grid, got in zip(misfit.reshape(3, k, k), floors.reshape(3, k, k), strict=True):
        want = np.ones((k, k), dtype=bool)
        for a in range(k):
            for b in range(k):
                for da in (-1, 0, 1):
                    for db in (-1, 0, 1):
                        if grid[(a + da) % k, (b + db) % k] < grid[a, b]:
                            want[a, b] = False
        assert np.array_equal(got, want)
    assert np.flatnonzero(floors[0]).tolist() == [11, 6 * k + 5]
    assert int(floors[1].sum()) == 9  # the 3 x 3 positions at 0
