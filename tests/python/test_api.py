"""The Python surface: attributes, dict/Scenario inputs, doc examples, stubs."""

from __future__ import annotations

import doctest
import pathlib
import shutil
import subprocess
import sys

import numpy as np
import pytest

import rodload
from conftest import PAPER, ROOT

ROD = PAPER / "table1_test10.toml"


def test_docstring_examples_run() -> None:
    failed, attempted = doctest.testmod(rodload)
    assert attempted >= 5 and failed == 0


def test_attributes_are_numpy_in_si() -> None:
    truth = rodload.simulate(ROD)
    est = rodload.estimate(truth.points_m, rodload.Scenario.from_path(str(ROD)), model="dirac")
    assert est.force_n.shape == (est.terms, 3) and est.force_n.dtype == np.float64
    assert est.s_m.shape == est.magnitude_n.shape == est.magnitude_sd_n.shape == (est.terms,)
    assert np.all(np.isfinite(est.magnitude_sd_n))
    point_s = est.point_s_m
    assert point_s is not None and point_s.shape == (len(truth.points_m),)
    assert est.distribution_s_m is None
    assert est["model"] == "dirac" and "conditioning" in est.keys()
    # The paper's Table I test 10: 4.96 N at 68 mm; the estimate is within its noise.
    assert abs(est.s_m[0] - 0.068) < 3e-3 and abs(est.magnitude_n[0] - 4.96) < 0.5
    np.testing.assert_allclose(truth.contact_s_m, [0.068], atol=1e-3)
    assert truth.position_m.shape == (len(truth.s_m), 3) and truth.outlier.dtype == bool
    f = rodload.estimate(truth.points_m, ROD, model="fourier")
    dist = f.distribution_n_per_m
    assert dist is not None and dist.shape[1] == 3
    assert "Estimate(model='fourier'" in repr(f)


def test_to_dict_is_a_copy() -> None:
    est = rodload.estimate(rodload.simulate(ROD).points_m, ROD, model="dirac")
    d = est.to_dict()
    d["loads"].clear()
    assert len(est.to_dict()["loads"]) == est.terms


def test_to_json_is_the_text() -> None:
    est = rodload.estimate(rodload.simulate(ROD).points_m, ROD, model="dirac")
    import json

    assert json.loads(est.to_json()) == est.to_dict()


def test_stubs_match_the_module() -> None:
    """stubtest: rodload/_native.pyi against the compiled module."""
    pytest.importorskip("mypy")
    r = subprocess.run(
        [sys.executable, "-m", "mypy.stubtest", "rodload._native", "--ignore-missing-stub"],
        capture_output=True, text=True, check=False,
    )
    assert r.returncode == 0, r.stdout + r.stderr


def test_examples_type_check_strictly() -> None:
    """mypy --strict on the examples, the benchmark and the package's own source."""
    pytest.importorskip("mypy")
    targets = [str(p) for p in (ROOT / "examples" / "python").glob("*.py")]
    targets += [str(ROOT / "benches" / "python_overhead.py"), str(ROOT / "crates" / "rodload-py" / "python" / "rodload")]
    r = subprocess.run(
        [sys.executable, "-m", "mypy", "--strict", "--ignore-missing-imports", *targets],
        capture_output=True, text=True, check=False, cwd=str(ROOT / "tests"),
    )
    assert r.returncode == 0, r.stdout + r.stderr
