"""The Python results against the CLI's files for the same input (the reference): an
Estimate's to_dict() is `rodload estimate`'s JSON (every number to 1e-9 relative; in fact
bit-identical, as both run the same code on the same doubles), a Truth's is `truth.json`."""

from __future__ import annotations

import json
import pathlib
from typing import Any, Dict, List

import numpy as np
import pytest

import rodload
from conftest import PAPER, ROOT, assert_same_json, cli_flags, run_cli, strip_elapsed, write_points_csv

CASES: List[Dict[str, Any]] = [
    {"case": "table1_test10", "model": "auto"},
    {"case": "table1_test10", "model": "dirac"},
    {"case": "table1_test10", "model": "fourier", "terms": 5},
    {"case": "table1_test10", "model": "dirac", "terms": 1, "probe": True},
    {"case": "table1_test10", "model": "dirac", "tol_m": 1e-4, "known_base": True},
    {"case": "table1_test03", "model": "fourier"},
    {"case": "table2_test2", "model": "auto"},
    {"case": "fig5_three_loads", "model": "dirac", "alpha": 0.05},
]


@pytest.mark.parametrize("spec", CASES, ids=lambda s: "-".join(f"{v}" for v in s.values()))
def test_estimate_equals_cli_json(spec: Dict[str, Any], cli: pathlib.Path, tmp_path: pathlib.Path) -> None:
    kw = dict(spec)
    rod = PAPER / f"{kw.pop('case')}.toml"
    points = rodload.simulate(rod).points_m
    csv = tmp_path / "points.csv"
    write_points_csv(csv, points)
    out = tmp_path / "estimate.json"
    r = run_cli(cli, ["estimate", "--rod", str(rod), "--points", str(csv), "--out", str(out), "--quiet", *cli_flags(kw)])
    # Exit 1: the chosen fit did not converge, the JSON written all the same.
    assert r.returncode in (0, 1) and out.exists(), r.stderr
    expected = json.loads(out.read_text())
    est = rodload.estimate(points, rod, **kw)
    assert est.converged == (r.returncode == 0) == expected["converged"]
    got = est.to_dict()
    assert_same_json(strip_elapsed(expected), strip_elapsed(got), rel=1e-9)
    # Every number of the JSON but the times is in fact the same double.
    assert strip_elapsed(expected) == strip_elapsed(got)
    # The attributes are the JSON's.
    assert est.model == expected["model"] and est.terms == expected["terms"]
    np.testing.assert_array_equal(est.s_m, [x["s_m"] for x in expected["loads"]])
    np.testing.assert_array_equal(est.force_n, np.array([x["force_n"] for x in expected["loads"]]).reshape(-1, 3))
    np.testing.assert_array_equal(est.base.force_n, expected["base"]["force_n"])
    np.testing.assert_array_equal(est.resultant_n, expected["resultant"]["force_n"])
    assert est.magnitude_sd_n.shape == est.s_m.shape
    # The attributes read the lean text: the JSON without its two large arrays, exactly.
    lean = json.loads(est._lean or "null")
    assert lean == {k: v for k, v in got.items() if k not in ("profile", "distribution")}


def test_simulate_equals_cli_truth(cli: pathlib.Path, tmp_path: pathlib.Path) -> None:
    for case in ["table1_test10", "table2_test2"]:
        path = PAPER / f"{case}.toml"
        r = run_cli(cli, ["simulate", str(path), "--out", str(tmp_path / case), "--no-plot"])
        assert r.returncode == 0, r.stderr
        truth = rodload.simulate(path)
        expected = json.loads((tmp_path / case / "truth.json").read_text())
        assert strip_elapsed(expected) == strip_elapsed(truth.to_dict())
        # points.csv and shape.csv hold 13 significant digits.
        pts = np.loadtxt(tmp_path / case / "points.csv", delimiter=",", skiprows=1)
        np.testing.assert_allclose(truth.points_m, pts, rtol=1e-11, atol=1e-15)
        shape = np.loadtxt(tmp_path / case / "shape.csv", delimiter=",", skiprows=1)
        np.testing.assert_allclose(truth.position_m, shape[:, 1:4], rtol=1e-11, atol=1e-15)
        np.testing.assert_allclose(truth.internal_force_n, shape[:, 4:7], rtol=1e-11, atol=1e-12)
        assert len(truth.contacts) == len(expected["contacts"])
        np.testing.assert_array_equal(truth.contact_s_m, [c["s_m"] for c in expected["contacts"]])


def test_estimate_many_equals_estimate() -> None:
    rod = PAPER / "table1_test10.toml"
    shapes = [rodload.simulate(PAPER / f"{c}.toml").points_m for c in ["table1_test10", "table1_test11", "table1_test12"]]
    one = [rodload.estimate(p, rod, model="dirac") for p in shapes]
    many = rodload.estimate_many(shapes, rod, model="dirac")
    assert [strip_elapsed(e.to_dict()) for e in one] == [strip_elapsed(e.to_dict()) for e in many]


def test_rod_as_dict_equals_rod_file() -> None:
    path = PAPER / "table1_test10.toml"
    tomllib = pytest.importorskip("tomllib")  # Python 3.11+; the dict form itself works on 3.9
    doc = tomllib.loads(path.read_text())
    points = rodload.simulate(path).points_m
    by_file = rodload.estimate(points, path, model="dirac")
    by_dict = rodload.estimate(points, doc, model="dirac")
    by_rod_keys = rodload.estimate(points, {"rod": doc["rod"], "base": doc.get("base", {})}, model="dirac")
    assert strip_elapsed(by_file.to_dict()) == strip_elapsed(by_dict.to_dict()) == strip_elapsed(by_rod_keys.to_dict())


def test_estimate_with_arc_lengths_equals_cli_json(cli: pathlib.Path, tmp_path: pathlib.Path) -> None:
    """Points that begin 18 mm past the clamp, with their arc lengths (`s_m`): the same JSON as
    the CLI reading an `s_m` column."""
    rod = PAPER / "table1_test10.toml"
    truth = rodload.simulate(rod)
    n = len(truth.points_m)
    length_m = rodload.as_scenario(rod).length_m
    s = np.array([length_m * i / (n - 1) for i in range(n)])
    keep = s >= 0.018
    points, arc = truth.points_m[keep], s[keep]
    csv = tmp_path / "points.csv"
    with open(csv, "w") as f:
        f.write("x_m,y_m,z_m,s_m\n")
        for p, a in zip(points, arc):
            f.write(",".join(repr(float(v)) for v in (*p, a)) + "\n")
    out = tmp_path / "estimate.json"
    r = run_cli(cli, ["estimate", "--rod", str(rod), "--points", str(csv), "--out", str(out), "--quiet", "--model", "dirac"])
    assert r.returncode == 0, r.stderr
    expected = json.loads(out.read_text())
    got = rodload.estimate(points, rod, model="dirac", s_m=arc).to_dict()
    assert strip_elapsed(expected) == strip_elapsed(got)
    assert got["observed"]["arc_lengths"] == "measured"
    with pytest.raises(rodload.InputError, match="s_m"):
        rodload.estimate(points, rod, model="dirac", s_m=arc[::-1])
    # estimate_many with the arc lengths of each shape (None: the even slots) is estimate's.
    many = rodload.estimate_many([points, truth.points_m], rod, model="dirac", s_m=[arc, None])
    assert strip_elapsed(many[0].to_dict()) == strip_elapsed(got)
    plain = rodload.estimate(truth.points_m, rod, model="dirac").to_dict()
    assert strip_elapsed(many[1].to_dict()) == strip_elapsed(plain)
    with pytest.raises(rodload.InputError, match="s_m: 1 arrays for 2 shapes"):
        rodload.estimate_many([points, truth.points_m], rod, model="dirac", s_m=[arc])


def test_estimate_with_known_noise_equals_cli_json(cli: pathlib.Path, tmp_path: pathlib.Path) -> None:
    """A tendon robot's 11 points with the sensor noise known (`--noise-sd-m`, issue 28): the
    same JSON as the CLI, the noise reported as told; the tracker takes it too; a value in
    millimetres is refused."""
    rod = ROOT / "scenarios" / "tendon" / "slack_two_weights.toml"
    points = rodload.simulate(rod).points_m
    csv = tmp_path / "points.csv"
    write_points_csv(csv, points)
    out = tmp_path / "estimate.json"
    args = ["estimate", "--rod", str(rod), "--points", str(csv), "--out", str(out), "--quiet"]
    r = run_cli(cli, [*args, "--model", "dirac", "--noise-sd-m", "1e-3"])
    assert r.returncode == 0, r.stderr
    expected = json.loads(out.read_text())
    got = rodload.estimate(points, rod, model="dirac", noise_sd_m=1e-3).to_dict()
    assert strip_elapsed(expected) == strip_elapsed(got)
    assert got["observed"]["noise_sd_known_m"] == 1e-3
    assert "noise_sd_known_m" not in rodload.estimate(points, rod, model="dirac").to_dict()["observed"]
    frame = rodload.Tracker(rod, noise_sd_m=1e-3).update(points)
    assert frame.noise_rms_m == pytest.approx(1e-3 * np.sqrt(2), rel=1e-12)
    with pytest.raises(rodload.InputError, match="millimetres"):
        rodload.estimate(points, rod, model="dirac", noise_sd_m=1.0)


def test_fit_tension_equals_cli_json(cli: pathlib.Path, tmp_path: pathlib.Path) -> None:
    """`fit_tension=True` is `--fit-tension`: the same JSON, with `tension_scale` and each
    tendon's `command_n`; `estimate_many` gives the same; without it neither key exists."""
    rod = ROOT / "scenarios" / "tendon" / "one_straight.toml"
    points = rodload.simulate(rod).points_m
    csv = tmp_path / "points.csv"
    write_points_csv(csv, points)
    out = tmp_path / "estimate.json"
    r = run_cli(cli, ["estimate", "--rod", str(rod), "--points", str(csv), "--out", str(out), "--quiet",
                      "--model", "dirac", "--fit-tension"])
    assert r.returncode in (0, 1) and out.exists(), r.stderr
    expected = json.loads(out.read_text())
    est = rodload.estimate(points, rod, model="dirac", fit_tension=True)
    got = est.to_dict()
    assert strip_elapsed(expected) == strip_elapsed(got)
    ts = got["tension_scale"]
    assert ts["value"] > 0 and ts["sd"] > 0 and len(ts["correlation"]["loads"]) == len(got["loads"])
    t = got["tendons"][0]
    assert t["command_n"] == 1.5 and t["tension_n"] == ts["value"] * 1.5
    many = rodload.estimate_many([points], rod, model="dirac", fit_tension=True)
    assert strip_elapsed(many[0].to_dict()) == strip_elapsed(got)
    plain = rodload.estimate(points, rod, model="dirac").to_dict()
    assert "tension_scale" not in plain and "command_n" not in plain["tendons"][0]


def test_estimate_with_direction_and_bound_equals_cli_json(cli: pathlib.Path, tmp_path: pathlib.Path) -> None:
    """Two hung weights' 11 points with the load direction known and the magnitude bounded
    (`--direction 0,0,-1 --max-force-n 0.06`, issue 28): the same JSON as the CLI, each load
    along -z with its `along_n`, `at_bound` where |F| reached the bound; a direction with two
    components and a bound of 0 are refused."""
    rod = ROOT / "scenarios" / "tendon" / "slack_two_weights.toml"
    points = rodload.simulate(rod).points_m
    csv = tmp_path / "points.csv"
    write_points_csv(csv, points)
    out = tmp_path / "estimate.json"
    args = ["estimate", "--rod", str(rod), "--points", str(csv), "--out", str(out), "--quiet", "--model", "dirac"]
    r = run_cli(cli, [*args, "--direction", "0,0,-2", "--max-force-n", "0.06"])
    assert r.returncode in (0, 1), r.stderr
    expected = json.loads(out.read_text())
    got = rodload.estimate(points, rod, model="dirac", direction=[0, 0, -2], max_force_n=0.06).to_dict()
    assert strip_elapsed(expected) == strip_elapsed(got)
    assert got["direction"]["unit"] == [0.0, 0.0, -1.0] and got["max_force_n"] == 0.06
    for load in got["loads"]:
        assert load["force_n"][:2] == [0.0, 0.0] and load["along_n"] == pytest.approx(-load["force_n"][2])
        assert load["at_bound"] == (abs(load["along_n"]) >= 0.06 * (1 - 1e-9))
    with pytest.raises(rodload.InputError, match="direction"):
        rodload.estimate(points, rod, model="dirac", direction=[0, 1])
    with pytest.raises(rodload.InputError, match="max-force-n"):
        rodload.estimate(points, rod, model="dirac", max_force_n=0.0)
