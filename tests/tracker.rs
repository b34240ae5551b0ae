//! The tracker (`rodload_estimate::Tracker`, issue 29) against independent references: cold
//! estimates of the same frames (warm must agree with them), and the true loads of sequences
//! made by an independent forward solve (a point force that slides, jumps, appears, fades).

use nalgebra::Vector3;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use rodload_estimate::rod::{BasePose, Frame, LoadSet, PointLoad, Rod, ShootingOptions, TipWrench, shooting};
use rodload_estimate::{
    ColdReason, Estimator, FourierOrder, FourierPenalty, Model, Motion, Smoothing, TrackOptions, Tracker,
};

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
    tracker_with(model, TrackOptions { cold, ..TrackOptions::default() })
}

fn tracker_with(model: Model, options: TrackOptions) -> Tracker {
    Tracker::new(Estimator::new(Rod::spring_steel_wire(L)), model, options).expect("tracker")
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

/// A tracker smoothing with `motion` and process noise (σ_s, σ_F) per frame.
fn smoothing_tracker(motion: Motion, location_m: f64, force_n: f64) -> Tracker {
    let smoothing = Some(Smoothing::new(location_m, force_n, motion).expect("smoothing"));
    tracker_with(Model::dirac(), TrackOptions { smoothing, ..TrackOptions::default() })
}

/// A still load with fresh noise per frame, smoothed without process noise: the filter is
/// the precision-weighted mean of the frames (exactly so in the unit tests of
/// `tracker::smoothing`, with full covariances). Here against the scalar closed form from the
/// frames' own estimates and σ: after T frames its σ is (Σ_t w_t)^(−½), w_t = σ_t⁻², within
/// 10 %, and its location and magnitude are the weighted means Σ_t w_t x_t / Σ_t w_t within
/// 0.2 of one frame's σ. (The filter weighs each frame by its full covariance, whose shape
/// changes with the frame's estimated location: the scalar means differ from its by up to
/// about 0.1 of a frame's σ on this sequence.)
/// Smoothing leaves each frame's own estimate exactly as without it. A jump then fails the
/// innovation test and restarts the filter at the frame's estimate.
#[test]
fn smoothing_a_still_load_is_the_mean_of_its_frames_and_a_jump_restarts_it() {
    let mut smooth = smoothing_tracker(Motion::RandomWalk, 0.0, 0.0);
    let mut plain = tracker(Model::dirac(), false);
    // Per quantity (location, magnitude): Σ w, Σ w x.
    let mut sums = [[0.0; 2]; 2];
    for f in 0..25u64 {
        let points = frame(&[(0.12, 1.0)], 700 + f);
        let e = smooth.update(&points).expect("frame");
        let p = plain.update(&points).expect("frame");
        assert_eq!(e.estimate.loads, p.estimate.loads, "frame {f}: smoothing changed the frame's own estimate");
        assert_eq!(e.estimate.loads.len(), 1, "frame {f}: {:?}", e.estimate.loads);
        let (raw, sm) = (&e.estimate.loads[0], &e.smoothed.as_ref().expect("smoothed")[0]);
        let raw_q = [(raw.s_m, raw.s_sd_m), (raw.magnitude_n, raw.magnitude_sd_n)];
        let sm_q = [(sm.s_m, sm.s_sd_m), (sm.magnitude_n, sm.magnitude_sd_n)];
        for (k, ((x, sd), (y, sd_y))) in raw_q.into_iter().zip(sm_q).enumerate() {
            let w = sd.expect("σ").powi(-2);
            sums[k][0] += w;
            sums[k][1] += w * x;
            let (mean, mean_sd, sd_y) = (sums[k][1] / sums[k][0], sums[k][0].powf(-0.5), sd_y.expect("σ"));
            let name = ["location", "magnitude"][k];
            assert!((sd_y / mean_sd - 1.0).abs() < 0.1, "frame {f}, {name}: σ {sd_y} against {mean_sd}");
            let sd_frame = sd.expect("σ");
            assert!((y - mean).abs() < 0.2 * sd_frame, "frame {f}, {name}: {y} ± {sd_y} against the mean {mean}");
        }
    }
    let e = smooth.update(&frame(&[(0.06, 1.0)], 730)).expect("jump");
    let (raw, sm) = (&e.estimate.loads[0], &e.smoothed.as_ref().expect("smoothed")[0]);
    assert_eq!((sm.s_m, sm.s_sd_m), (raw.s_m, raw.s_sd_m), "the filter restarts at the jump");
    assert!((sm.magnitude_n - raw.magnitude_n).abs() < 1e-9 * raw.magnitude_n, "{sm:?} against {raw:?}");
}

/// A load sliding 1 mm a frame, smoothed with the constant-velocity model (a rate that
/// changes by 0.05 mm and 0.002 N a frame): over frames 5–19 the smoothed location and
/// magnitude are closer to the truth than the frames' own estimates, and their σ honest (the
/// errors' RMS in σ under 2). The random walk's lag on the same sequence is why the model
/// exists: with the same σ it is farther from the truth than the frames' own.
#[test]
fn smoothing_a_sliding_load_with_constant_velocity_follows_it_without_lag() {
    let mut cv = smoothing_tracker(Motion::ConstantVelocity, 5e-5, 2e-3);
    let mut rw = smoothing_tracker(Motion::RandomWalk, 5e-5, 2e-3);
    let (mut raw_sq, mut cv_sq, mut rw_sq, mut z_sq) = ([0.0; 2], [0.0; 2], [0.0; 2], [0.0; 2]);
    for f in 0..20u64 {
        let s = 0.10 + 0.001 * f as f64;
        let points = frame(&[(s, 1.0)], 800 + f);
        let e = cv.update(&points).expect("frame");
        let r = rw.update(&points).expect("frame");
        if f < 5 {
            continue;
        }
        let (raw, sm) = (&e.estimate.loads[0], &e.smoothed.as_ref().expect("smoothed")[0]);
        let lagging = &r.smoothed.as_ref().expect("smoothed")[0];
        for (acc, l) in [(&mut raw_sq, raw), (&mut cv_sq, sm), (&mut rw_sq, lagging)] {
            acc[0] += (l.s_m - s).powi(2);
            acc[1] += (l.magnitude_n - 1.0).powi(2);
        }
        z_sq[0] += ((sm.s_m - s) / sm.s_sd_m.expect("σ")).powi(2);
        z_sq[1] += ((sm.magnitude_n - 1.0) / sm.magnitude_sd_n.expect("σ")).powi(2);
    }
    for k in 0..2 {
        let name = ["location", "magnitude"][k];
        assert!(cv_sq[k] < raw_sq[k], "{name}: constant velocity {} against the frames' {}", cv_sq[k], raw_sq[k]);
        assert!(rw_sq[k] > raw_sq[k], "{name}: the random walk {} against the frames' {}", rw_sq[k], raw_sq[k]);
        let z = (z_sq[k] / 15.0).sqrt();
        assert!(z < 2.0, "{name}: smoothed errors are {z} σ RMS");
    }
}
