//! The tracker (`rodload_estimate::Tracker`, issue 29) against independent references: cold
//! estimates of the same frames (warm must agree with them), and the true loads of sequences
//! made by an independent forward solve (a point force that slides, jumps, appears, fades).

use nalgebra::Vector3;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use rodload_estimate::rod::{BasePose, Frame, LoadSet, PointLoad, Rod, ShootingOptions, TipWrench, shooting};
use rodload_estimate::{ColdReason, Estimator, FourierOrder, FourierPenalty, Model, TrackOptions, Tracker};

const L: f64 = 0.2;
const NOISE_M: f64 = 5e-5;
const POINTS: usize = 100;

/// The points of the 0.2 m spring-steel wire under point forces `(s_m, F_x)` (global x),
/// `POINTS` + 1 of them with seeded iid noise of `NOISE_M`.
fn frame(loads: &[(f64, f64)], seed: u64) -> Vec<Vector3<f64>> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let noise = Normal::new(0.0, NOISE_M).expect("normal");
    clean(loads).iter().map(|p| p + Vector3::from_fn(|_, _| noise.sample(&mut rng))).collect()
}

/// [`frame`] with issue 24's smooth error instead: 0.03 mm RMS per coordinate, AR(1) along
/// the points with a correlation of 4 spacings, plus 0.01 mm iid.
fn smooth_frame(loads: &[(f64, f64)], seed: u64) -> Vec<Vector3<f64>> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let unit = Normal::new(0.0, 1.0).expect("normal");
    let rho = (-0.25f64).exp();
    let mut e = Vector3::from_fn(|_, _| 3e-5 * unit.sample(&mut rng));
    clean(loads)
        .iter()
        .map(|p| {
            let iid = Vector3::from_fn(|_, _| 1e-5 * unit.sample(&mut rng));
            let q = p + e + iid;
            e = e * rho + Vector3::from_fn(|_, _| 3e-5 * (1.0 - rho * rho).sqrt() * unit.sample(&mut rng));
            q
        })
        .collect()
}

/// The noise-free points of [`frame`].
fn clean(loads: &[(f64, f64)]) -> Vec<Vector3<f64>> {
    let rod = Rod::spring_steel_wire(L);
    let pushes = loads
        .iter()
        .map(|&(s_m, fx)| PointLoad {
            s_m,
            force_n: Vector3::new(fx, 0.0, 0.0),
            moment_nm: Vector3::zeros(),
            frame: Frame::Global,
        })
        .collect();
    let set = LoadSet::new(L, pushes, vec![], TipWrench::default()).expect("loads");
    let opts = ShootingOptions::new(&rod);
    let base = BasePose::default();
    let y0 = rodload_estimate::rod::solve_cantilever(&rod, &base, &set, &opts).expect("solves").initial_state(&base);
    let s: Vec<f64> = (0..=POINTS).map(|i| L * i as f64 / POINTS as f64).collect();
    shooting::sample(&rod, &set, opts.method, &y0, &s).expect("samples").iter().map(|x| x.p_m).collect()
}

fn tracker(model: Model, cold: bool) -> Tracker {
    Tracker::new(Estimator::new(Rod::spring_steel_wire(L)), model, TrackOptions { cold, ..TrackOptions::default() })
        .expect("tracker")
}

#[test]
fn warm_equals_cold_on_a_sliding_load() {
    let mut warm = tracker(Model::dirac(), false);
    let mut cold = tracker(Model::dirac(), true);
    let mut warm_frames = 0;
    for f in 0..8u64 {
        let s = 0.12 + 0.001 * f as f64;
        let points = frame(&[(s, 1.0)], 100 + f);
        let w = warm.update(&points).expect("warm");
        let c = cold.update(&points).expect("cold");
        assert_eq!(c.cold, Some(ColdReason::Requested));
        warm_frames += usize::from(w.cold.is_none());
        assert_eq!(w.estimate.loads.len(), c.estimate.loads.len(), "frame {f}");
        for (a, b) in w.estimate.loads.iter().zip(&c.estimate.loads) {
            let sd = b.s_sd_m.expect("σ");
            assert!((a.s_m - b.s_m).abs() < 0.1 * sd + 1e-6, "frame {f}: {a:?} against {b:?}");
        }
    }
    assert!(warm_frames >= 6, "{warm_frames} warm frames of 8");
}

#[test]
fn a_jump_is_followed_and_a_frame_the_warm_model_cannot_explain_falls_back() {
    let mut t = tracker(Model::dirac(), false);
    for f in 0..4u64 {
        let e = t.update(&frame(&[(0.12, 1.0)], 200 + f)).expect("frame");
        assert_eq!(e.cold.is_some(), f == 0, "frame {f}: {:?}", e.cold);
    }
    // The load jumps 60 mm: warm or cold, the frame finds it.
    let e = t.update(&frame(&[(0.06, 1.0)], 210)).expect("jump");
    let load = &e.estimate.loads[0];
    assert_eq!(e.estimate.loads.len(), 1);
    assert!((load.s_m - 0.06).abs() < 4.0 * load.s_sd_m.expect("σ") + 1e-3, "{load:?}");
    // Then two opposing loads: one force cannot explain them, and the cold fallback finds both.
    let e = t.update(&frame(&[(0.08, 1.5), (0.16, -1.5)], 211)).expect("two loads");
    assert!(e.cold.is_some_and(|r| r != ColdReason::First), "stayed warm: {e:?}");
    assert_eq!(e.estimate.loads.len(), 2, "{:?}", e.estimate.loads);
    for (l, s) in e.estimate.loads.iter().zip([0.08, 0.16]) {
        assert!((l.s_m - s).abs() < 4.0 * l.s_sd_m.expect("σ") + 1e-3, "{l:?}");
    }
}

/// The frames at which warm and cold first report `n` loads.
fn first_with(
    sequence: &[Vec<(f64, f64)>],
    seed: u64,
    n: impl Fn(usize) -> bool,
) -> (Option<usize>, Option<usize>, usize) {
    let (mut warm, mut cold) = (tracker(Model::dirac(), false), tracker(Model::dirac(), true));
    let (mut w_at, mut c_at, mut warm_frames) = (None, None, 0);
    for (f, loads) in sequence.iter().enumerate() {
        let points = frame(loads, seed + f as u64);
        let w = warm.update(&points).expect("warm");
        let c = cold.update(&points).expect("cold");
        warm_frames += usize::from(w.cold.is_none());
        if w_at.is_none() && n(w.estimate.loads.len()) {
            w_at = Some(f);
        }
        if c_at.is_none() && n(c.estimate.loads.len()) {
            c_at = Some(f);
        }
    }
    (w_at, c_at, warm_frames)
}

#[test]
fn a_contact_that_appears_or_vanishes_is_followed_within_three_frames() {
    // A second load grows from nothing at 70 mm over 14 frames (0.1 N a frame) while the
    // first stays; then the same backwards.
    let grow: Vec<Vec<(f64, f64)>> = (0..14)
        .map(|f| if f < 2 { vec![(0.15, 1.0)] } else { vec![(0.07, -0.1 * (f - 1) as f64), (0.15, 1.0)] })
        .collect();
    let (w, c, warm_frames) = first_with(&grow, 300, |n| n == 2);
    let (w, c) = (w.expect("warm never found the second load"), c.expect("cold never found it"));
    assert!(w <= c + 3, "warm found it at frame {w}, cold at {c}");
    assert!(warm_frames >= 7, "{warm_frames} warm frames of 14");
    let fade: Vec<Vec<(f64, f64)>> = grow.iter().rev().cloned().collect();
    let (w, c, _) = first_with(&fade, 400, |n| n == 1);
    let (w, c) = (w.expect("warm never dropped the load"), c.expect("cold never dropped it"));
    assert!(w <= c + 3, "warm dropped it at frame {w}, cold at {c}");
}

#[test]
fn fourier_warm_equals_cold_at_a_fixed_order_and_finds_the_load_at_the_chosen_one() {
    let fixed = Model::Fourier(FourierOrder::Fixed(21), FourierPenalty::DEFAULT);
    let (mut warm, mut cold, mut chosen) =
        (tracker(fixed, false), tracker(fixed, true), tracker(Model::fourier(), false));
    let mut warm_frames = 0;
    let biggest = |e: &rodload_estimate::Estimate| {
        *e.loads.iter().max_by(|a, b| a.magnitude_n.total_cmp(&b.magnitude_n)).expect("a lobe")
    };
    for f in 0..5u64 {
        let points = frame(&[(0.12, 1.0)], 500 + f);
        let w = warm.update(&points).expect("warm");
        let c = cold.update(&points).expect("cold");
        warm_frames += usize::from(w.cold.is_none());
        // The sparse series splits a lobe differently from another start (its penalty is not
        // convex): the resultant n(0) = ∫ f ds and the fit agree within the noise's 1 σ.
        let (a, b) = (&w.estimate, &c.estimate);
        let sd = b.base_force_sd_n.expect("σ of n(0)");
        let dn = (a.base_wrench.force_n - b.base_wrench.force_n).norm();
        assert!(dn < sd, "frame {f}: n(0) {:?} against {:?} (σ {sd})", a.base_wrench, b.base_wrench);
        assert!((a.rms_m - b.rms_m).abs() < 0.02 * b.rms_m, "frame {f}: RMS {} against {}", a.rms_m, b.rms_m);
        // The order chosen by BIC at the first frame, warm after it: the truth within 4 σ.
        let e = chosen.update(&points).expect("chosen");
        let a = biggest(&e.estimate);
        assert!((a.magnitude_n - 1.0).abs() < 4.0 * a.magnitude_sd_n.expect("σ") + 0.02, "frame {f}: {a:?}");
        assert!((a.s_m - 0.12).abs() < 5e-3, "frame {f}: {a:?}");
    }
    assert_eq!(warm_frames, 4, "every frame after the first is warm");
}

#[test]
fn a_bad_frame_is_refused_and_the_tracker_goes_on() {
    let mut t = tracker(Model::dirac(), false);
    t.update(&frame(&[(0.12, 1.0)], 600)).expect("first");
    let mut nan = frame(&[(0.12, 1.0)], 601);
    nan[40].x = f64::NAN;
    assert!(t.update(&nan).is_err());
    assert!(t.update(&frame(&[(0.12, 1.0)], 602)[..6]).is_err(), "six points are too few");
    let e = t.update(&frame(&[(0.121, 1.0)], 603)).expect("next");
    assert_eq!((e.frame, e.cold), (2, None), "the refused frames left the tracker as it was");
}

/// Under issue 24's smooth error (the residuals are correlated, so a warm fit is judged
/// against the cold reference by the F test rather than by the adequacy test): a sliding 1 N
/// load is followed with the cold estimate's loads on every frame (within 0.1 σ), the truth
/// within 4 σ of them (σ honest under the correlation: the sandwich), and most frames warm.
#[test]
fn a_sliding_load_under_smooth_error_is_followed() {
    let mut warm = tracker(Model::dirac(), false);
    let mut cold = tracker(Model::dirac(), true);
    let mut warm_frames = 0;
    for f in 0..6u64 {
        let s = 0.12 + 0.001 * f as f64;
        let points = smooth_frame(&[(s, 1.0)], 500 + f);
        let w = warm.update(&points).expect("warm");
        let c = cold.update(&points).expect("cold");
        warm_frames += usize::from(w.cold.is_none());
        assert_eq!(w.estimate.loads.len(), 1, "frame {f}: {:?}", w.estimate.loads);
        assert_eq!(c.estimate.loads.len(), 1, "frame {f}: {:?}", c.estimate.loads);
        let (a, b) = (&w.estimate.loads[0], &c.estimate.loads[0]);
        let (s_sd, m_sd) = (b.s_sd_m.expect("σ"), b.magnitude_sd_n.expect("σ"));
        assert!((a.s_m - b.s_m).abs() < 0.1 * s_sd + 1e-6, "frame {f}: {a:?} against {b:?}");
        assert!((a.force_n.norm() - b.force_n.norm()).abs() < 0.1 * m_sd, "frame {f}: {a:?} against {b:?}");
        assert!((a.s_m - s).abs() <= 4.0 * s_sd, "frame {f}: at {} ± {s_sd} m, true {s} m", a.s_m);
        assert!((a.force_n.norm() - 1.0).abs() <= 4.0 * m_sd, "frame {f}: {} ± {m_sd} N", a.force_n.norm());
    }
    assert!(warm_frames >= 4, "{warm_frames} warm frames of 6");
}
