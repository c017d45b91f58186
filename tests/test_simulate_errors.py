"""The simulator's sensor-error model (``errors:``): each error is what it says, and nothing else."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from tactloc.errors import ScenarioError
from tactloc.geometry.profile import Profile
from tactloc.io.scenario_file import load_scenario
from tactloc.io.shape_file import load_shape
from tactloc.kinematics.rolling import PiecewiseLinear
from tactloc.simulate import FingerMotion, Scenario, SensorErrors, simulate
from tests.conftest import SHAPES


@pytest.fixture(scope="module")
def kidney() -> Profile:
    return Profile(load_shape(SHAPES / "kidney.yaml").curve, 4096)


def one_finger(**kw: object) -> Scenario:
    base = Scenario(
        fingers=(FingerMotion(0.006, 0.03, PiecewiseLinear.constant(2.0)),),
        duration=3.0,
        seed=3,
    )
    return dataclasses.replace(base, **kw)  # type: ignore[arg-type]


def _u(sim: object) -> tuple[np.ndarray, np.ndarray]:
    f = sim.log.fingers[0]  # type: ignore[attr-defined]
    return f.u.t_ns / 1e9, f.u.value


def test_no_errors_is_the_base_scenario(kidney: Profile) -> None:
    a = simulate(one_finger(noise_u=0.004), kidney)
    b = simulate(one_finger(noise_u=0.004, errors=SensorErrors()), kidney)
    assert np.array_equal(_u(a)[1], _u(b)[1])


def test_a_stated_radius_error_changes_only_the_metadata(kidney: Profile) -> None:
    clean = simulate(one_finger(), kidney)
    off = simulate(one_finger(errors=SensorErrors(radius=(0.02,))), kidney)
    assert off.log.setup.radii[0] == pytest.approx(0.006 * 1.02)
    assert off.log.setup.metadata["finger0_radius"] == repr(0.006 * 1.02)
    assert np.array_equal(_u(clean)[1], _u(off)[1])


def test_latency_delays_the_contact_stream(kidney: Profile) -> None:
    clean = simulate(one_finger(), kidney)
    late = simulate(one_finger(errors=SensorErrors(latency=(0.01,))), kidney)
    t, u = _u(late)
    tc, uc = _u(clean)
    assert np.array_equal(t, tc)  # same stamps
    inside = t > 0.02
    assert np.allclose(u[inside], np.interp(t[inside] - 0.01, tc, uc), atol=1e-4)
    assert not np.allclose(u[inside], uc[inside], atol=1e-3)
    # the angle stream is on time
    assert np.array_equal(late.log.fingers[0].angle.value, clean.log.fingers[0].angle.value)


def test_gain_and_drift(kidney: Profile) -> None:
    clean = simulate(one_finger(), kidney)
    bad = simulate(one_finger(errors=SensorErrors(u_gain=(0.03,), u_drift=(0.01,))), kidney)
    t, u = _u(bad)
    assert np.allclose(u, 1.03 * _u(clean)[1] + 0.01 * t, rtol=0, atol=1e-10)  # t to the ns


def test_correlated_noise_has_the_stated_size_and_correlation(kidney: Profile) -> None:
    sc = one_finger(noise_u=0.004, errors=SensorErrors(correlation_time=0.02), duration=60.0)
    clean = simulate(one_finger(duration=60.0), kidney)
    e = _u(simulate(sc, kidney))[1] - _u(clean)[1]
    assert np.std(e) == pytest.approx(0.004, rel=0.1)
    lag1 = float(np.corrcoef(e[:-1], e[1:])[0, 1])
    assert lag1 == pytest.approx(math.exp(-1 / (100 * 0.02)), abs=0.03)  # 100 Hz contact stream
    white = _u(simulate(one_finger(noise_u=0.004, duration=60.0), kidney))[1] - _u(clean)[1]
    assert abs(float(np.corrcoef(white[:-1], white[1:])[0, 1])) < 0.05


def test_spikes(kidney: Profile) -> None:
    clean = simulate(one_finger(duration=30.0), kidney)
    sc = one_finger(duration=30.0, errors=SensorErrors(spike_fraction=0.01, spike_size=0.1))
    d = _u(simulate(sc, kidney))[1] - _u(clean)[1]
    hit = np.abs(d) > 0.05
    assert np.allclose(np.abs(d[hit]), 0.1)
    assert np.count_nonzero(hit) == pytest.approx(0.01 * d.size, rel=0.35)
    assert np.all(d[~hit] == 0)


def test_stated_noise(kidney: Profile) -> None:
    none = simulate(one_finger(noise_u=0.004, errors=SensorErrors(stated_noise=None)), kidney)
    assert "noise_u" not in none.log.setup.metadata
    assert none.log.setup.noise_u is None
    half = SensorErrors(stated_noise=(0.002, 0.0005))
    low = simulate(one_finger(noise_u=0.004, errors=half), kidney)
    assert low.log.setup.noise_u == 0.002
    assert low.log.setup.metadata["noise_angle"] == "0.0005"


def _scenario(tmp_path: Path, errors: str) -> Path:
    p = tmp_path / "s.yaml"
    p.write_text(
        f"shape: {SHAPES / 'kidney.yaml'}\nduration: 1\n"
        "fingers:\n  - {radius: 0.006, start: 0.03, omega: 2.0}\n  - {radius: 0.005, start: 0.2, omega: -2.0}\n"
        "object: {free: true}\n" + errors
    )
    return p


def test_the_errors_section_of_a_scenario_file(tmp_path: Path) -> None:
    spec = load_scenario(
        _scenario(
            tmp_path,
            "errors:\n  radius: [0.02, -0.01]\n  latency: 0.01\n  correlation_time: 0.02\n"
            "  spikes: {fraction: 0.01, size: 0.1}\n  stated_noise: none\n",
        )
    )
    e = spec.build(0.3).errors
    assert e.radius == (0.02, -0.01)
    assert SensorErrors.per_finger(e.latency, 1) == 0.01
    assert (e.correlation_time, e.spike_fraction, e.spike_size) == (0.02, 0.01, 0.1)
    assert e.stated_noise is None
    e = load_scenario(_scenario(tmp_path, "errors: {stated_noise: {u: 0.001}}\n")).build(0.3).errors
    assert e.stated_noise == (0.001, 0.0)


@pytest.mark.parametrize(
    ("errors", "message"),
    [
        (
            "errors: {radius: [0.1, 0.1, 0.1]}",
            r"field `errors.radius` = \[0.1, 0.1, 0.1\]: must be a number or a list of 1 to 2 numbers",
        ),
        ("errors: {latency: -0.01}", r"field `errors.latency` = -0.01: must be >= 0"),
        (
            "errors: {spikes: {fraction: 2}}",
            r"field `errors.spikes.fraction` = 2.0: must be at most 1",
        ),
        (
            "errors: {lag: 1}",
            r"unknown field `errors.lag`; allowed here: correlation_time, latency, radius",
        ),
        ("errors: {stated_noise: 3}", r"field `errors.stated_noise` = 3: must be a mapping"),
    ],
)
def test_bad_errors_are_refused(tmp_path: Path, errors: str, message: str) -> None:
    with pytest.raises(ScenarioError, match=message):
        load_scenario(_scenario(tmp_path, errors + "\n")).build(0.3)


def test_impossible_errors_are_refused_by_the_simulator(kidney: Profile) -> None:
    with pytest.raises(ScenarioError, match=r"`errors.radius` = -1.0 must be a finite number > -1"):
        simulate(one_finger(errors=SensorErrors(radius=(-1.0,))), kidney)
