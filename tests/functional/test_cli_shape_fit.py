"""``tactloc shape fit``: measured points -> a shape whose localizations agree with the
true shape's, its own uncertainty included (the issue's done-when)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from tactloc.geometry.profile import Profile
from tactloc.io.shape_file import load_shape
from tests.cli import run
from tests.conftest import SAMPLE_LOGS, SHAPES

KIDNEY = SHAPES / "kidney.yaml"


@pytest.fixture(scope="module")
def fitted(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """2000 points of the kidney with 0.05 mm noise, in random order, fitted."""
    prof = Profile(load_shape(KIDNEY).curve)
    rng = np.random.default_rng(1)
    pts = prof.point(rng.uniform(0.0, prof.perimeter, 2000)) + rng.normal(0.0, 5e-5, (2000, 2))
    d = tmp_path_factory.mktemp("fit")
    np.savetxt(d / "kidney-points.csv", pts, delimiter=",", header="x,y", comments="")
    r = run("shape", "fit", str(d / "kidney-points.csv"), "--noise", "5e-5", "-o",
            str(d / "kidney-fit.yaml"))  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "2000 points (order: angle)" in r.stderr
    return d / "kidney-fit.yaml"


def test_the_fit_is_a_shape_with_its_uncertainty(fitted: Path) -> None:
    doc = yaml.safe_load(fitted.read_text())
    assert doc["curve"]["type"] == "bspline"
    assert 0 < doc["uncertainty"]["psi_sigma"] < 0.05
    shape = load_shape(fitted)
    assert shape.psi_sigma == doc["uncertainty"]["psi_sigma"]
    r = run("shape", "check", str(fitted))
    assert r.returncode == 0, r.stderr
    assert len(shape.psi_sigma_along) == 64
    bad = fitted.read_text().replace("psi_sigma_along:\n  - [0.0,", "psi_sigma_along:\n  - [-1.0,")
    from tactloc.errors import ShapeError
    from tactloc.io.shape_file import parse_shape

    with pytest.raises(ShapeError, match=r"`uncertainty.psi_sigma_along\[0\]` = \[-1.0, .*\]: "
                       r"must be \[s, sigma\], both >= 0, s increasing"):  # fmt: skip
        parse_shape(bad)


@pytest.mark.parametrize("log", ["one-finger-kidney-noisy", "two-finger-kidney-noisy"])
def test_localizations_on_the_fit_agree_with_the_true_shapes(fitted: Path, log: str) -> None:
    """Each contact's point_start and point_end on the fitted shape (its best-matching
    candidate) within 3x the combined sigma of the true shape's best candidate: both
    localizations' sigma_s and the fit's position uncertainty."""
    mcap = SAMPLE_LOGS / f"{log}.mcap"
    r_true = run("localize", str(mcap), "--shape", str(KIDNEY))
    r_fit = run("localize", str(mcap), "--shape", str(fitted), "--max-candidates", "0")
    assert r_true.returncode == 0, r_true.stderr
    assert r_fit.returncode == 0, r_fit.stderr
    assert "the shape's own uncertainty" in r_fit.stderr
    true = json.loads(r_true.stdout)["candidates"][0]
    position = load_shape(fitted).position_sigma
    worst = []
    for cand in json.loads(r_fit.stdout)["candidates"]:
        z = 0.0
        for kt, kf in zip(true["contacts"], cand["contacts"], strict=True):
            sigma = math.sqrt(kt["sigma_s"] ** 2 + kf["sigma_s"] ** 2 + position**2)
            for end in ("point_start", "point_end"):
                z = max(z, math.dist(kt[end], kf[end]) / sigma)
        worst.append(z)
    assert min(worst) <= 3.0


def test_refusals(tmp_path: Path) -> None:
    (tmp_path / "few.csv").write_text("0,0\n1,0\n0,1\n")
    r = run("shape", "fit", str(tmp_path / "few.csv"), "--noise", "1e-4")
    assert r.returncode == 1
    assert "few.csv: 3 points: a closed outline needs at least 16" in r.stderr
    r = run("shape", "fit", str(tmp_path / "few.csv"))
    assert r.returncode == 2
    assert not (tmp_path / "out.yaml").exists()


def test_the_online_localizer_widens_the_noise_alike(fitted: Path) -> None:
    """Localizer on a fitted shape uses the same widened angle noise as localize."""
    from tactloc import Localizer
    from tactloc.io.log_file import read_log

    shape = load_shape(fitted)
    setup = read_log(SAMPLE_LOGS / "one-finger-kidney-noisy.mcap").setup
    with Localizer(shape, setup) as online:
        assert setup.noise_angle is not None
        want = math.hypot(setup.noise_angle, math.sqrt(2.0) * shape.psi_sigma)
        assert online.noise.angle == pytest.approx(want)
