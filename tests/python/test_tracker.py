"""rodload.Tracker against `rodload track` on the same frames (issue 27 on issue 29's tracker):
each frame's to_dict() is the CLI's JSON line, every number the same double (`elapsed_s`
aside); warm frames after the first; a bad frame raises and leaves the tracker as it was."""

from __future__ import annotations

import json
import pathlib
import threading
from typing import Any, Dict, List, Tuple

import numpy as np
import pytest

import rodload
from conftest import ROOT, cli_flags, run_cli, strip_elapsed, ticks_while

SCENARIO = ROOT / "scenarios" / "tracking" / "sliding_peg.toml"

Frames = List[Tuple[int, np.ndarray]]


@pytest.fixture(scope="module")
def sequence(cli: pathlib.Path, tmp_path_factory: pytest.TempPathFactory) -> Tuple[pathlib.Path, Frames]:
    """`rodload simulate` of the sliding peg (30 frames): frames.csv and its frames, read
    back as the same doubles (Rust writes the shortest round-trip form)."""
    out = tmp_path_factory.mktemp("sliding_peg")
    r = run_cli(cli, ["simulate", str(SCENARIO), "--out", str(out), "--no-plot"])
    assert r.returncode == 0, r.stderr
    csv = out / "frames.csv"
    rows = np.loadtxt(csv, delimiter=",", skiprows=1)
    frames = [(int(k), rows[rows[:, 0] == k, 1:4].copy()) for k in np.unique(rows[:, 0])]
    assert len(frames) == 30 and all(p.shape == (98, 3) for _, p in frames)
    return csv, frames


def cli_track(cli: pathlib.Path, csv: pathlib.Path, *flags: str) -> List[Dict[str, Any]]:
    r = run_cli(cli, ["track", "--quiet", "--rod", str(SCENARIO), "--frames", str(csv), *flags])
    assert r.returncode == 0, r.stderr
    return [json.loads(line) for line in r.stdout.splitlines()]


CASES: List[Dict[str, Any]] = [
    {},
    {"every": 4, "model": "fourier"},
    {"every": 8, "model": "auto"},
    {"every": 4, "cold": True},
    {"every": 2, "max_iterations": 5, "alpha": 0.05},
    {"every": 8, "terms": 1, "known_base": True},
    {"every": 2, "smooth_motion": "constant-velocity", "smooth_location_m": 5e-5, "smooth_force_n": 2e-3},
    {"every": 3, "smooth_location_m": 1e-3},
]


@pytest.mark.parametrize("spec", CASES, ids=lambda s: "-".join(f"{k}={v}" for k, v in s.items()) or "defaults")
def test_tracked_frames_equal_the_cli_lines(
    spec: Dict[str, Any], cli: pathlib.Path, sequence: Tuple[pathlib.Path, Frames]
) -> None:
    csv, frames = sequence
    kw = dict(spec)
    every = kw.pop("every", 1)
    expected = cli_track(cli, csv, *cli_flags(spec))
    tracker = rodload.Tracker(SCENARIO, **kw)
    got = [tracker.update(p, frame=k) for k, p in frames if k % every == 0]
    assert len(got) == len(expected) == len(frames) // every + (len(frames) % every > 0)
    for f, line in zip(got, expected):
        d = f.to_dict()
        assert strip_elapsed(d) == strip_elapsed(line), f"frame {line['frame']}"
        assert d["elapsed_s"] > 0 and f.elapsed_s == d["elapsed_s"] and f.library_s >= f.elapsed_s
        assert f.frame == line["frame"] and f.start == line["start"] and f.iterations == line["iterations"]
        np.testing.assert_array_equal(f.s_m, [x["s_m"] for x in line["loads"]])
        np.testing.assert_array_equal(f.force_n, np.array([x["force_n"] for x in line["loads"]]).reshape(-1, 3))
        np.testing.assert_array_equal(f.magnitude_n, [x["magnitude_n"] for x in line["loads"]])
        sd = [np.nan if x["magnitude_sd_n"] is None else x["magnitude_sd_n"] for x in line["loads"]]
        np.testing.assert_array_equal(f.magnitude_sd_n, sd)
        np.testing.assert_array_equal(f.base_force_n, line["base"]["force_n"])
        np.testing.assert_array_equal(f.base_rotation, line["base"]["rotation"])
    starts = [f.start for f in got]
    if kw.get("cold"):
        assert set(starts) == {"cold_requested"}
    else:
        assert starts[0] == "cold_first"


def test_warm_after_the_first_frame(sequence: Tuple[pathlib.Path, Frames]) -> None:
    _, frames = sequence
    tracker = rodload.Tracker(SCENARIO)
    got = [tracker.update(p) for _, p in frames]
    assert [f.frame for f in got] == list(range(30))
    assert got[0].start == "cold_first" and got[0].cold_reason == "first" and not got[0].warm
    assert got[1].warm and got[1].cold_reason is None
    # docs/tracking.md: 29 of the 30 frames warm, the count right on every one.
    assert sum(f.warm for f in got) >= 27
    assert all(f.terms == 1 and f.converged for f in got)
    # The peg slides 1 mm a frame from 123 mm (Table I test 5's 2.32 N).
    s = np.array([f.s_m[0] for f in got])
    assert 0.5e-3 < np.median(np.diff(s)) < 1.5e-3
    # It presses less as it slides out (2.32 N at frame 0, 1.3 N at frame 29).
    m = np.array([f.magnitude_n[0] for f in got])
    assert abs(m[0] - 2.32) < 3 * got[0].magnitude_sd_n[0] and 1.1 < m[-1] < 1.5
    assert np.all(np.isfinite([f.s_sd_m[0] for f in got])) and np.all(np.isfinite([f.magnitude_sd_n[0] for f in got]))
    assert "TrackedFrame(frame=29, start=" in repr(got[-1])
    assert got[-1]["model"] == "dirac" and "adequacy" in got[-1].keys()
    assert json.loads(got[-1].to_json()) == got[-1].to_dict()


def test_a_bad_frame_raises_and_leaves_the_tracker_as_it_was(sequence: Tuple[pathlib.Path, Frames]) -> None:
    _, frames = sequence
    reference = rodload.Tracker(SCENARIO)
    expected = [reference.update(p, frame=k).to_dict() for k, p in frames[:6]]
    tracker = rodload.Tracker(SCENARIO)
    for k, p in frames[:3]:
        tracker.update(p, frame=k)
    bad = frames[3][1].copy()
    bad[7, 2] = np.nan
    with pytest.raises(rodload.InputError, match=r"^frame 3: points: row 8 is not finite \(NaN or infinity\)$"):
        tracker.update(bad, frame=3)
    with pytest.raises(rodload.InputError, match=r"expected \(N, 3\)"):
        tracker.update(bad[:, :2])
    with pytest.raises(rodload.InputError, match="points"):
        tracker.update(bad[:3])
    with pytest.raises(rodload.InputError, match="tip"):
        tracker.update(frames[3][1][::-1], frame=3)
    # The refused frames changed nothing: the next ones are warm, and the same doubles as
    # those of a tracker that never saw them.
    for (k, p), e in zip(frames[3:6], expected[3:]):
        f = tracker.update(p, frame=k)
        assert f.warm
        assert strip_elapsed(f.to_dict()) == strip_elapsed(e)


def test_frame_numbers_count_every_call(sequence: Tuple[pathlib.Path, Frames]) -> None:
    _, frames = sequence
    tracker = rodload.Tracker(SCENARIO)
    assert tracker.update(frames[0][1]).frame == 0
    bad = frames[1][1].copy()
    bad[0, 0] = np.inf
    with pytest.raises(rodload.InputError, match="^frame 1: "):
        tracker.update(bad)
    f = tracker.update(frames[2][1])
    assert f.frame == 2 and f.warm
    assert tracker.update(frames[3][1], frame=10).frame == 10
    assert tracker.update(frames[4][1]).frame == 11


def test_reset_starts_cold(sequence: Tuple[pathlib.Path, Frames]) -> None:
    _, frames = sequence
    tracker = rodload.Tracker(SCENARIO)
    tracker.update(frames[0][1])
    assert tracker.update(frames[1][1]).warm
    tracker.reset()
    f = tracker.update(frames[2][1])
    assert f.start == "cold_first" and f.frame == 2
    assert tracker.update(frames[3][1]).warm


def test_a_dict_rod_is_the_file(sequence: Tuple[pathlib.Path, Frames]) -> None:
    _, frames = sequence
    rod = {"length_m": 0.2, "diameter_m": 1.4e-3, "youngs_modulus_pa": 207e9, "shear_modulus_pa": 79e9,
           "density_kg_m3": 7850}
    a, b = rodload.Tracker(rod), rodload.Tracker(rodload.as_scenario(SCENARIO))
    for _, p in frames[:3]:
        assert strip_elapsed(a.update(p).to_dict()) == strip_elapsed(b.update(p).to_dict())


def cli_message(cli: pathlib.Path, csv: pathlib.Path, *flags: str) -> str:
    r = run_cli(cli, ["track", "--quiet", "--rod", str(SCENARIO), "--frames", str(csv), *flags])
    assert r.returncode != 0
    msg = r.stderr.strip().splitlines()[-1]
    assert msg.startswith("error: ")
    return msg[len("error: "):]


@pytest.mark.parametrize(
    "kw",
    [
        {"alpha": 0.7},
        {"max_iterations": 0},
        {"model": "auto", "terms": 2},
        {"max_terms": 0},
        {"steps": 3},
        {"smooth_location_m": -0.001},
        {"smooth_force_n": float("nan")},
    ],
    ids=lambda kw: ",".join(kw),
)
def test_bad_options_raise_the_cli_message(
    kw: Dict[str, Any], cli: pathlib.Path, sequence: Tuple[pathlib.Path, Frames]
) -> None:
    csv, _ = sequence
    with pytest.raises(rodload.InputError) as e:
        rodload.Tracker(SCENARIO, **kw)
    assert str(e.value) == cli_message(cli, csv, *cli_flags(kw))


def test_bad_option_types() -> None:
    with pytest.raises(rodload.InputError, match="invalid model"):
        rodload.Tracker(SCENARIO, model="spline")
    with pytest.raises(rodload.InputError, match="invalid max_iterations"):
        rodload.Tracker(SCENARIO, max_iterations=-1)
    with pytest.raises(rodload.InputError, match="invalid terms"):
        rodload.Tracker(SCENARIO, terms="many")
    with pytest.raises(rodload.InputError, match="length_m"):
        rodload.Tracker({"diameter_m": 1e-3})
    with pytest.raises(rodload.InputError, match="invalid smooth_motion"):
        rodload.Tracker(SCENARIO, smooth_motion="kalman")


def test_simulated_frames_are_the_cli_frames(cli: pathlib.Path, sequence: Tuple[pathlib.Path, Frames]) -> None:
    """`simulate(scenario, frame=k)` and `simulate_frames` give frames.csv's points exactly,
    and frames_truth.csv's contact."""
    csv, frames = sequence
    truth = np.loadtxt(csv.parent / "frames_truth.csv", delimiter=",", skiprows=1)
    sim = rodload.simulate_frames(SCENARIO)
    assert len(sim) == len(frames) == rodload.as_scenario(SCENARIO).frames == 30
    for k in (0, 13, 29):
        np.testing.assert_array_equal(sim[k].points_m, frames[k][1])
        np.testing.assert_array_equal(rodload.simulate(SCENARIO, frame=k).points_m, frames[k][1])
        row = truth[truth[:, 0] == k][0]
        np.testing.assert_allclose(sim[k].contact_s_m, [row[2]], rtol=1e-12)
        np.testing.assert_allclose(sim[k].contact_force_n, [row[3:6]], rtol=1e-12)
    with pytest.raises(rodload.InputError, match="frames 0..=29"):
        rodload.simulate(SCENARIO, frame=30)
    with pytest.raises(rodload.InputError, match="no \\[motion\\]"):
        rodload.simulate_frames(ROOT / "scenarios" / "paper" / "table1_test10.toml")


def test_measured_arc_lengths_equal_the_cli_s_m_column(
    cli: pathlib.Path, sequence: Tuple[pathlib.Path, Frames], tmp_path: pathlib.Path
) -> None:
    """`update(points, s_m=...)` is `rodload track` on a frames.csv with the `s_m` column: the
    sliding peg's first 6 frames without their first 30 mm, at nominal arc lengths."""
    _, frames = sequence
    s_all = np.linspace(0.0, 0.2, len(frames[0][1]))
    keep = s_all >= 0.03
    csv = tmp_path / "frames.csv"
    with open(csv, "w") as f:
        f.write("frame,x_m,y_m,z_m,s_m\n")
        for k, p in frames[:6]:
            for q, a in zip(p[keep], s_all[keep]):
                f.write(",".join([str(k)] + [repr(float(v)) for v in (*q, a)]) + "\n")
    expected = cli_track(cli, csv)
    tracker = rodload.Tracker(SCENARIO)
    got = [tracker.update(p[keep], frame=k, s_m=s_all[keep]) for k, p in frames[:6]]
    assert [strip_elapsed(f.to_dict()) for f in got] == [strip_elapsed(line) for line in expected]
    with pytest.raises(rodload.InputError, match="s_m"):
        tracker.update(frames[6][1][keep], s_m=s_all[keep][::-1])


def test_smoothed_loads(sequence: Tuple[pathlib.Path, Frames]) -> None:
    """With smoothing every frame carries its smoothed load (one, as its own); without, None."""
    _, frames = sequence
    smooth = rodload.Tracker(SCENARIO, smooth_motion="constant-velocity", smooth_location_m=5e-5, smooth_force_n=2e-3)
    plain = rodload.Tracker(SCENARIO)
    for _, p in frames[:4]:
        f, g = smooth.update(p), plain.update(p)
        assert g.smoothed is None
        assert f.smoothed is not None and len(f.smoothed) == len(f.loads) == 1
        assert abs(f.smoothed[0]["s_m"] - f.s_m[0]) < 3 * f.s_sd_m[0]
        assert f.smoothed[0]["s_sd_m"] <= f.s_sd_m[0] * (1 + 1e-9)


def test_python_runs_during_an_update(sequence: Tuple[pathlib.Path, Frames]) -> None:
    """The GIL is released: the main thread runs Python while another thread updates."""
    _, frames = sequence
    tracker = rodload.Tracker(SCENARIO, cold=True)
    def work() -> None:
        for _, p in frames[:3]:
            tracker.update(p)

    assert ticks_while(work) > 100


def test_two_threads_on_one_tracker_take_turns(sequence: Tuple[pathlib.Path, Frames]) -> None:
    """Updates of one tracker from two threads are serialised (no error, every frame done)."""
    _, frames = sequence
    tracker = rodload.Tracker(SCENARIO)
    out: List[rodload.TrackedFrame] = []

    def work(part: Frames) -> None:
        for k, p in part:
            out.append(tracker.update(p, frame=k))

    threads = [threading.Thread(target=work, args=(frames[i:8:2],)) for i in (0, 1)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(f.frame for f in out) == list(range(8))
    assert all(f.converged for f in out)
