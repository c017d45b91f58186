"""Profiles kept on disk: read back equal to the built ones, keyed, bounded, never in the way."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from tactloc.geometry.profile import Profile
from tactloc.io import profile_cache
from tactloc.io.profile_cache import CACHE_ENV, cache_dir, cached_profile
from tactloc.io.shape_file import load_shape
from tests.conftest import SHAPES


@pytest.fixture(autouse=True)
def _files_only() -> None:
    """Each test reads the files, not the profiles kept in memory by an earlier one."""
    profile_cache.clear_memory()


@pytest.mark.parametrize("name", ["kidney", "ellipse", "limacon", "clover", "rounded-rectangle"])
def test_a_profile_read_back_evaluates_as_the_one_built(tmp_path: Path, name: str) -> None:
    curve = load_shape(SHAPES / f"{name}.yaml").curve
    built = cached_profile(curve, 2048, tmp_path)
    (kept,) = tmp_path.glob("profile-*.prof")
    assert cached_profile(curve, 2048, tmp_path) is built  # kept in memory
    profile_cache.clear_memory()
    read = cached_profile(curve, 2048, tmp_path)
    assert read is not built
    fresh = Profile(curve, 2048)
    s = np.random.default_rng(1).uniform(-1.0, 2.0, 3000) * fresh.perimeter
    for prof in (built, read):
        got, want = prof.evaluate(s), fresh.evaluate(s)
        assert np.array_equal(got.psi, want.psi)
        assert np.array_equal(got.point, want.point)
        assert np.array_equal(prof.curvature(s), fresh.curvature(s))
        assert np.array_equal(prof.evaluate_curve(s).psi, fresh.evaluate_curve(s).psi)
        assert np.array_equal(prof.parameter(s), fresh.parameter(s))
        assert np.array_equal(prof.kappa, fresh.kappa)
        assert np.array_equal(prof.points, fresh.points)
        assert (prof.perimeter, prof.h, prof.psi_error, prof.total_turning) == (
            fresh.perimeter, fresh.h, fresh.psi_error, fresh.total_turning
        )  # fmt: skip
    assert not read.s.flags.writeable
    assert kept.exists()


def test_curves_and_resolutions_have_files_of_their_own(tmp_path: Path) -> None:
    kidney = load_shape(SHAPES / "kidney.yaml").curve
    ellipse = load_shape(SHAPES / "ellipse.yaml").curve
    cached_profile(kidney, 1024, tmp_path)
    cached_profile(kidney, 2048, tmp_path)
    cached_profile(ellipse, 1024, tmp_path)
    assert len(list(tmp_path.glob("profile-*.prof"))) == 3
    assert cached_profile(ellipse, 1024, tmp_path).perimeter == pytest.approx(
        Profile(ellipse, 1024).perimeter, abs=0
    )


def test_a_damaged_file_is_rebuilt(tmp_path: Path) -> None:
    curve = load_shape(SHAPES / "kidney.yaml").curve
    cached_profile(curve, 1024, tmp_path)
    (path,) = tmp_path.glob("profile-*.prof")
    whole = path.stat().st_size
    path.write_bytes(path.read_bytes()[: whole // 2])
    profile_cache.clear_memory()  # as a new process
    prof = cached_profile(curve, 1024, tmp_path)
    assert prof.perimeter == Profile(curve, 1024).perimeter
    assert path.stat().st_size == whole  # written anew
    assert "_node_t" in profile_cache._load_arrays(path.read_bytes())


@pytest.mark.parametrize(
    "damage",
    ["flipped", "cut", "magic", "header"],
)
def test_a_file_damaged_anywhere_is_refused(damage: str) -> None:
    state = {"a": np.arange(5.0), "b": np.arange(12, dtype=np.int64).reshape(3, 4)}
    raw = profile_cache._dump_arrays(state)
    back = profile_cache._load_arrays(raw)
    assert set(back) == {"a", "b"}
    assert np.array_equal(back["b"], state["b"])
    assert back["b"].dtype == np.int64
    bad = {
        "flipped": raw[:-3] + bytes([raw[-3] ^ 1]) + raw[-2:],
        "cut": raw[:-8],
        "magic": b"X" + raw[1:],
        "header": raw[:20] + b"[" + raw[21:],
    }[damage]
    with pytest.raises((ValueError, KeyError, TypeError)):
        profile_cache._load_arrays(bad)


def test_old_npz_files_are_removed_when_a_profile_is_written(tmp_path: Path) -> None:
    old = tmp_path / "profile-0123-1024-abcd.npz"
    old.write_bytes(b"format 1")
    cached_profile(load_shape(SHAPES / "ellipse.yaml").curve, 512, tmp_path)
    assert not old.exists()
    assert len(list(tmp_path.glob("profile-*.prof"))) == 1


def test_a_state_that_does_not_fit_together_is_refused() -> None:
    curve = load_shape(SHAPES / "kidney.yaml").curve
    state = Profile(curve, 8192).state()
    assert "fast_table" in state  # fine enough for the fast evaluator
    with pytest.raises(ValueError, match="lacks 'psi'"):
        Profile.from_state(curve, {k: v for k, v in state.items() if k != "psi"})
    bad = dict(state, s=state["s"][:-1])
    with pytest.raises(ValueError, match="does not match its resolution"):
        Profile.from_state(curve, bad)
    bad = dict(state, fast_first=state["fast_first"][:-1])
    with pytest.raises(ValueError, match="do not agree"):
        Profile.from_state(curve, bad)


def test_a_directory_that_cannot_be_written_is_not_used(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    curve = load_shape(SHAPES / "ellipse.yaml").curve
    prof = cached_profile(curve, 512, blocker / "cache")
    assert prof.perimeter == Profile(curve, 512).perimeter


def test_at_most_so_many_files_are_kept(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(profile_cache, "MAX_CACHED_PROFILES", 2)
    curve = load_shape(SHAPES / "ellipse.yaml").curve
    for i, res in enumerate((256, 512, 1024)):
        cached_profile(curve, res, tmp_path)
        for f in tmp_path.glob("profile-*.prof"):  # distinct ages, oldest first
            if f"-{res}-" in f.name:
                os.utime(f, (1000.0 + i, 1000.0 + i))
    names = sorted(f.name.split("-")[2] for f in tmp_path.glob("profile-*.prof"))
    assert names == ["1024", "512"]


def test_the_cache_directory_comes_from_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(CACHE_ENV, "/somewhere/else")
    assert cache_dir() == Path("/somewhere/else")
    for off in ("off", "0", "", "None"):
        monkeypatch.setenv(CACHE_ENV, off)
        assert cache_dir() is None
    monkeypatch.delenv(CACHE_ENV)
    monkeypatch.setenv("XDG_CACHE_HOME", "/xdg")
    assert cache_dir() == Path("/xdg/tactloc")


def test_with_the_cache_off_nothing_is_written(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv(CACHE_ENV, "off")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    curve = load_shape(SHAPES / "ellipse.yaml").curve
    cached_profile(curve, 512)
    assert not any(tmp_path.rglob("*.prof"))


def test_a_profile_built_by_other_code_is_not_read(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    curve = load_shape(SHAPES / "ellipse.yaml").curve
    cached_profile(curve, 512, tmp_path)
    monkeypatch.setattr(profile_cache, "_FINGERPRINT", "0123456789abcdef")
    cached_profile(curve, 512, tmp_path)
    assert len(list(tmp_path.glob("profile-*.prof"))) == 2
