"""The cost of a call from Python against the same estimate through the Rust library, in
one run (issue 27's target: at most 0.2 ms more).

    python benches/python_overhead.py [--repeats 30]

On the points of the paper's Table I test 10, per model:
- `overhead`: the time of `rodload.estimate(...)` minus the time the library spent inside
  that same call (`Estimate.library_s`: `rodload::api` from the options check to the JSON
  text, timed in Rust): what Python, the conversions and the wrapper add. Its median.
- `+ parse`: the same with the first attribute read (which parses the lean JSON, without the
  fitted profile and the Fourier distribution).
- `free`: dropping the estimate after that read (timed apart: it is not the call's cost).
- `library` and `Python`: medians of the library alone (`rodload::api::estimate` in a Rust
  loop, no Python) and of the Python call, interleaved; their ratio. On a machine shared
  with other jobs these differ by the noise of the solve itself, hence `overhead` above.

Then `rodload.Tracker.update` on a load sliding 0.5 mm a frame (the warm frames): the call's
time minus `TrackedFrame.library_s` (the Rust side: the lock, the update, the JSON line), and
minus `elapsed_s` (the Rust tracker's update alone, as `rodload track` times it).
"""

from __future__ import annotations

import argparse
import pathlib
import statistics
import time
from typing import Any, Dict, List, Tuple

import rodload
from rodload import _native

ROOT = pathlib.Path(__file__).resolve().parents[1]
ROD = ROOT / "scenarios" / "paper" / "table1_test10.toml"


def median_ms(xs: List[float]) -> float:
    return 1e3 * statistics.median(xs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=30)
    args = ap.parse_args()
    points = rodload.simulate(ROD).points_m
    scenario = rodload.as_scenario(ROD)
    print(
        f"{'case':28} {'overhead':>9} {'+ parse':>9} {'free':>7} {'library':>9} {'Python':>9} {'ratio':>6}"
        f"   [ms, medians of {args.repeats}]"
    )
    worst = 0.0
    cases: List[Tuple[str, Dict[str, Any]]] = [
        ("dirac, 1 force", {"model": "dirac", "terms": 1}),
        ("dirac, sequential (F-test)", {"model": "dirac"}),
        ("fourier N = 5", {"model": "fourier", "terms": 5}),
        ("auto (both, BIC)", {"model": "auto"}),
    ]
    for label, kw in cases:
        terms = kw.get("terms")
        options = _native.Options(model=str(kw["model"]), terms=None if terms is None else int(terms))
        lib: List[float] = []
        py: List[float] = []
        over: List[float] = []
        first: List[float] = []
        free: List[float] = []
        for _ in range(args.repeats):
            lib.append(_native.bench_library(points, scenario, options, 1)[0][0])
            t0 = time.perf_counter()
            est = rodload.estimate(points, scenario, **kw)
            t1 = time.perf_counter()
            est.s_m
            t2 = time.perf_counter()
            library_s = est.library_s
            del est  # freed here, timed on its own
            t3 = time.perf_counter()
            py.append(t1 - t0)
            over.append((t1 - t0) - library_s)
            first.append((t2 - t0) - library_s)
            free.append(t3 - t2)
        worst = max(worst, median_ms(over))
        print(
            f"{label:28} {median_ms(over):+9.3f} {median_ms(first):+9.3f} {median_ms(free):+7.3f} {median_ms(lib):9.3f} "
            f"{median_ms(py):9.3f} {median_ms(py) / median_ms(lib):6.3f}"
        )
    print(f"largest overhead {worst:+.3f} ms per call (target: <= 0.2 ms)")
    track(args.repeats)
    few = points[:3]
    t: List[float] = []
    for _ in range(200):
        t0 = time.perf_counter()
        try:
            rodload.estimate(few, scenario)
        except rodload.InputError:
            pass
        t.append(time.perf_counter() - t0)
    print(f"a call refused at once (conversion, checks, exception): {median_ms(t):.3f} ms")
    t = []
    for _ in range(50):
        t0 = time.perf_counter()
        rodload.as_scenario(ROD)
        t.append(time.perf_counter() - t0)
    print(f"parsing the rod file (a path given instead of a rodload.Scenario): {median_ms(t):.3f} ms per call")


def track(repeats: int) -> None:
    """The overhead of `Tracker.update` on warm frames (`repeats` + 1 frames)."""
    rod = rodload.as_scenario(ROD)
    frames = [
        rodload.simulate({"rod": {"length_m": rod.length_m, "diameter_m": 1.4e-3, "youngs_modulus_pa": 207e9,
                                  "shear_modulus_pa": 79e9},
                          "point_load": [{"s_m": 0.1 + 5e-4 * k, "force_n": [1.0, 0, 0]}]}).points_m
        for k in range(repeats + 1)
    ]
    tracker = rodload.Tracker(ROD)
    over: List[float] = []
    first: List[float] = []
    rust: List[float] = []
    update: List[float] = []
    for points in frames:
        t0 = time.perf_counter()
        f = tracker.update(points)
        t1 = time.perf_counter()
        f.s_m
        t2 = time.perf_counter()
        if f.warm:
            over.append((t1 - t0) - f.library_s)
            first.append((t2 - t0) - f.library_s)
            rust.append((t1 - t0) - f.elapsed_s)
            update.append(f.elapsed_s)
    print(
        f"Tracker.update, {len(over)} warm frames of {len(frames)}: overhead {median_ms(over):+.3f} ms "
        f"(+ parse {median_ms(first):+.3f}; against the Rust update alone {median_ms(rust):+.3f}), "
        f"update {median_ms(update):.3f} ms"
    )


if __name__ == "__main__":
    main()
