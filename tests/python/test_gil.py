"""Long calls release the GIL: two threads estimating two shapes run in parallel.

The estimates are point-force fits (`model="dirac"`). One alone in the process runs some fits
ahead on the second core (`rodload_estimate::ahead`); two at once keep one core each.
`model="auto"` and Fourier's chosen order fit their independent candidates on every core
themselves (rayon), so two such calls share the cores rather than each taking one."""

from __future__ import annotations

import os
import time
from concurrent.futures import ThreadPoolExecutor
from typing import List

import numpy as np
import pytest

import rodload
from conftest import PAPER, ticks_while

ROD = PAPER / "table1_test10.toml"


@pytest.fixture(scope="module")
def shapes() -> List[np.ndarray]:
    return [rodload.simulate(PAPER / f"{c}.toml").points_m for c in ["table1_test10", "table1_test11"]]


def test_python_runs_during_an_estimate(shapes: List[np.ndarray]) -> None:
    """Whatever the machine's load: the main thread keeps running Python while another
    thread is inside an estimate. Five estimates (about 40 ms): a lone estimate may keep
    both cores busy, and the main thread then runs only in the slices the OS gives it; with
    the GIL held it would run only between the calls (a few ticks)."""
    def work() -> None:
        for _ in range(5):
            rodload.estimate(shapes[0], ROD, model="dirac")

    assert ticks_while(work) > 100


@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="needs 2 cores")
def test_two_threads_take_about_the_time_of_one(shapes: List[np.ndarray]) -> None:
    """Wall time of two shapes on two Python threads ≤ 1.3 × that of one shape (best of 7).

    The same ratio of two Rust threads (`estimate_many`, rayon, no Python) is measured
    alongside: when other processes leave less than two free cores (it is then above 1.2),
    the Python threads must scale as well as the Rust ones instead (within 15 %)."""
    scenario = rodload.as_scenario(ROD)

    def one(p: np.ndarray) -> None:
        rodload.estimate(p, scenario, model="dirac")

    for p in shapes:  # warm up
        one(p)
    singles, threads, rust = [], [], []
    with ThreadPoolExecutor(2) as pool:
        for _ in range(7):
            t0 = time.perf_counter()
            one(shapes[0])
            t1 = time.perf_counter()
            one(shapes[1])
            t2 = time.perf_counter()
            list(pool.map(one, shapes))
            t3 = time.perf_counter()
            rodload.estimate_many(shapes, scenario, model="dirac")
            t4 = time.perf_counter()
            singles.append(max(t1 - t0, t2 - t1))
            threads.append(t3 - t2)
            rust.append(t4 - t3)
    ratio = min(threads) / min(singles)
    rust_ratio = min(rust) / min(singles)
    print(f"two Python threads / one: {ratio:.2f}; two Rust threads / one: {rust_ratio:.2f} "
          f"(one {min(singles) * 1e3:.0f} ms)")
    if rust_ratio <= 1.2:
        assert ratio <= 1.3, f"two threads took {ratio:.2f} x one: the GIL is not released?"
    else:
        assert ratio <= 1.15 * rust_ratio, f"Python threads {ratio:.2f} x one, Rust threads {rust_ratio:.2f} x"
