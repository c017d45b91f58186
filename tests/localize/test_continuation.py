"""``--prior``: a log that continues an earlier localization, followed from its candidates."""

from __future__ import annotations

import dataclasses
import functools
import json
from pathlib import Path

import numpy as np
import pytest

from tactloc.api import localize
from tactloc.errors import LogError, NoSolutionError, ParameterError, ResultError
from tactloc.geometry.profile import Profile
from tactloc.io.log_file import read_log, write_log
from tactloc.io.results import localization_from_json, localization_to_json
from tactloc.io.shape_file import load_shape
from tactloc.localize.result import Localization
from tactloc.series import TactileLog, TimeSeries
from tactloc.simulate import FingerMotion, Scenario, SensorErrors, Simulation, simulate
from tests.conftest import SAMPLE_LOGS, SHAPES

KIDNEY = SHAPES / "kidney.yaml"


def cut(log: TactileLog, a_ns: int, b_ns: int, du: float = 0.0) -> TactileLog:
    """The part of ``log`` in [a_ns, b_ns), finger 0's u shifted by ``du``."""

    def part(x: TimeSeries, shift: float = 0.0) -> TimeSeries:
        m = (x.t_ns >= a_ns) & (x.t_ns < b_ns)
        return TimeSeries(x.t_ns[m], x.value[m] + shift)

    fingers = tuple(
        dataclasses.replace(f, u=part(f.u, du if i == 0 else 0.0), angle=part(f.angle), lost=())
        for i, f in enumerate(log.fingers)
    )
    return dataclasses.replace(log, fingers=fingers, ground_truth=None, reference_ns=None)


def _split(
    tmp_path: Path, name: str, fraction: float, gap_ns: int = 20_000_000, du: float = 0.0
) -> tuple[Path, Path]:
    log = read_log(SAMPLE_LOGS / f"{name}.mcap")
    split = int(log.t_ref_ns + fraction * (log.t_end_ns - log.t_ref_ns))
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    write_log(cut(log, log.t_ref_ns, split), a)
    write_log(cut(log, split + gap_ns, log.t_end_ns + 1, du), b)
    first = localize(a, KIDNEY)
    (tmp_path / "a.json").write_text(json.dumps(localization_to_json(first)))
    return tmp_path / "a.json", b


@pytest.mark.parametrize(
    ("name", "fraction"),
    [("one-finger-kidney-noisy", 0.5), ("two-finger-kidney-noisy", 0.6)],
)
def test_a_continuation_agrees_with_the_whole_log(
    tmp_path: Path, name: str, fraction: float
) -> None:
    prior, rest = _split(tmp_path, name, fraction)
    cont = localize(rest, KIDNEY, prior=prior).result
    whole = localize(SAMPLE_LOGS / f"{name}.mcap", KIDNEY).result
    alone = localize(rest, KIDNEY, max_candidates=None).result
    (c,) = cont.candidates
    (w,) = whole.candidates
    for kc, kw in zip(c.contacts, w.contacts, strict=True):
        # the same place as one fit of both logs (a gap of two readings apart)
        assert abs(kc.s_end - kw.s_end) < 0.5 * kw.sigma_s
        # and as sure of it (the earlier readings' information is kept) ...
        assert kc.sigma_s < 1.25 * kw.sigma_s
    # ... which the continuation alone is not
    best = min(alone.candidates, key=lambda x: x.chi2)
    assert len(alone.candidates) > 1 or best.contacts[0].sigma_s > 1.2 * c.contacts[0].sigma_s
    # reported as one fit of both logs: the earlier readings count in chi2 and dof
    assert c.dof > alone.candidates[0].dof
    # the result carries what a further continuation needs
    assert c.fitted is not None
    assert cont.last is not None
    assert any("continued from" in n for n in cont.notes)


def test_continuations_chain(tmp_path: Path) -> None:
    log = read_log(SAMPLE_LOGS / "one-finger-kidney-noisy.mcap")
    t0, t1 = log.t_ref_ns, log.t_end_ns
    cuts = [t0 + int(f * (t1 - t0)) for f in (0.0, 0.45, 0.7, 1.0)]
    prior = None
    for k in range(3):
        path = tmp_path / f"part{k}.mcap"
        write_log(cut(log, cuts[k] + (10_000_000 if k else 0), cuts[k + 1] + (k == 2)), path)
        rep = localize(path, KIDNEY, prior=prior) if prior else localize(path, KIDNEY)
        prior = tmp_path / f"part{k}.json"
        prior.write_text(json.dumps(localization_to_json(rep)))
    whole = localize(SAMPLE_LOGS / "one-finger-kidney-noisy.mcap", KIDNEY).result
    (c,) = rep.result.candidates
    (w,) = whole.candidates
    k, kw = c.contacts[0], w.contacts[0]
    assert abs(k.s_end - kw.s_end) < 0.5 * kw.sigma_s
    # linearized: the pipeline's profile likelihood widens sigma_s (measured 7.4e-5 vs 8.9e-5)
    assert 0.7 * kw.sigma_s < k.sigma_s < 1.1 * kw.sigma_s


def test_a_gap_too_long_is_refused(tmp_path: Path) -> None:
    prior, rest = _split(tmp_path, "one-finger-kidney-noisy", 0.4, gap_ns=1_200_000_000)
    with pytest.raises(
        LogError, match=r"this log starts 1\.2.* s after .*a\.json ended \(at most `max_gap` = 1 s"
    ):
        localize(rest, KIDNEY, prior=prior)
    assert localize(rest, KIDNEY, prior=prior, max_gap=2.0).result.candidates


def test_reset_encoders_are_refused(tmp_path: Path) -> None:
    prior, rest = _split(tmp_path, "one-finger-kidney-noisy", 0.5, du=1.0)
    with pytest.raises(
        LogError,
        match=r"finger 0's contact angle u changed by \+.* rad across the gap of 0\.0.* s, where "
        r"its rates .* allow .* to .*: the encoders were reset, or this log does not continue",
    ):
        localize(rest, KIDNEY, prior=prior)


def test_a_log_of_another_roll_fits_none(tmp_path: Path) -> None:
    prior, _ = _split(tmp_path, "one-finger-kidney-noisy", 0.5)
    other = read_log(SAMPLE_LOGS / "one-finger-kidney-noisy.mcap")
    # the same log's first half again, as if it came next: continuous enough in u only by chance
    # is not needed: shift its clock to start right after the prior ended
    doc = json.loads(prior.read_text())
    end = doc["last_reading"]["t_ns"]
    part = cut(other, other.t_ref_ns, other.t_ref_ns + 1_000_000_000)
    shift = end + 10_000_000 - part.t_ref_ns
    moved = dataclasses.replace(
        part,
        fingers=tuple(
            dataclasses.replace(
                f,
                u=TimeSeries(f.u.t_ns + shift, f.u.value),
                angle=TimeSeries(f.angle.t_ns + shift, f.angle.value),
            )
            for f in part.fingers
        ),
    )
    path = tmp_path / "other.mcap"
    write_log(moved, path)
    with pytest.raises(LogError, match=r"the encoders were reset, or this log does not"):
        localize(path, KIDNEY, prior=prior, max_gap=5.0)
    # made continuous across the gap (each stream offset to where the prior's end rolls
    # on to): it passes that check, and the readings say it is another roll
    last = doc["last_reading"]

    def joined(x: TimeSeries, value: float, rate: float) -> TimeSeries:
        gap = (int(x.t_ns[0]) - int(last["t_ns"])) / 1e9
        return TimeSeries(x.t_ns, x.value + (value + rate * gap - float(x.value[0])))

    matched = dataclasses.replace(
        moved,
        fingers=tuple(
            dataclasses.replace(
                f,
                u=joined(f.u, last["u"][i], last["u_rate"][i]),
                angle=joined(f.angle, last["angle"][i], last["angle_rate"][i]),
            )
            for i, f in enumerate(moved.fingers)
        ),
    )
    write_log(matched, path)
    with pytest.raises(
        NoSolutionError,
        match=r"none of the 1 candidates of .* fits this log's readings with its own \(the best: "
        r"its \d+ readings add chi2 .*, at most .* fits\): a finger slipped .* or the sensors "
        r"depart from the model more than its priors allow",
    ):
        localize(path, KIDNEY, prior=prior, max_gap=5.0)


def test_bad_priors_are_refused(tmp_path: Path) -> None:
    prior, rest = _split(tmp_path, "one-finger-kidney-noisy", 0.5)
    doc = json.loads(prior.read_text())
    slipped = {**doc, "consistent_until": 1.0}
    p = tmp_path / "slipped.json"
    p.write_text(json.dumps(slipped))
    with pytest.raises(
        ResultError,
        match=r"slipped\.json: its readings stopped fitting at t = 1 s \(a slip\).*; localize without `prior`",
    ):
        localize(rest, KIDNEY, prior=p)
    old = {**doc}
    old.pop("last_reading")
    p = tmp_path / "old.json"
    p.write_text(json.dumps(old))
    with pytest.raises(ResultError, match=r"it lacks the last reading or the fitted parameters"):
        localize(rest, KIDNEY, prior=p)
    two = json.loads(
        json.dumps(
            localization_to_json(localize(SAMPLE_LOGS / "two-finger-kidney-noisy.mcap", KIDNEY))
        )
    )
    p = tmp_path / "two.json"
    p.write_text(json.dumps(two))
    with pytest.raises(
        ResultError,
        match=r"it localized 2 finger\(s\) on a free object, this log has 1 on a stationary one",
    ):
        localize(rest, KIDNEY, prior=p)
    with pytest.raises(ParameterError, match=r"`at` does not go with `prior`"):
        localize(rest, KIDNEY, prior=prior, at=[0.1, 0.5])
    with pytest.raises(ResultError, match=r"was computed on outline 'kidney'"):
        localize(rest, SHAPES / "ellipse.yaml", prior=prior)


def test_fitted_parameters_round_trip_and_match_sigma(tmp_path: Path) -> None:
    rep = localize(SAMPLE_LOGS / "two-finger-kidney-noisy.mcap", KIDNEY)
    back = localization_from_json(json.loads(json.dumps(localization_to_json(rep))), "x").result
    c, b = rep.result.candidates[0], back.candidates[0]
    assert b.fitted == c.fitted
    assert back.last == rep.result.last
    f = c.fitted
    assert f is not None
    assert f.names[:2] == ("s0", "s1")
    cov = np.array(f.covariance)
    assert np.allclose(cov, cov.T)
    assert np.all(np.linalg.eigvalsh(cov) > 0)
    for i, k in enumerate(c.contacts):
        assert f.values[i] == pytest.approx(k.s_end)
        # the linearized covariance; sigma_s is the profile likelihood's, at least as wide
        assert np.sqrt(cov[i, i]) <= k.sigma_s * 1.0001


def test_spikes_in_a_whole_continuation_are_left_out_even_its_last(tmp_path: Path) -> None:
    """A continuation given at once (``--prior``, a replan) judges its spikes as the fits
    judge a whole log's, and a spike on its last reading too: its readings then end at
    the one before (a wild u would move the contact it is reported at), as if the log
    ended there, and a note says so. Before, a single 0.05 rad spike refused it."""
    prior, rest = _split(tmp_path, "two-finger-kidney-noisy", 0.6)
    clean = localize(rest, KIDNEY, prior=prior).result
    log = read_log(rest)
    f0 = log.fingers[0]
    u = f0.u.value.copy()
    # the continuation's last reading is at finger 0's contact sample that every stream
    # covers last (on the realigned clock)
    lag = clean.latency[0] if clean.latency else 0.0
    last = int(np.argmin(np.abs(f0.u.t_ns - (clean.t_ref_ns + (clean.t_end + lag) * 1e9))))
    hit = [len(u) // 3, 2 * len(u) // 3, last]
    u[hit] += 0.05  # 10-25 sigma
    spiked = _with_u0(log, u)
    write_log(spiked, tmp_path / "spiked.mcap")
    got = localize(tmp_path / "spiked.mcap", KIDNEY, prior=prior).result
    (c,) = got.candidates
    assert len(c.outliers) >= 2
    assert any("look like spikes and were left out" in n for n in got.notes)
    # the same as the clean log ended before that spike
    write_log(cut(log, 0, int(f0.u.t_ns[last])), tmp_path / "shorter.mcap")
    ref = localize(tmp_path / "shorter.mcap", KIDNEY, prior=prior).result
    (w,) = ref.candidates
    # (on the recorded clock: the readings are at finger 0's contact samples, realigned)
    assert got.t_end + got.latency[0] == pytest.approx(ref.t_end + ref.latency[0], abs=1e-6)
    for kc, kw in zip(c.contacts, w.contacts, strict=True):
        assert abs(kc.s_end - kw.s_end) < 0.5 * kw.sigma_s


def _with_u0(log: TactileLog, u: np.ndarray) -> TactileLog:
    """``log`` with finger 0's contact angles replaced by ``u`` (the same instants)."""
    f0 = log.fingers[0]
    return dataclasses.replace(
        log, fingers=(dataclasses.replace(f0, u=TimeSeries(f0.u.t_ns, u)), *log.fingers[1:])
    )


@functools.cache
def _kidney_profile() -> Profile:
    return Profile(load_shape(KIDNEY).curve)


def _kidney_roll(
    duration: float,
    errors: SensorErrors,
    seed: int,
    step: float | None = None,
    after: tuple[float, float] = (3.5, 0.4),
    stated_latency: float | None = None,
) -> Simulation:
    """Two fingers on the free kidney (1.5 and -1.2 rad/s; from ``step`` s on, if given,
    ``after``: a plan taking over), the logs departing from the model by ``errors``
    (:class:`~tactloc.simulate.SensorErrors`; the logs do not say, unless
    ``stated_latency``: the logs state that contact latency, exactly)."""
    from tactloc.kinematics.rolling import PiecewiseLinear

    prof = _kidney_profile()
    p = prof.perimeter

    def omega(a: float, b: float) -> PiecewiseLinear:
        if step is None:
            return PiecewiseLinear.constant(a)
        return PiecewiseLinear(np.array([0.0, step, step + 1e-6, duration]), np.array([a, a, b, b]))

    stated: dict[str, float] = {}
    if stated_latency is not None:
        stated = {"contact_latency": stated_latency, "contact_latency_sigma": 0.0}
    sc = Scenario(
        fingers=(
            FingerMotion(0.006, 0.08 * p, omega(1.5, after[0]), **stated),
            FingerMotion(0.005, 0.55 * p, omega(-1.2, after[1]), **stated),
        ),
        duration=duration,
        object_omega=PiecewiseLinear.constant(0.8),
        object_free=True,
        noise_u=0.002,
        noise_angle=0.0005,
        seed=seed,
        errors=errors,
    )
    return simulate(sc, prof)


def _continued_at(sim: Simulation, tmp_path: Path, gap_ns: int = 1) -> tuple[Localization, float]:
    """The simulated log cut at 2 s, its first part localized and the rest (from
    ``gap_ns`` later) as its continuation: the continuation's result, and its last
    instant on the simulation's clock (s)."""
    log = sim.log
    t0 = log.t_ref_ns
    write_log(cut(log, t0, t0 + 2_000_000_000), tmp_path / "a.mcap")
    write_log(cut(log, t0 + 2_000_000_000 + gap_ns, log.t_end_ns + 1), tmp_path / "b.mcap")
    got = localize(tmp_path / "b.mcap", KIDNEY, prior=localize(tmp_path / "a.mcap", KIDNEY))
    return got.result, (got.result.t_ref_ns - t0) / 1e9 + got.result.t_end


def test_a_late_contact_stream_is_realigned_across_a_speed_step(tmp_path: Path) -> None:
    """At steady speeds a contact stream's lag hides (the first log's fit has it wrong by
    about 2 sigma); where the continuation's speeds step, the linear term tau du/dt on a
    rate smoothed over 0.2 s errs by several sigma. Realigned by the fitted latency the
    continuation fits, and finds both the lag and the contacts."""
    sim = _kidney_roll(2.6, SensorErrors(latency=(0.02,)), seed=3, step=2.0)
    got, te = _continued_at(sim, tmp_path)
    (c,) = got.candidates
    for k in c.contacts:
        assert k.latency is not None
        assert k.latency_sigma is not None
        assert abs(k.latency - 0.02) < 3 * k.latency_sigma
        truth = float(sim.paths[k.finger](np.array([te]))[0])
        assert abs(k.s_end - truth) < 3 * k.sigma_s
    # the readings were realigned by what the continuation fitted (the results say by what)
    assert all(abs(lat - 0.02) < 0.01 for lat in got.latency)


def test_a_spike_on_the_first_sample_is_not_a_reset_encoder(tmp_path: Path) -> None:
    """The encoders' continuity is judged on the stream's start median-filtered: one
    wild first sample (0.05 rad, 25 sigma) is not a jump across the gap."""
    prior, rest = _split(tmp_path, "two-finger-kidney-noisy", 0.6)
    log = read_log(rest)
    f0 = log.fingers[0]
    u = f0.u.value.copy()
    u[0] += 0.05
    spiked = _with_u0(log, u)
    write_log(spiked, tmp_path / "spiked.mcap")
    got = localize(tmp_path / "spiked.mcap", KIDNEY, prior=prior).result
    assert len(got.candidates) == 1


def test_a_chain_of_short_continuations_under_correlated_noise_stays_honest(tmp_path: Path) -> None:
    """AR(1) sensor noise (20 ms): along a chain of short continuations (0.3 s each)
    sigma_s does not grow, and every one stays honest (within 3 sigma of the truth)."""
    sim = _kidney_roll(4.0, SensorErrors(correlation_time=0.02), seed=0)
    p = _kidney_profile().perimeter
    log = sim.log
    t0 = log.t_ref_ns
    cuts = [t0 + round(x * 1e9) for x in (0.0, 2.0, 2.3, 2.6, 2.9, 3.2, 3.5, 3.8)]
    prior = None
    sigmas, z = [], []
    for k in range(len(cuts) - 1):
        path = tmp_path / f"part{k}.mcap"
        write_log(cut(log, cuts[k] + (1 if k else 0), cuts[k + 1] + 1), path)
        rep = localize(path, KIDNEY, prior=prior) if prior is not None else localize(path, KIDNEY)
        prior = rep
        res = rep.result
        (c,) = res.candidates
        te = (res.t_ref_ns - t0) / 1e9 + res.t_end
        for kk in c.contacts:
            truth = float(sim.paths[kk.finger](np.array([te]))[0])
            z.append(abs((kk.s_end - truth + p / 2) % p - p / 2) / kk.sigma_s)
        sigmas.append(max(kk.sigma_s for kk in c.contacts))
    assert sigmas[-1] < 1.2 * sigmas[1]
    assert max(z) < 3.0


def test_a_continuation_inflates_only_its_own_readings_information(tmp_path: Path) -> None:
    """Correlated noise inflates the information of a continuation's readings, not the
    prior's (its own log's fit inflated that already): with no readings' information the
    covariance is the prior's whatever the inflation, and with some it lies between the
    uninflated one and the prior's."""
    from tactloc.localize import tracking

    made: list[tracking.Follower] = []
    original = tracking.Follower.continued.__func__  # type: ignore[attr-defined]

    def spy(cls: type, *args: object) -> tracking.Follower:
        f = original(cls, *args)
        made.append(f)
        return f

    prior, rest = _split(tmp_path, "two-finger-kidney-noisy", 0.6)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(tracking.Follower, "continued", classmethod(spy))
        localize(rest, KIDNEY, prior=prior)
    f = made[-1]
    assert f.prior_info is not None
    f.inflation = 4.0
    prior_cov = np.linalg.inv(f.prior_info)
    plain = np.linalg.inv(f.info)
    got = f.inflated
    # between the uninflated covariance and the prior's (each parameter's variance)
    assert np.all(np.diag(got) >= np.diag(plain) * (1 - 1e-9))
    assert np.all(np.diag(got) <= np.diag(prior_cov) * (1 + 1e-9))
    # and not the whole covariance inflated (which can pass the prior's)
    assert np.any(np.diag(got) < 0.99 * 4.0 * np.diag(plain))
    f.info = f.prior_scale * f.prior_info  # no readings' information at all
    f._covariance = None
    np.testing.assert_allclose(f.inflated, prior_cov, rtol=1e-6)


def test_a_plan_reversing_the_fingers_where_it_takes_over_continues(tmp_path: Path) -> None:
    """Across the gap u may change by anything between rolling on at the earlier end's
    rate and at the later start's: a plan that reverses both fingers where it takes
    over is no reset encoder (judged on the earlier rate alone, with 1.5 times the
    larger rate as slack, a reversal 40 ms before the next log was refused)."""
    sim = _kidney_roll(2.5, SensorErrors(), seed=4, step=2.0, after=(-1.5, 1.2))
    # 40 ms later (the plan's first command took that long to arrive)
    got, te = _continued_at(sim, tmp_path, gap_ns=40_000_000)
    (c,) = got.candidates
    for k in c.contacts:
        assert abs(k.s_end - float(sim.paths[k.finger](np.array([te]))[0])) < 3 * k.sigma_s


def test_a_stated_exact_latency_stays_as_stated(tmp_path: Path) -> None:
    """A hand that states its contact streams' latency exactly (15.3 ms, sigma 0) has
    its continuation realigned by just that: only a fitted latency is realigned to,
    in whole milliseconds."""
    sim = _kidney_roll(
        2.6, SensorErrors(latency=(0.0153,)), seed=2, step=2.0, stated_latency=0.0153
    )
    got, te = _continued_at(sim, tmp_path)
    assert got.latency == pytest.approx((0.0153, 0.0153), abs=1e-9)
    (c,) = got.candidates
    for k in c.contacts:
        assert k.latency is None  # not fitted
        assert abs(k.s_end - float(sim.paths[k.finger](np.array([te]))[0])) < 3 * k.sigma_s
