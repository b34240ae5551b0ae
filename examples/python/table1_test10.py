"""The paper's Table I test 10 from Python: simulate the wire pressed by a peg (4.96 N at
68 mm), estimate the load from the noisy points, and plot the shape and the loads.

    python examples/python/table1_test10.py [--out table1_test10.png]

The plot needs matplotlib (`pip install matplotlib`); without it the script prints only.
"""

from __future__ import annotations

import argparse
import pathlib

import numpy as np

import rodload

SCENARIO = pathlib.Path(__file__).resolve().parents[2] / "scenarios" / "paper" / "table1_test10.toml"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", type=pathlib.Path, default=SCENARIO)
    ap.add_argument("--out", type=pathlib.Path, default=pathlib.Path("table1_test10.png"))
    args = ap.parse_args()

    truth = rodload.simulate(args.scenario)  # the true shape, contacts and noisy points
    est = rodload.estimate(truth.points_m, args.scenario, model="auto")  # only the points are used

    for c in truth.contacts:
        print(f"true:      {c['magnitude_n']:.3f} N at s = {c['s_m'] * 1e3:.1f} mm (peg {c['peg']})")
    for s, m, sd in zip(est.s_m, est.magnitude_n, est.magnitude_sd_n):
        print(f"estimate:  {m:.3f} ± {sd:.3f} N at s = {s * 1e3:.1f} mm ({est.model}, {est.terms} terms)")
    print(f"RMS {est.rms_m * 1e3:.4f} mm against a noise of {est.noise_rms_m * 1e3:.4f} mm; converged: {est.converged}")
    print(f"base force |n(0)|: true {np.linalg.norm(truth.base_force_n):.3f} N, "
          f"estimated {np.linalg.norm(est.base.force_n):.3f} N")

    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed: no plot (pip install matplotlib)")
        return
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.5))
    ax1.plot(truth.position_m[:, 2] * 1e3, truth.position_m[:, 0] * 1e3, "k-", label="true shape")
    ax1.plot(truth.points_m[:, 2] * 1e3, truth.points_m[:, 0] * 1e3, ".", ms=3, label="observed points")
    ax1.set_xlabel("z [mm]")
    ax1.set_ylabel("x [mm]")
    ax1.set_aspect("equal")
    ax1.legend()
    ax2.stem(truth.contact_s_m * 1e3, np.linalg.norm(truth.contact_force_n, axis=1), linefmt="k-",
             markerfmt="ko", basefmt=" ", label="true")
    ax2.errorbar(est.s_m * 1e3, est.magnitude_n, yerr=est.magnitude_sd_n, fmt="rs", capsize=4,
                 label=f"estimate ({est.model}, ±1σ)")
    ax2.set_xlim(0, truth.s_m[-1] * 1e3)
    ax2.set_xlabel("arc length s [mm]")
    ax2.set_ylabel("|F| [N]")
    ax2.legend()
    fig.suptitle("Table I test 10: 4.96 N at 68 mm on the 0.3 m wire")
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
