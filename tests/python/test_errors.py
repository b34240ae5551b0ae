"""Bad input raises rodload.InputError (a ValueError) with the CLI's message."""

from __future__ import annotations

import pathlib
import re

import numpy as np
import pytest

import rodload
from conftest import PAPER, run_cli, write_points_csv

ROD = PAPER / "table1_test10.toml"


@pytest.fixture(scope="module")
def points() -> np.ndarray:
    return rodload.simulate(ROD).points_m


def cli_error(cli: pathlib.Path, tmp_path: pathlib.Path, pts: np.ndarray, *flags: str) -> str:
    """The CLI's message for the same points, with the file's name replaced by `points`."""
    csv = tmp_path / "p.csv"
    write_points_csv(csv, pts)
    if "--model" not in flags:
        flags = ("--model", "auto", *flags)
    r = run_cli(cli, ["estimate", "--rod", str(ROD), "--points", str(csv), "--quiet", *flags])
    assert r.returncode != 0
    msg = r.stderr.strip().splitlines()[-1]
    assert msg.startswith("error: ")
    return msg[len("error: "):].replace(str(csv), "points")


def test_the_classes() -> None:
    assert issubclass(rodload.InputError, ValueError)
    assert issubclass(rodload.InputError, rodload.RodloadError)
    assert issubclass(rodload.RodloadError, RuntimeError)


@pytest.mark.parametrize("shape", [(98, 2), (98,), (3, 98), (2, 98, 3)])
def test_wrong_array_shape(shape: tuple) -> None:
    with pytest.raises(rodload.InputError, match=re.escape("expected (N, 3)")):
        rodload.estimate(np.ones(shape), ROD)


def test_not_numbers() -> None:
    with pytest.raises(rodload.InputError, match="not an array of numbers"):
        rodload.estimate([["a", "b", "c"]] * 20, ROD)


def test_nan_as_the_cli_says(points: np.ndarray, cli: pathlib.Path, tmp_path: pathlib.Path) -> None:
    bad = points.copy()
    bad[7, 1] = np.nan
    with pytest.raises(rodload.InputError) as e:
        rodload.estimate(bad, ROD)
    assert str(e.value) == "points: row 8 is not finite (NaN or infinity)"
    assert str(e.value) == cli_error(cli, tmp_path, bad)


def test_tip_first_as_the_cli_says(points: np.ndarray, cli: pathlib.Path, tmp_path: pathlib.Path) -> None:
    with pytest.raises(rodload.InputError, match="tip-first: reverse them") as e:
        rodload.estimate(points[::-1], ROD)
    assert str(e.value) == cli_error(cli, tmp_path, points[::-1])


def test_too_few_points(points: np.ndarray) -> None:
    with pytest.raises(rodload.InputError, match="a fit needs at least"):
        rodload.estimate(points[:3], ROD)


def test_missing_rod_key(points: np.ndarray) -> None:
    rod = {"length_m": 0.3, "diameter_m": 1.4e-3, "shear_modulus_pa": 79e9}
    with pytest.raises(rodload.InputError, match="youngs_modulus_pa"):
        rodload.estimate(points, rod)


def test_unknown_rod_key(points: np.ndarray) -> None:
    rod = {"length_m": 0.3, "diameter_m": 1.4e-3, "youngs_modulus_pa": 207e9, "shear_modulus_pa": 79e9, "lenght": 1}
    with pytest.raises(rodload.InputError, match="lenght"):
        rodload.estimate(points, rod)


def test_bad_rod_value(points: np.ndarray) -> None:
    rod = {"length_m": -0.3, "diameter_m": 1.4e-3, "youngs_modulus_pa": 207e9, "shear_modulus_pa": 79e9}
    with pytest.raises(rodload.InputError, match="length_m"):
        rodload.estimate(points, rod)


def test_missing_rod_file(points: np.ndarray) -> None:
    with pytest.raises(rodload.InputError, match="no_such_rod.toml"):
        rodload.estimate(points, "no_such_rod.toml")


def test_options_as_the_cli_says(points: np.ndarray, cli: pathlib.Path, tmp_path: pathlib.Path) -> None:
    with pytest.raises(rodload.InputError) as e:
        rodload.estimate(points, ROD, alpha=0.7)
    assert str(e.value) == cli_error(cli, tmp_path, points, "--alpha", "0.7")
    with pytest.raises(rodload.InputError) as e:
        rodload.estimate(points, ROD, model="auto", terms=3)
    assert str(e.value) == cli_error(cli, tmp_path, points, "--model", "auto", "--terms", "3")
    with pytest.raises(rodload.InputError, match="invalid model"):
        rodload.estimate(points, ROD, model="spline")
    with pytest.raises(rodload.InputError, match="invalid terms"):
        rodload.estimate(points, ROD, terms=-1)
    with pytest.raises(rodload.InputError, match="invalid alpha = 'often'"):
        rodload.estimate(points, ROD, alpha="often")  # type: ignore[arg-type]
    with pytest.raises(rodload.InputError, match="invalid steps"):
        rodload.estimate(points, ROD, steps=2.5)  # type: ignore[arg-type]


def test_estimate_many_names_the_shape(points: np.ndarray) -> None:
    bad = points.copy()
    bad[2, 0] = np.inf
    with pytest.raises(rodload.InputError, match=re.escape("points[1]: row 3 is not finite")):
        rodload.estimate_many([points, bad], ROD, model="dirac")


def test_bad_scenario_for_simulate() -> None:
    with pytest.raises(rodload.InputError, match="youngs_modulus_pa"):
        rodload.simulate({"rod": {"length_m": 0.2, "diameter_m": 1e-3, "shear_modulus_pa": 79e9}})
