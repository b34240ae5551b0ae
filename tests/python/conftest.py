"""Shared fixtures of the Python tests: the repository, the CLI binary, CSV writing."""

from __future__ import annotations

import os
import pathlib
import subprocess
import threading
import time
from typing import Any, Callable, Dict, List, Sequence

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
PAPER = ROOT / "scenarios" / "paper"


def cli_binary() -> pathlib.Path:
    """The `rodload` binary the Python results are compared with (RODLOAD_BIN, or the
    release build of this checkout)."""
    return pathlib.Path(os.environ.get("RODLOAD_BIN", ROOT / "target" / "release" / "rodload"))


@pytest.fixture(scope="session")
def cli() -> pathlib.Path:
    b = cli_binary()
    if not b.exists():
        pytest.fail(f"{b} not found: build it with `cargo build --release` (or set RODLOAD_BIN)")
    return b


def run_cli(cli: pathlib.Path, args: Sequence[str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(cli), *args], capture_output=True, text=True, check=False)


def write_points_csv(path: pathlib.Path, points: np.ndarray) -> None:
    """`x_m,y_m,z_m` rows with Python's shortest round-trip repr: the CLI reads back the very
    same doubles."""
    with open(path, "w") as f:
        f.write("x_m,y_m,z_m\n")
        for p in points:
            f.write(",".join(repr(float(v)) for v in p) + "\n")


def strip_elapsed(v: Any) -> Any:
    """`v` without its wall-clock times (`elapsed_s`, at any depth)."""
    if isinstance(v, dict):
        return {k: strip_elapsed(w) for k, w in v.items() if k != "elapsed_s"}
    if isinstance(v, list):
        return [strip_elapsed(w) for w in v]
    return v


def assert_same_json(a: Any, b: Any, rel: float = 1e-9, path: str = "$") -> None:
    """Equal structure, equal strings/booleans/nulls, numbers within `rel` (relative)."""
    if isinstance(a, dict):
        assert isinstance(b, dict), path
        assert sorted(a) == sorted(b), f"{path}: keys {sorted(a)} != {sorted(b)}"
        for k in a:
            assert_same_json(a[k], b[k], rel, f"{path}.{k}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), f"{path}: lengths differ"
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same_json(x, y, rel, f"{path}[{i}]")
    elif isinstance(a, bool) or a is None or isinstance(a, str):
        assert a == b, f"{path}: {a!r} != {b!r}"
    else:
        assert isinstance(b, (int, float)) and not isinstance(b, bool), f"{path}: {b!r}"
        assert abs(a - b) <= rel * max(abs(a), abs(b)) + 1e-300, f"{path}: {a!r} != {b!r}"


def all_numbers(v: Any) -> List[float]:
    if isinstance(v, dict):
        return [x for w in v.values() for x in all_numbers(w)]
    if isinstance(v, list):
        return [x for w in v for x in all_numbers(w)]
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return [float(v)]
    return []


def cli_flags(kw: Dict[str, Any]) -> List[str]:
    """Keyword arguments as the CLI's flags: `known_base=True` → `--known-base`, `alpha=0.05` →
    `--alpha 0.05`, False left out."""
    out: List[str] = []
    for k, v in kw.items():
        flag = "--" + k.replace("_", "-")
        if v is True:
            out.append(flag)
        elif v is not False:
            out += [flag, str(v)]
    return out


def ticks_while(work: Callable[[], None]) -> int:
    """How often the main thread ran Python while `work` ran on another thread."""
    done = threading.Event()
    ticks = 0

    def run() -> None:
        work()
        done.set()

    t = threading.Thread(target=run)
    t.start()
    while not done.is_set():
        ticks += 1
        time.sleep(0)
    t.join()
    return ticks
