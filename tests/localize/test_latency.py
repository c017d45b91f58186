"""Contact-stream latency (issue 15, item 2): realigned, fitted under a prior, named when refused."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from tactloc import defaults
from tactloc.api import localize
from tactloc.errors import NoSolutionError
from tactloc.geometry.profile import Profile
from tactloc.io.log_file import read_log, write_log
from tactloc.io.results import localization_to_json
from tactloc.io.shape_file import load_shape
from tactloc.kinematics.rolling import PiecewiseLinear
from tactloc.localize.noise import FingerPrior, Noise, resolve_priors
from tactloc.localize.readings import readings_at, stream_rate
from tactloc.localize.run import localize_readings
from tactloc.series import LogSetup, TactileLog
from tactloc.simulate import FingerMotion, Scenario, SensorErrors, simulate
from tests.conftest import SHAPES
from tests.localize.truth import arc_distance, true_s

NOISE = Noise(0.004, 0.0005, "log")
#: finger speeds that change (latency is observable only where they do)
VARYING = PiecewiseLinear(np.array([0.0, 1.0, 2.0, 3.0]), np.array([1.5, 2.5, 1.5, 2.5]))
VARYING_1 = PiecewiseLinear(np.array([0.0, 1.5, 3.0]), np.array([-1.5, -2.5, -1.5]))


@pytest.fixture(scope="module")
def kidney() -> Profile:
    return Profile(load_shape(SHAPES / "kidney.yaml").curve)


def _two(seed: int, lag: float, speeds: tuple[PiecewiseLinear, PiecewiseLinear]) -> Scenario:
    return Scenario(
        fingers=(
            FingerMotion(0.006, 0.03 + 0.05 * seed, speeds[0]),
            FingerMotion(0.005, 0.19 + 0.05 * seed, speeds[1]),
        ),
        duration=3.0,
        object_omega=PiecewiseLinear.constant(0.25),
        object_free=True,
        noise_u=0.004,
        noise_angle=0.0005,
        seed=seed,
        errors=SensorErrors(latency=(lag,)),
    )


def _worst_z(log: TactileLog, loc_candidates: tuple, t_ref: int, t_end: float, p: float) -> float:
    """The truth's distance from the nearest candidate, in that candidate's sigmas (worst finger)."""
    return min(
        max(
            arc_distance(k.s_end, true_s(log, k.finger, t_ref, t_end, p), p) / k.sigma_s
            for k in c.contacts
        )
        for c in loc_candidates
    )


def test_stream_rate_follows_a_changing_speed() -> None:
    rng = np.random.default_rng(0)
    t = np.arange(0.0, 3.0, 0.01) + rng.normal(0, 1e-4, 300)
    u = np.sin(2 * t) + rng.normal(0, 0.004, t.size)
    rate = stream_rate(np.sort(t), u[np.argsort(t)])
    inner = slice(20, -20)
    assert np.max(np.abs(rate[inner] - 2 * np.cos(2 * np.sort(t))[inner])) < 0.1


def test_a_realigned_log_moves_only_the_contact_streams(kidney: Profile) -> None:
    log = simulate(_two(0, 0.0, (VARYING, VARYING_1)), kidney).log
    moved = log.realigned((0.02, 0.0))
    assert moved.t_ref_ns == log.t_ref_ns
    assert np.array_equal(moved.fingers[0].u.t_ns, log.fingers[0].u.t_ns - 20_000_000)
    assert moved.fingers[1] is log.fingers[1]
    assert np.array_equal(moved.fingers[0].angle.t_ns, log.fingers[0].angle.t_ns)
    assert log.realigned((0.0, 0.0)) is log


@pytest.mark.parametrize(("seed", "bound"), [(1, 3.0), (2, 5.0)])
def test_two_fingers_with_a_late_contact_stream_stay_right(
    kidney: Profile, seed: int, bound: float
) -> None:
    """20 ms late where the speeds change: the default prior keeps the truth near a candidate
    (taken as in step, seed 2 was 14 sigma off: the data cannot tell latency from position;
    with the default 10 ms prior a 20 ms lag is 2 prior sigmas, and seed 2 ends 3.6 sigma off)."""
    log = simulate(_two(seed, 0.02, (VARYING, VARYING_1)), kidney).log
    rd = readings_at(log)
    priors = resolve_priors(None, None, log.setup)
    loc = localize_readings(
        kidney, rd, NOISE, object_free=True, max_candidates=None, priors=priors.fingers
    )
    p = kidney.perimeter
    assert _worst_z(log, loc.candidates, rd.t_ref_ns, loc.t_end, p) <= bound
    best = loc.candidates[0].contacts[0]
    assert best.latency is not None
    assert best.latency_sigma is not None
    assert abs(best.latency - 0.02) <= 3 * best.latency_sigma
    assert loc.latency_sigma == (defaults.LATENCY_SIGMA,) * 2


def test_without_a_latency_prior_the_refusal_names_the_latency(kidney: Profile) -> None:
    """Constant speeds, calibrated angles: a 20 ms lag leaves a constant misfit nothing absorbs."""
    steady = (PiecewiseLinear.constant(2.0), PiecewiseLinear.constant(-1.9))
    log = simulate(_two(0, 0.02, steady), kidney).log
    rd = readings_at(log)
    with pytest.raises(NoSolutionError) as info:
        localize_readings(
            kidney,
            rd,
            NOISE,
            object_free=True,
            calibrated=True,
            max_candidates=None,
            priors=(FingerPrior(0.03), FingerPrior(0.03)),
        )
    assert info.value.cause == "calibration"
    text = str(info.value)
    assert "a calibration problem, not another object" in text
    lags = [float(x) for x in re.findall(r"contact stream about ([\d.]+) ms late", text)]
    assert lags, text
    assert any(abs(x - 20) < 8 for x in lags), text


def test_one_finger_latency_is_fitted_sharply(kidney: Profile) -> None:
    sc = Scenario(
        fingers=(FingerMotion(0.006, 0.09, VARYING),),
        duration=3.0,
        noise_u=0.004,
        noise_angle=0.0005,
        seed=1,
        errors=SensorErrors(latency=(0.015,)),
    )
    log = simulate(sc, kidney).log
    rd = readings_at(log)
    priors = resolve_priors(None, None, log.setup)
    loc = localize_readings(kidney, rd, NOISE, max_candidates=None, priors=priors.fingers)
    k = loc.candidates[0].contacts[0]
    assert k.latency is not None
    assert k.latency_sigma is not None
    assert abs(k.latency - 0.015) <= 3 * k.latency_sigma
    assert k.latency_sigma < 0.003
    truth = true_s(log, 0, rd.t_ref_ns, loc.t_end, kidney.perimeter)
    assert arc_distance(k.s_end, truth, kidney.perimeter) <= 3 * k.sigma_s


def test_a_stated_latency_is_applied_and_reported(kidney: Profile, tmp_path: Path) -> None:
    log = simulate(_two(1, 0.02, (VARYING, VARYING_1)), kidney).log
    setup = LogSetup.of(
        log.setup.radii,
        True,
        noise_u=0.004,
        noise_angle=0.0005,
        angles_calibrated=True,
        contact_latency=(0.02, 0.02),
        contact_latency_sigma=(0.003, 0.003),
    )
    path = tmp_path / "late.mcap"
    write_log(TactileLog(setup, log.fingers, log.ground_truth), path)
    back = read_log(path)
    assert back.setup.contact_latency == (0.02, 0.02)
    assert back.setup.contact_latency_sigma == (0.003, 0.003)
    rep = localize(path, SHAPES / "kidney.yaml", max_candidates=None)
    doc = localization_to_json(rep)
    assert doc["latency_prior"] == {"mean": [0.02, 0.02], "sigma": [0.003, 0.003], "source": "log"}
    k = doc["candidates"][0]["contacts"][0]
    assert abs(k["latency"] - 0.02) <= 3 * k["latency_sigma"]
    truth = true_s(log, 0, rep.readings.t_ref_ns, rep.result.t_end, kidney.perimeter)
    assert arc_distance(k["s_end"], truth, kidney.perimeter) <= 3 * k["sigma_s"]


def test_where_the_latency_prior_comes_from() -> None:
    plain = LogSetup.of((0.006,), False)
    stated = LogSetup.of((0.006,), False, contact_latency=(0.012,))
    assert resolve_priors(None, None, plain).fingers[0].latency_sigma == defaults.LATENCY_SIGMA
    assert resolve_priors(None, None, plain).latency_source == "default"
    exact = resolve_priors(None, None, stated)
    assert (exact.fingers[0].latency, exact.fingers[0].latency_sigma) == (0.012, 0.0)
    assert exact.latency_source == "log"
    assert resolve_priors(None, 0.005, stated).fingers[0].latency_sigma == 0.005
    with pytest.raises(ValueError, match=r"`latency_sigma` = 2.0 must be a 1-sigma in seconds"):
        resolve_priors(None, 2.0, plain)
    assert math.isclose(resolve_priors(None, 0.0, plain).fingers[0].latency_sigma, 0.0)


def test_a_bad_stated_latency_is_refused(kidney: Profile, tmp_path: Path) -> None:
    from tactloc.errors import LogError

    log = simulate(_two(0, 0.0, (VARYING, VARYING_1)), kidney).log
    meta = dict(log.setup.metadata, finger0_contact_latency="2.5", finger1_contact_latency="0")
    bad = LogSetup(**{**log.setup.__dict__, "metadata": meta})
    path = tmp_path / "bad.mcap"
    write_log(TactileLog(bad, log.fingers), path)
    with pytest.raises(LogError, match=r"`finger0_contact_latency` = '?2.5'?: must be seconds in"):
        read_log(path)
    meta = dict(log.setup.metadata, finger0_contact_latency="0.01")
    write_log(TactileLog(LogSetup(**{**log.setup.__dict__, "metadata": meta}), log.fingers), path)
    with pytest.raises(
        LogError, match=r"gives `finger\{i\}_contact_latency` for some fingers only"
    ):
        read_log(path)


@pytest.mark.parametrize("window", [5, 7, 21, 51])
def test_the_rate_filters_equal_scipys(window: int) -> None:
    """savgol_slope and running_median are scipy.signal.savgol_filter (quadratic, first
    derivative, mode interp) and scipy.ndimage.median_filter (mode nearest), written
    out so that localizing imports neither; compared on random walks of several lengths,
    the window's own length included."""
    from scipy.ndimage import median_filter
    from scipy.signal import savgol_filter

    from tactloc.localize.readings import running_median, savgol_slope

    rng = np.random.default_rng(window)
    for m in (window, window + 1, 100, 503):
        y = np.cumsum(rng.normal(size=m))
        np.testing.assert_allclose(
            savgol_slope(y, window), savgol_filter(y, window, 2, deriv=1), atol=1e-12
        )
        x = rng.normal(size=(2, m))
        np.testing.assert_array_equal(
            running_median(x, 5), median_filter(x, size=(1, 5), mode="nearest")
        )
