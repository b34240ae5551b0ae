"""rodload.extract against `rodload extract` on a photograph rendered by `rodload render`."""

from __future__ import annotations

import pathlib

import numpy as np
import pytest

import rodload
from conftest import PAPER, ROOT, run_cli

CAMERA = ROOT / "scenarios" / "cameras" / "paper_1080p.toml"
ROD = PAPER / "table1_test14.toml"


@pytest.fixture(scope="module")
def photo(cli: pathlib.Path, tmp_path_factory: pytest.TempPathFactory) -> pathlib.Path:
    d = tmp_path_factory.mktemp("photo")
    r = run_cli(cli, ["render", str(ROD), "--camera", str(CAMERA), "--out", str(d / "photo.png")])
    assert r.returncode == 0, r.stderr
    r = run_cli(cli, ["extract", "--image", str(d / "photo.png"), "--camera", str(CAMERA), "--rod", str(ROD),
                      "--out", str(d / "points.csv")])
    assert r.returncode == 0, r.stderr
    return d


def test_extract_equals_the_cli(photo: pathlib.Path) -> None:
    # The CLI writes x_m,y_m,z_m,s_m: the points and their arc lengths from the clamp.
    table = np.loadtxt(photo / "points.csv", delimiter=",", skiprows=1)
    assert table.shape[1] == 4
    expected, arc = table[:, :3], table[:, 3]
    assert arc[0] == 0.0 and np.all(np.diff(arc) > 0)
    got = rodload.extract(photo / "photo.png", CAMERA, ROD)
    assert got.shape == expected.shape and got.shape[1] == 3
    np.testing.assert_allclose(got, expected, rtol=1e-11, atol=1e-15)  # the CSV's 13 digits
    est = rodload.estimate(got, ROD, model="dirac")
    assert est.converged


def test_extract_from_an_array(photo: pathlib.Path) -> None:
    image = pytest.importorskip("PIL.Image")
    rgb = np.asarray(image.open(photo / "photo.png").convert("RGB"))
    np.testing.assert_array_equal(rodload.extract(rgb, CAMERA, ROD), rodload.extract(photo / "photo.png", CAMERA, ROD))


def test_extract_refuses_a_bad_image() -> None:
    with pytest.raises(rodload.InputError, match=r"\(H, W, 3\) uint8"):
        rodload.extract(np.zeros((10, 10), dtype=np.uint8), CAMERA, ROD)
    with pytest.raises(rodload.InputError, match=r"\(H, W, 3\) uint8"):
        rodload.extract(np.zeros((10, 10, 3)), CAMERA, ROD)
    with pytest.raises(rodload.InputError, match="no_such.png"):
        rodload.extract("no_such.png", CAMERA, ROD)


SIDE = ROOT / "scenarios" / "cameras" / "paper_1080p_side40.toml"


def cli_table(cli: pathlib.Path, out: pathlib.Path, *args: str) -> np.ndarray:
    r = run_cli(cli, ["extract", *args, "--rod", str(ROD), "--out", str(out)])
    assert r.returncode == 0, r.stderr
    table: np.ndarray = np.loadtxt(out, delimiter=",", skiprows=1)
    return table


def test_extract_window_and_arc_lengths_equal_the_cli(photo: pathlib.Path, cli: pathlib.Path) -> None:
    """`method="window"` with the arc lengths: the CLI's `--method window` table (its first
    centroid half a window past the clamp)."""
    table = cli_table(cli, photo / "window.csv", "--image", str(photo / "photo.png"), "--camera", str(CAMERA),
                      "--method", "window")
    points, arc = rodload.extract(photo / "photo.png", CAMERA, ROD, method="window", with_arc_lengths=True)
    np.testing.assert_allclose(points, table[:, :3], rtol=1e-11, atol=1e-15)
    np.testing.assert_allclose(arc, table[:, 3], rtol=1e-11, atol=1e-15)
    assert arc[0] > 0.0
    est = rodload.estimate(points, ROD, model="dirac", s_m=arc)
    assert est.to_dict()["observed"]["arc_lengths"] == "measured"


def test_extract_two_views_equals_the_cli(photo: pathlib.Path, cli: pathlib.Path) -> None:
    side = photo / "side.png"
    r = run_cli(cli, ["render", str(ROD), "--camera", str(SIDE), "--out", str(side)])
    assert r.returncode == 0, r.stderr
    table = cli_table(cli, photo / "two.csv", "--image", str(photo / "photo.png"), "--camera", str(CAMERA),
                      "--image", str(side), "--camera", str(SIDE))
    points, arc = rodload.extract([photo / "photo.png", side], [CAMERA, SIDE], ROD, with_arc_lengths=True)
    np.testing.assert_allclose(points, table[:, :3], rtol=1e-11, atol=1e-15)
    np.testing.assert_allclose(arc, table[:, 3], rtol=1e-11, atol=1e-15)
    with pytest.raises(rodload.InputError, match="two views"):
        rodload.extract([photo / "photo.png", side], [CAMERA, SIDE], ROD, method="window")
    with pytest.raises(rodload.InputError, match="2 images and 1 cameras"):
        rodload.extract([photo / "photo.png", side], [CAMERA], ROD)
