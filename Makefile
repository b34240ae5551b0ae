# rodload: the targets mirror CI (.ci/run) exactly.
CARGO ?= cargo
BIN := target/release/rodload
SCENARIOS := $(wildcard scenarios/*.toml) $(wildcard scenarios/paper/*.toml)

.PHONY: all build run test bench lint fmt clean paper-scenarios sweep regress baseline tune package track-study python-test

all: build

build:
	$(CARGO) build --release

# The main job on the bundled scenarios: solve each one (peg contact included) and write
# results/<name>/{shape.csv,truth.json,points.csv,points_truth.csv,shape.png}; then estimate
# the loads of the paper's cases and write results/paper/{table1.csv,table2.csv,summary.md}, and
# of the stress cases beyond the paper (scenarios/stress: 3-6 point loads, distributed loads, 3D,
# gravity, 30 points, 0.25 mm noise, large deflections) into results/stress/{loads.csv,summary.md},
# and of the paper's cases photographed (issue 25: render -> extract, scenarios/paper/photographed)
# into results/paper_photographed/.
run: build
	@for f in $(SCENARIOS); do \
		$(BIN) simulate $$f --out results/$$(basename $$f .toml) || exit 1; \
	done
	$(BIN) run scenarios/paper --out results/paper
	$(BIN) run scenarios/paper/photographed --out results/paper_photographed
	$(BIN) run scenarios/stress --out results/stress

# Release mode: the numerics are heavy; the suite takes 45 s once built (2 cores). --workspace:
# the library crates' own tests and doc-tests too (crates/*), and tests/architecture.rs.
test:
	$(CARGO) test --release --workspace

# Issue 27: the Python package (crates/rodload-py, docs/python.md) built into a fresh virtual
# environment (target/python-venv) from this checkout, then tests/python (pytest; against the
# CLI binary, hence `build`). Needs python3 >= 3.9 with pip and venv; maturin, numpy, pytest and
# mypy come from PyPI (maturin's build backend runs `maturin` from the PATH, hence the venv's bin/).
PYTHON ?= python3
PY_VENV := target/python-venv
python-test: build
	rm -rf $(PY_VENV)
	$(PYTHON) -m venv $(PY_VENV)
	$(PY_VENV)/bin/python -m pip install -q --disable-pip-version-check "maturin>=1.9,<2" numpy pytest mypy
	PATH="$(abspath $(PY_VENV))/bin:$$PATH" $(PY_VENV)/bin/python -m pip install -q --disable-pip-version-check --no-build-isolation .
	PATH="$(abspath $(PY_VENV))/bin:$$PATH" $(PY_VENV)/bin/python -m pytest -q tests/python

bench:
	$(CARGO) bench

lint:
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --workspace --release --all-targets -- -D warnings
	RUSTDOCFLAGS="-D warnings" $(CARGO) doc --workspace --no-deps

fmt:
	$(CARGO) fmt --all

clean:
	$(CARGO) clean

# The library crates as crates.io would receive them (together: each depends on rodload-rod by
# path until it is published; docs/library.md). Needs the crates.io index.
package:
	$(CARGO) package -p rodload-rod -p rodload-contact -p rodload-estimate -p rodload-camera --no-verify

# Regenerate scenarios/paper/ from the paper's tables (src/paper.rs) and verify each case.
paper-scenarios: build
	$(BIN) paper-scenarios --out scenarios/paper
	$(MAKE) photographed-scenarios

# Issue 25: the photographed versions of Tables I and II (scenarios/paper/photographed/): each
# case as generated above, observed through the paper's camera (a [camera] table: render ->
# extract instead of noise on points; a distractor on the board). Table II tests 1 and 4 bend
# out of the 1080p view and use the camera 0.60 m away.
.PHONY: photographed-scenarios
photographed-scenarios:
	mkdir -p scenarios/paper/photographed
	@for f in scenarios/paper/table*.toml; do \
		n=$$(basename $$f .toml); \
		case $$n in table2_test1|table2_test4) cam=paper_1080p_wide;; *) cam=paper_1080p;; esac; \
		{ echo "# Photographed version of ../$$n.toml (issue 25), made by \`make photographed-scenarios\`: do not"; \
		  echo "# edit by hand. The observation is a photograph by scenarios/cameras/$$cam.toml, extracted"; \
		  echo "# (render -> extract), instead of noise on points."; \
		  grep -v '^# ' $$f | sed -e 's/^description = "\(.*\)"$$/description = "\1, photographed"/'; \
		  echo; echo "[camera]"; echo "file = \"../../cameras/$$cam.toml\""; \
		  echo "blur_px = 0.7"; echo "noise_dn = 2.0"; echo "distractor = true"; echo "method = \"normal\""; \
		} > scenarios/paper/photographed/$$n.toml; \
	done
	@echo "wrote scenarios/paper/photographed/ ($$(ls scenarios/paper/photographed | wc -l) cases)"

# The default study (about 18,750 trials): the paper's cases x Fourier N = 1..40 x 10 seeds,
# the sequential tolerance, noise and Fourier roughness sweeps, and (issue 16) both estimators
# on rapier truth against peg friction and against the chain's segment count (275 rapier
# solves, 5 + 10 min on 2 cores, so about 18 min in all), and the camera study (issue 25, below:
# about 10 min more). Resumable: rerun after an interruption.
# Leaves rows.csv, summary.csv, choose_n.csv and plots/ (PNG, SVG) in results/sweep/*/.
sweep: build
	$(BIN) sweep --config scenarios/sweeps/order.toml --out results/sweep/order --plot
	$(BIN) sweep --config scenarios/sweeps/tolerance.toml --out results/sweep/tolerance --plot
	$(BIN) sweep --config scenarios/sweeps/noise.toml --out results/sweep/noise --plot
	$(BIN) sweep --config scenarios/sweeps/roughness.toml --out results/sweep/roughness --plot
	$(BIN) sweep --config scenarios/sweeps/order_sparse.toml --out results/sweep/order_sparse --plot
	$(BIN) sweep --config scenarios/sweeps/friction.toml --out results/sweep/friction --plot
	$(BIN) sweep --config scenarios/sweeps/segments.toml --out results/sweep/segments --plot
	$(MAKE) camera-study
	$(MAKE) track-study
	$(MAKE) tendon-study
	$(MAKE) at-discs-study

# Issue 25: the camera's error budget on the 24 photographed cases of Tables I and II
# (scenarios/paper/photographed), the default estimate: one camera term at a time (method,
# resolution, blur, sensor noise, JPEG, calibration error, two views) next to iid noise on
# points, then the camera next to model mismatch (rapier truth, friction 0.3). 864 + 288 trials
# (3-7 + 1-4 min on 2 shared cores). docs/camera.md, "The camera's error budget". Resumable.
.PHONY: camera-study
camera-study: build
	$(BIN) sweep --config scenarios/sweeps/camera.toml --out results/sweep/camera
	$(BIN) sweep --config scenarios/sweeps/camera_mismatch.toml --out results/sweep/camera_mismatch

# Issue 29: tracking, warm against cold, on the sequences of scenarios/tracking: every frame
# and every 2nd, 4th, 8th (1, 2, 4, 8 steps of the motion between frames), and the warm fit's
# iteration budget 5, 10, 20. Leaves results/tracking/study.csv (one row per run, from each
# run's track_summary.csv) and each run's track.csv, track.png.
TRACKING := sliding_peg second_contact out_of_plane jump
track-study: build
	@mkdir -p results/tracking; out=results/tracking/study.csv; rm -f $$out; \
	for s in $(TRACKING); do \
		$(BIN) simulate scenarios/tracking/$$s.toml --out results/tracking/$$s --no-plot || exit 1; \
		for every in 1 2 4 8; do for mode in cold warm5 warm10 warm20; do \
			case $$mode in cold) flags="--cold";; warm*) flags="--max-iterations $${mode#warm}";; esac; \
			d=results/tracking/$$s/every$$every-$$mode; \
			$(BIN) track --quiet --rod scenarios/tracking/$$s.toml --frames results/tracking/$$s/frames.csv \
				--truth results/tracking/$$s/frames_truth.csv --every $$every $$flags --out $$d || exit 1; \
			[ -f $$out ] || echo "scenario,every,mode,$$(head -1 $$d/track_summary.csv)" > $$out; \
			echo "$$s,$$every,$$mode,$$(tail -1 $$d/track_summary.csv)" >> $$out; \
		done; done; \
	done; column -s, -t < $$out | cut -c1-200

# How the default Fourier penalties were chosen: sparsity x roughness on scenarios/tuning/
# (disjoint from the paper's cases). Leaves results/sweep/tune/ (summary.csv, plots/).
tune: build
	$(BIN) sweep --config scenarios/sweeps/sparsity.toml --out results/sweep/tune --plot

# The accuracy gate: a small sweep compared with the committed baseline (exit 1 on a regression).
regress: regress-sweep
	$(BIN) regress --baseline results/baseline/summary.csv --current results/sweep/ci/summary.csv

# Re-baseline on purpose (after an intended change of accuracy); commit results/baseline/.
baseline: regress-sweep
	mkdir -p results/baseline
	cp results/sweep/ci/summary.csv results/baseline/summary.csv

.PHONY: regress-sweep
regress-sweep: build
	rm -rf results/sweep/ci
	$(BIN) sweep --config scenarios/sweeps/ci.toml --out results/sweep/ci

# Issue 28: the point-force estimate of the tendon robots of scenarios/tendon at 11 and 21
# points, 0.5-3 mm, the noise told or not, the clamp known or not, the tendons at 0.5, 1, 2 x
# their tension; 10 seeds (3,840 trials, about 5 min on 2 cores). docs/tendons.md. Resumable.
.PHONY: tendon-study
tendon-study: build
	$(BIN) sweep --config scenarios/sweeps/tendon.toml --out results/sweep/tendon

# Issue 28: what the `--at-discs` prior buys, and costs where it is false (the tendon robots at
# 11 points, 1 and 3 mm, with and without the prior: 720 trials), and its false-alarm rate on
# load-free shapes. docs/tendons.md, "Priors: loads at discs". Resumable.
.PHONY: at-discs-study
at-discs-study: build
	$(BIN) sweep --config scenarios/sweeps/at_discs.toml --out results/sweep/at_discs
	$(BIN) sweep --config scenarios/sweeps/at_discs_false_alarm.toml --out results/sweep/at_discs_false_alarm

# Issue 24: the sliding Dirac procedure (tolerance rule and F-test) against the errors real
# sensors make (smooth error, outliers, a missing tip, an uneven density, a scale error) on
# the paper's cases, 3 seeds (1,248 trials, about 18 min on 2 cores). Not in CI. Resumable.
.PHONY: robustness
robustness: build
	$(BIN) sweep --config scenarios/sweeps/robustness.toml --out results/sweep/robustness --plot
