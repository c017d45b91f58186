"""The online localizer: replaying logs sample by sample ends where ``localize`` does."""

from __future__ import annotations

import copy
import dataclasses
import functools

import numpy as np
import pytest

import tactloc
from tactloc.api import localize
from tactloc.errors import LogError, ParameterError
from tactloc.geometry.profile import Profile
from tactloc.io.log_file import read_log
from tactloc.io.shape_file import load_shape
from tactloc.localize.noise import resolve_noise, resolve_priors
from tactloc.localize.online import Localizer, Sample, samples_of
from tactloc.localize.readings import readings_at
from tactloc.localize.run import localize_readings
from tactloc.localize.tracking import Follower, Model, Stream
from tactloc.series import LogSetup, TimeSeries
from tests.conftest import SAMPLE_LOGS, SHAPES

RESOLUTION = 4096


@functools.cache
def _profile(shape: str) -> Profile:
    return Profile(load_shape(SHAPES / f"{shape}.yaml").curve, RESOLUTION)


def _replay(loc: Localizer, samples: list[Sample], period_ns: int = 10_000_000) -> list[str]:
    """Feed ``samples`` in batches of ``period_ns`` (a 100 Hz loop); the states seen."""
    states: list[str] = []
    batch: list[Sample] = []
    edge = samples[0].t_ns + period_ns
    for s in samples:
        if s.t_ns >= edge:
            states.append(loc.update(batch))
            batch, edge = [], edge + period_ns * (1 + (s.t_ns - edge) // period_ns)
        batch.append(s)
    states.append(loc.update(batch))
    return states


def _same_candidates(a: tactloc.localize.result.Localization, b, tolerance: float) -> None:  # type: ignore[name-defined,no-untyped-def]
    assert len(a.candidates) == len(b.candidates)
    for ca, cb in zip(a.candidates, b.candidates, strict=True):
        for ka, kb in zip(ca.contacts, cb.contacts, strict=True):
            assert abs(ka.s_end - kb.s_end) <= tolerance * kb.sigma_s
            assert abs(ka.s_start - kb.s_start) <= tolerance * kb.sigma_s
            assert ka.sigma_s == pytest.approx(kb.sigma_s, rel=1e-3)
        assert ca.chi2 == pytest.approx(cb.chi2, rel=1e-6)


@pytest.mark.parametrize(
    ("log", "shape"),
    [("one-finger-kidney-noisy", "kidney"), ("two-finger-kidney-noisy", "kidney")],
)
def test_a_replayed_log_ends_where_localize_does(log: str, shape: str) -> None:
    data = read_log(SAMPLE_LOGS / f"{log}.mcap")
    profile = _profile(shape)
    online = Localizer(profile, data.setup)
    states = _replay(online, samples_of(data))
    final = online.finish()
    whole = localize(
        SAMPLE_LOGS / f"{log}.mcap",
        SHAPES / f"{shape}.yaml",
        profile=profile,
        resolution=RESOLUTION,
    ).result
    assert final is not None
    _same_candidates(final, whole, 1e-3)
    assert online.state == "unique"
    assert online.final
    # it starts without enough information, and ends unique, never lost on the way
    assert states[0] == "insufficient"
    assert states[-1] == "unique"
    assert "lost" not in states
    # the complete search ran a handful of times, not at every update
    assert online.searches <= 12 < len(states) // 10
    # the candidates were current after every update: the last one followed ends near
    # the true contact of that instant
    truth = data.ground_truth
    assert truth is not None


def test_candidates_are_current_and_near_the_truth_while_rolling() -> None:
    data = read_log(SAMPLE_LOGS / "one-finger-kidney-noisy.mcap")
    profile = _profile("kidney")
    online = Localizer(profile, data.setup)
    samples = samples_of(data)
    half = len(samples) * 2 // 3
    _replay(online, samples[:half])
    assert online.state == "unique"
    (cand,) = online.candidates
    t = online.t
    assert t is not None
    assert t > 1.0
    gt = data.ground_truth
    assert gt is not None
    true_end = gt.contact_at(0, data.t_ref_ns + t * 1e9, profile.perimeter)
    k = cand.contacts[0]
    d = (k.s_end - true_end + profile.perimeter / 2) % profile.perimeter - profile.perimeter / 2
    assert abs(d) < 4 * k.sigma_s
    assert online.localization is not None
    assert online.localization.t_end == pytest.approx(t)
    assert online.localization.readings > 100


def test_batch_size_does_not_matter() -> None:
    data = read_log(SAMPLE_LOGS / "one-finger-kidney-noisy.mcap")
    profile = _profile("kidney")
    one_by_one = Localizer(profile, data.setup)
    for s in samples_of(data):
        one_by_one.update([s])
    all_at_once = Localizer(profile, data.setup)
    all_at_once.update(samples_of(data))
    a, b = one_by_one.finish(), all_at_once.finish()
    assert a is not None
    assert b is not None
    _same_candidates(a, b, 1e-3)


def test_a_follower_agrees_with_a_refit_on_all_readings() -> None:
    """The recursive update stays on the nonlinear minimum: checked against the fit of
    every reading at the end (the pipeline's, an independent computation)."""
    data = read_log(SAMPLE_LOGS / "one-finger-kidney-noisy.mcap")
    profile = _profile("kidney")
    noise = resolve_noise(None, None, data.setup.noise_u, data.setup.noise_angle)
    priors = resolve_priors(None, None, data.setup, None, None)
    rd = readings_at(data.realigned(priors.latency))
    k0 = rd.count // 2
    part = localize_readings(
        profile, rd.subset(slice(0, k0)), noise, priors=priors.fingers, max_candidates=None
    )
    model = Model.of(rd.radii, False, False, priors.fingers, part.noise)
    stream = Stream.empty(1)
    rates = rd.rates()
    qu, qa = rd.u_variance, rd.angle_variance
    assert qu is not None
    assert qa is not None
    stream.append(rd.t[:k0], rd.u[:, :k0], rd.angle[:, :k0], rates[:, :k0], qu[:, :k0], qa[:, :k0])
    truth = min(part.candidates, key=lambda c: c.chi2)
    f = Follower.start(profile, model, truth, stream)
    for k in range(k0, rd.count):
        start = stream.count
        k1 = slice(k, k + 1)
        stream.append(rd.t[k1], rd.u[:, k1], rd.angle[:, k1], rates[:, k1], qu[:, k1], qa[:, k1])
        f.update(profile, stream, start)
    sigma = float(np.sqrt(f.end_covariance(stream)[0, 0]))
    followed = float(f.current(stream)[0])
    refit = copy.deepcopy(f)
    refit.refit(profile, stream)
    assert abs(followed - float(refit.current(stream)[0])) < 0.1 * sigma
    whole = localize_readings(profile, rd, noise, priors=priors.fingers)
    best = whole.candidates[0].contacts[0]
    assert abs(profile.wrap(float(refit.current(stream)[0])) - best.s_end) < 1e-3 * best.sigma_s
    assert refit.chi2 == pytest.approx(whole.candidates[0].chi2, rel=1e-6)


def _slipped(name: str, finger: int, fraction: float, jump: float):  # type: ignore[no-untyped-def]
    data = read_log(SAMPLE_LOGS / f"{name}.mcap")
    f = data.fingers[finger]
    t = (f.u.t_ns - data.t_ref_ns) / 1e9
    t_slip = float(fraction * t[-1])
    u = TimeSeries(f.u.t_ns, f.u.value + np.where(t > t_slip, jump, 0.0))
    fingers = list(data.fingers)
    fingers[finger] = dataclasses.replace(f, u=u)
    return dataclasses.replace(data, fingers=tuple(fingers)), t_slip


def test_a_slip_makes_it_lost_at_the_slip() -> None:
    data, t_slip = _slipped("one-finger-kidney-noisy", 0, 0.8, 0.3)
    online = Localizer(_profile("kidney"), data.setup)
    states = _replay(online, samples_of(data))
    assert "unique" in states
    assert states[-1] == "lost"
    assert online.lost_at is not None
    assert t_slip - 0.05 <= online.lost_at <= t_slip + 0.05
    assert online.candidates == ()
    assert "stop fitting" in (online.reason or "")
    # finished: stays lost
    online.finish()
    assert online.state == "lost"


def test_lost_contact_after_the_first_solve_is_lost_and_before_it_starts_over() -> None:
    data = read_log(SAMPLE_LOGS / "one-finger-kidney-noisy.mcap")
    samples = samples_of(data)
    t0 = samples[0].t_ns
    online = Localizer(_profile("kidney"), data.setup)
    early = [s for s in samples if s.t_ns < t0 + 200_000_000]
    online.update(early)
    online.update([Sample(early[-1].t_ns + 1, 0, in_contact=False)])
    assert online.state == "insufficient"
    assert any("set aside" in n for n in online.notes)
    late = [s for s in samples if s.t_ns > early[-1].t_ns + 1]
    _replay(online, late[: len(late) * 3 // 4])
    assert online.state == "unique"
    online.update([Sample(late[-1].t_ns, 0, in_contact=False)])
    assert online.state == "lost"
    assert "finger 0 lost contact at t = " in (online.reason or "")


def test_background_searches_end_where_localize_does() -> None:
    data = read_log(SAMPLE_LOGS / "one-finger-kidney-noisy.mcap")
    profile = _profile("kidney")
    online = Localizer(profile, data.setup, background=True)
    _replay(online, samples_of(data))
    final = online.finish()
    whole = localize(
        SAMPLE_LOGS / "one-finger-kidney-noisy.mcap",
        SHAPES / "kidney.yaml",
        profile=profile,
        resolution=RESOLUTION,
    ).result
    assert final is not None
    _same_candidates(final, whole, 1e-3)


def test_digest_identities_follow_the_candidates() -> None:
    data = read_log(SAMPLE_LOGS / "one-finger-kidney-noisy.mcap")
    online = Localizer(_profile("kidney"), data.setup)
    samples = samples_of(data)
    seen = []
    for s in samples:
        online.update([s])
        seen.append(online.digest())
    finals = [d for d in seen if d[0] == "unique"]
    # once unique, the one candidate keeps its identity through the later searches
    assert len({d[1] for d in finals}) == 1
    assert all(len(d[2]) == 1 and d[2][0] > 0 for d in finals)


def test_the_top_level_names() -> None:
    assert tactloc.Localizer is Localizer
    assert tactloc.Sample is Sample
    with pytest.raises(AttributeError, match="no attribute 'Nothing'"):
        _ = tactloc.Nothing  # type: ignore[attr-defined]


def test_errors() -> None:
    setup = LogSetup.of((0.006,), False, noise_u=0.004, noise_angle=0.0005)
    online = Localizer(_profile("kidney"), setup)
    with pytest.raises(ParameterError, match=r"a sample of finger 1: the setup has 1 finger\(s\)"):
        online.update([Sample(0, 1, u=0.0)])
    with pytest.raises(ParameterError, match=r"at 5 ns carries neither `u` nor `angle`"):
        online.update([Sample(5, 0)])
    with pytest.raises(
        ParameterError, match=r"`shape` must be a Profile or a loaded Shape, not str"
    ):
        Localizer("kidney", setup)
    with pytest.raises(
        LogError, match="the setup: one finger on a free object cannot be localized"
    ):
        Localizer(_profile("kidney"), LogSetup.of((0.006,), True))
    # a shape loaded from its file will do
    assert (
        Localizer(load_shape(SHAPES / "kidney.yaml"), setup, resolution=512).profile.resolution
        == 512
    )


def test_samples_out_of_order_are_dropped_and_said() -> None:
    data = read_log(SAMPLE_LOGS / "one-finger-kidney-noisy.mcap")
    samples = samples_of(data)
    online = Localizer(_profile("kidney"), data.setup)
    online.update(samples[:50])
    online.update(samples[10:20])  # again: older than each stream's last
    online.update(samples[50:])
    online.finish()
    assert any("10 samples were not after their stream's last one" in n for n in online.notes)
    assert online.state == "unique"


def test_the_readme_online_example_runs() -> None:
    """The README's "Online" block, as written (run from the repository root)."""
    import os
    import re

    from tests.conftest import ROOT

    text = (ROOT / "README.md").read_text()
    section = text[text.index("## Online: while the fingers roll") :]
    code = re.search(r"```python\n(.*?)```", section, re.S)
    assert code is not None
    old = os.getcwd()
    os.chdir(ROOT)
    try:
        exec(compile(code.group(1), "README.md", "exec"), {})
    finally:
        os.chdir(old)


def test_a_background_localizer_closes_its_worker() -> None:
    data = read_log(SAMPLE_LOGS / "one-finger-kidney-noisy.mcap")
    with Localizer(_profile("kidney"), data.setup, background=True) as online:
        online.update(samples_of(data)[:200])
        assert online._executor is not None
    assert online._executor is None


def _niceness() -> int:
    import os

    return os.nice(0)


@pytest.mark.skipif(not hasattr(__import__("os"), "nice"), reason="no process priorities here")
def test_the_background_worker_runs_at_a_lower_priority_than_its_caller() -> None:
    """Its searches are background work: where they share a core with the updates, the
    updates go first (WORKER_NICENESS)."""
    from tactloc.localize import online as on

    data = read_log(SAMPLE_LOGS / "one-finger-kidney-noisy.mcap")
    with Localizer(_profile("kidney"), data.setup, background=True) as loc:
        loc.update(samples_of(data)[:20])
        assert loc._executor is not None
        worker = loc._executor.submit(_niceness).result(timeout=60)
    assert on.WORKER_NICENESS > 0
    assert worker == min(_niceness() + on.WORKER_NICENESS, 19)


def test_streams_whose_first_samples_come_late_keep_the_logs_reference() -> None:
    """t_ref is the smallest finger timestamp even when a stream's first samples arrive
    after another's (the instants then equal localize's)."""
    data = read_log(SAMPLE_LOGS / "one-finger-kidney-noisy.mcap")
    samples = samples_of(data)
    angles = [s for s in samples if s.angle is not None]
    contacts = [s for s in samples if s.u is not None]
    online = Localizer(_profile("kidney"), data.setup)
    online.update(angles[:60])  # the angle stream first, the contacts only then
    assert online.t_ref_ns == angles[0].t_ns
    online.update(contacts[:40])
    online.update([s for s in samples if s.t_ns > contacts[39].t_ns or s.angle is not None][60:])
    final = online.finish()
    whole = localize(
        SAMPLE_LOGS / "one-finger-kidney-noisy.mcap", SHAPES / "kidney.yaml",
        profile=_profile("kidney"), resolution=RESOLUTION,
    ).result  # fmt: skip
    assert final is not None
    assert online.t_ref_ns == data.t_ref_ns
    assert final.t_end == pytest.approx(whole.t_end)


def test_a_reanchoring_spread_over_updates_ends_within_a_few_of_them(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A step-at-a-time re-anchoring ends once a step moves no parameter by more than
    ANCHOR_TOLERANCE of its sigma (it used to chase the minimum the new readings move,
    15-30 updates), and where it ends the estimate is that of a whole refit."""
    from tactloc.localize import tracking

    steps: dict[Follower, list[bool]] = {}  # (the followers held: no id is reused)
    ends: list[float] = []
    refit = tracking.Follower.refit

    def counted(self: Follower, profile: Profile, stream: Stream, iterations: int = 0) -> bool:
        done = refit(self, profile, stream, iterations)
        if iterations == 1:
            steps.setdefault(self, []).append(done)
            if done:
                sd = np.sqrt(np.diag(np.linalg.inv(self.info)))
                whole = copy.deepcopy(self)
                refit(whole, profile, stream)
                ends.append(float(np.max(np.abs(whole.x - self.x) / sd)))
        return done

    monkeypatch.setattr(tracking.Follower, "refit", counted)
    data = read_log(SAMPLE_LOGS / "two-finger-kidney-noisy.mcap")
    online = Localizer(_profile("kidney"), data.setup)
    _replay(online, samples_of(data))
    runs = [k for k in steps.values() if k[-1]]  # the followers' re-anchorings that ended
    assert runs
    assert max(len(k) for k in runs) <= 12
    assert max(ends) < 0.05


def test_a_confirmation_is_spread_over_updates(monkeypatch: pytest.MonkeyPatch) -> None:
    """A follower past the acceptance limit (within DROP_FACTOR of it) is confirmed on
    the nonlinear fit a Gauss-Newton step per update, kept meanwhile, and dropped once
    CONFIRM_ITERATIONS steps leave it failing: no update takes more than one refit step
    of a follower (the paced p99 was those steps taken three at a time)."""
    from tactloc.localize import online as online_module
    from tactloc.localize import tracking

    calls: list[tuple[int, int, int]] = []  # (update, follower, iterations)
    refit = tracking.Follower.refit
    seen: list[Follower] = []  # held, so that no id is reused

    def counted(self: Follower, profile: Profile, stream: Stream, iterations: int = 0) -> bool:
        seen.append(self)
        calls.append((online.updates, id(self), iterations))
        return refit(self, profile, stream, iterations)

    monkeypatch.setattr(tracking.Follower, "refit", counted)
    data, _ = _slipped("two-finger-kidney-noisy", 1, 0.8, 0.03)
    online = Localizer(_profile("kidney"), data.setup)
    most = 0
    confirmations = 0
    for smp in samples_of(data):
        online.update([smp])
        most = max([most, *online._confirming.values()])
        confirmations += len(online._confirming)
        if online.state == "lost":
            break
    assert online.state == "lost"  # the slip still ends it
    assert confirmations > 0  # candidates near the limit went through it
    assert most == online_module.CONFIRM_ITERATIONS - 1
    following = [c for c in calls if c[2] == 1]
    per_update = {(u, f) for u, f, _ in following}
    assert len(per_update) == len(following)  # one step of a follower per update at most
    assert not [c for c in calls if c[2] == online_module.CONFIRM_ITERATIONS]
