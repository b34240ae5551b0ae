"""examples/python/table1_test10.py runs and recovers the paper's load (4.96 N at 68 mm)."""

from __future__ import annotations

import importlib.util
import pathlib
import re
import subprocess
import sys

from conftest import ROOT


def test_table1_test10_example(tmp_path: pathlib.Path) -> None:
    out = tmp_path / "t10.png"
    r = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "python" / "table1_test10.py"), "--out", str(out)],
        capture_output=True, text=True, check=False,
    )
    assert r.returncode == 0, r.stderr
    m = re.search(r"estimate:\s+([\d.]+) ± ([\d.]+) N at s = ([\d.]+) mm", r.stdout)
    assert m, r.stdout
    force, sd, s_mm = (float(g) for g in m.groups())
    assert abs(force - 4.96) <= 3 * sd and abs(s_mm - 68.0) < 3.0
    assert out.exists() == (importlib.util.find_spec("matplotlib") is not None)
