"""Points files: CSV, text and .npy read alike; bad lines and arrays named."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tactloc.errors import ShapeError
from tactloc.io.points import read_points


def test_csv_text_and_npy_read_alike(tmp_path: Path) -> None:
    pts = np.array([[0.01, 0.0], [0.0, 0.01], [-0.01, 0.0]])
    (tmp_path / "p.csv").write_text("x,y\n0.01, 0.0\n0.0,0.01 # a comment\n\n-0.01,0\n")
    (tmp_path / "p.txt").write_text("# measured\n0.01 0.0\n0.0 0.01\n-0.01 0\n")
    np.save(tmp_path / "p.npy", pts)
    for name in ("p.csv", "p.txt", "p.npy"):
        np.testing.assert_array_equal(read_points(tmp_path / name), pts)


def test_bad_points_files_are_refused(tmp_path: Path) -> None:
    (tmp_path / "a.csv").write_text("0.01, 0.0\n0.0, oops\n")
    with pytest.raises(ShapeError, match=r"a.csv: line 2: '0.0, oops' is not two numbers"):
        read_points(tmp_path / "a.csv")
    (tmp_path / "b.csv").write_text("0.01, 0.0, 1\n")
    with pytest.raises(ShapeError, match=r"b.csv: line 1: '0.01, 0.0, 1' has 3 numbers"):
        read_points(tmp_path / "b.csv")
    (tmp_path / "c.csv").write_text("# nothing\n")
    with pytest.raises(ShapeError, match=r"c.csv: no points"):
        read_points(tmp_path / "c.csv")
    np.save(tmp_path / "d.npy", np.zeros((4, 3)))
    with pytest.raises(ShapeError, match=r"d.npy: the array has shape \(4, 3\)"):
        read_points(tmp_path / "d.npy")
    (tmp_path / "e.npy").write_text("not numpy")
    with pytest.raises(ShapeError, match=r"e.npy: not a NumPy array file"):
        read_points(tmp_path / "e.npy")
    with pytest.raises(ShapeError, match=r"no such file"):
        read_points(tmp_path / "missing.npy")
