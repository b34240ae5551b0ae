//! Property tests (seeded random loops, ChaCha8): `math::so3` against nalgebra's
//! `UnitQuaternion` as an independent reference, and the maps of `estimate::layout`.

use nalgebra::{Quaternion, Unit, UnitQuaternion, Vector3, Vector4};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rodload::estimate::layout::{self, BaseParams, ModelKind, ParamLayout, TangentColumns};
use rodload::math::so3;

const CASES: usize = 2000;

fn rng() -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(18)
}

fn vec3(rng: &mut ChaCha8Rng, scale: f64) -> Vector3<f64> {
    Vector3::new(rng.random_range(-scale..scale), rng.random_range(-scale..scale), rng.random_range(-scale..scale))
}

/// A random unit quaternion `[w, x, y, z]` (normalised Gaussian-like draw, any sign of w).
fn quat(rng: &mut ChaCha8Rng) -> Vector4<f64> {
    loop {
        let q = Vector4::from_fn(|_, _| rng.random_range(-1.0..1.0));
        let n = q.norm();
        if n > 0.1 && n <= 1.0 {
            return q / n;
        }
    }
}

/// nalgebra's unit quaternion of ours (`[w, x, y, z]`; nalgebra's `new` takes w first too).
fn na_quat(q: &Vector4<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::new_normalize(Quaternion::new(q[0], q[1], q[2], q[3]))
}

#[test]
fn quaternion_to_matrix_matches_nalgebra() {
    let mut rng = rng();
    for _ in 0..CASES {
        let q = quat(&mut rng);
        let ours = so3::quat_to_matrix(&q);
        let reference = na_quat(&q).to_rotation_matrix().into_inner();
        assert!((ours - reference).abs().max() < 1e-14, "q = {q:?}");
        assert!(so3::orthonormality_error(&ours) < 1e-14);
        // R(q) v = q v q̄.
        let v = vec3(&mut rng, 1.0);
        assert!((ours * v - na_quat(&q) * v).abs().max() < 1e-14);
    }
}

#[test]
fn matrix_to_quaternion_matches_nalgebra_up_to_sign() {
    let mut rng = rng();
    for _ in 0..CASES {
        let q = quat(&mut rng);
        let r = na_quat(&q).to_rotation_matrix().into_inner();
        let ours = so3::matrix_to_quat(&r);
        assert!(ours[0] >= 0.0, "w ≥ 0");
        assert!((ours.norm() - 1.0).abs() < 1e-15);
        let reference = na_quat(&q);
        let (w, v) = (reference.w, reference.vector());
        let sign = if w < 0.0 { -1.0 } else { 1.0 };
        let expected = sign * Vector4::new(w, v[0], v[1], v[2]);
        assert!((ours - expected).abs().max() < 1e-13, "q = {q:?}: {ours:?} vs {expected:?}");
    }
}

#[test]
fn euler_xyz_matches_nalgebra_axis_rotations() {
    let mut rng = rng();
    for _ in 0..CASES {
        let th = Vector3::new(rng.random_range(-3.1..3.1), rng.random_range(-1.5..1.5), rng.random_range(-3.1..3.1));
        // Intrinsic x, y', z'': R_x(θx) R_y(θy) R_z(θz).
        let reference = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), th.x)
            * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), th.y)
            * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), th.z);
        let r = so3::euler_xyz_to_matrix(&th);
        assert!((r - reference.to_rotation_matrix().into_inner()).abs().max() < 1e-14, "θ = {th:?}");
        assert!((so3::matrix_to_euler_xyz(&r) - th).abs().max() < 1e-10, "θ = {th:?}");
    }
}

#[test]
fn hat_and_quaternion_rate_match_nalgebra() {
    let mut rng = rng();
    for _ in 0..CASES {
        let (u, v) = (vec3(&mut rng, 3.0), vec3(&mut rng, 3.0));
        assert!((so3::hat(&u) * v - u.cross(&v)).abs().max() < 1e-14);
        let q = quat(&mut rng);
        // q' = ½ q ⊗ (0, u) (Hamilton product).
        let product = Quaternion::new(q[0], q[1], q[2], q[3]) * Quaternion::new(0.0, u.x, u.y, u.z) * 0.5;
        let expected = Vector4::new(product.w, product.i, product.j, product.k);
        assert!((so3::quat_rate(&q, &u) - expected).abs().max() < 1e-14);
        // Along that rate, d/ds R = R û (paper eq. 2), and R(exp) agrees with nalgebra's
        // exponential: R(q ⊗ exp(½ h u)) = R(q) exp(h û).
        let dr = so3::quat_to_matrix_derivative(&q, &so3::quat_rate(&q, &u));
        assert!((dr - so3::quat_to_matrix(&q) * so3::hat(&u)).abs().max() < 1e-13);
        let h = 0.1;
        if u.norm() > 0.0 {
            let step = UnitQuaternion::from_axis_angle(&Unit::new_normalize(u), h * u.norm());
            let moved = na_quat(&q) * step;
            let expected = so3::quat_to_matrix(&q) * step.to_rotation_matrix().into_inner();
            assert!((moved.to_rotation_matrix().into_inner() - expected).abs().max() < 1e-14);
        }
    }
}

fn random_layout(rng: &mut ChaCha8Rng) -> ParamLayout {
    let points = rng.random_range(2..200);
    let model = match rng.random_range(0..3) {
        0 => ModelKind::Dirac { forces: rng.random_range(0..8) },
        1 => ModelKind::Directed { forces: rng.random_range(0..8) },
        _ => ModelKind::Fourier { order: rng.random_range(0..41) },
    };
    ParamLayout { points, model, base: BaseParams::of(rng.random::<bool>()), tension: false }
}

/// Every column of the global vector belongs to exactly one named slice, the slices are in the
/// documented order (eqs. 9, 10), and `model()` is the union of the model's slices.
#[test]
fn layout_slices_partition_the_columns() {
    let mut rng = rng();
    for _ in 0..CASES {
        let l = random_layout(&mut rng);
        let named = match l.model {
            ModelKind::Dirac { .. } => vec![l.p0(), l.theta(), l.cx(), l.cy(), l.beta()],
            ModelKind::Fourier { .. } => vec![l.p0(), l.theta(), l.a(), l.b()],
            ModelKind::Directed { .. } => vec![l.p0(), l.theta(), l.magnitude(), l.beta()],
        };
        let mut next = 0;
        for r in named.iter().filter(|r| !r.is_empty()) {
            assert_eq!(r.start, next, "{l:?}: {named:?}");
            next = r.end;
        }
        assert_eq!(next, l.globals_len(), "{l:?}");
        for c in 0..l.globals_len() {
            assert_eq!(named.iter().filter(|r| r.contains(&c)).count(), 1, "{l:?}: column {c}");
        }
        assert_eq!(l.model(), l.base_len()..l.globals_len());
        assert_eq!(l.base_len(), if l.fits_base() { 5 } else { 0 });
        match l.model {
            ModelKind::Dirac { forces } => {
                assert_eq!((l.cx().len(), l.cy().len(), l.beta().len(), l.forces()), (forces, forces, forces, forces));
                // Force k's columns, by name: (c_x, c_y, β) = base + (k, N + k, 2N + k).
                for k in 0..forces {
                    let cols = [l.cx().start + k, l.cy().start + k, l.beta().start + k];
                    assert_eq!(cols, [l.base_len() + k, l.base_len() + forces + k, l.base_len() + 2 * forces + k]);
                }
            }
            ModelKind::Fourier { order } => {
                assert_eq!((l.a().len(), l.b().len(), l.order()), (2 * order + 2, 2 * order, order));
                assert_eq!(l.model_len(), 4 * order + 2);
            }
            ModelKind::Directed { forces } => {
                assert_eq!((l.magnitude().len(), l.beta().len(), l.forces()), (forces, forces, forces));
                assert_eq!((l.cx().len(), l.cy().len(), l.model_len()), (0, 0, 2 * forces));
                // Force k's columns, by name: (a, β) = base + (k, N + k).
                for k in 0..forces {
                    assert_eq!(l.component_columns(k), (l.base_len() + k, None));
                    assert_eq!(l.beta().start + k, l.base_len() + forces + k);
                }
            }
        }
        assert_eq!(l.free_alpha(), 1..l.points);
    }
}

/// The tangent integration's columns: the tilt, the wrench and the model partition them, each
/// point force's three columns are its own, and folding the wrench out maps the other columns
/// one-to-one, in order, onto 0..count − 6.
#[test]
fn tangent_columns_partition_and_fold() {
    let mut rng = rng();
    for _ in 0..CASES {
        let l = random_layout(&mut rng);
        let tc = l.tangent_columns();
        let (tilt, wrench, model) = (TangentColumns::TILT, TangentColumns::WRENCH, tc.model());
        assert_eq!((tilt.start, tilt.end, wrench.end, model.end), (0, wrench.start, model.start, tc.count()));
        assert_eq!((tilt.len(), wrench.len(), model.len()), (2, 6, l.model_len()), "{l:?}");
        if let ModelKind::Dirac { forces } = l.model {
            let all: Vec<usize> = (0..forces).flat_map(|k| tc.force(k)).collect();
            assert_eq!(all, model.clone().collect::<Vec<_>>(), "{l:?}");
        }
        if let ModelKind::Directed { forces } = l.model {
            let all: Vec<usize> = (0..forces).flat_map(|k| tc.directed(k)).collect();
            assert_eq!(all, model.clone().collect::<Vec<_>>(), "{l:?}");
        }
        let kept: Vec<usize> = tilt.chain(model).map(|c| tc.folded(c)).collect();
        assert_eq!(kept, (0..tc.count() - 6).collect::<Vec<_>>(), "{l:?}");
    }
}

#[test]
fn layout_size_limits_are_consistent() {
    for points in 1..300 {
        for base in [0, 5] {
            let n = layout::max_fourier_order(points, base);
            if n > 0 {
                assert!(base + 4 * n + 2 <= layout::max_globals(points));
            }
            assert!(base + 4 * (n + 1) + 2 > layout::max_globals(points));
            for per_force in [2, 3] {
                let k = layout::max_forces(points, base, per_force);
                assert!(base + per_force * k <= layout::max_globals(points) || k == 0);
                assert!(base + per_force * (k + 1) > layout::max_globals(points));
            }
        }
    }
}

/// σ(β(σ)) = σ on [s_lo, L], β(σ(β)) = β on [−π/2, π/2], and the derivatives of the maps
/// match central differences.
#[test]
fn arc_length_maps_round_trip() {
    let mut rng = rng();
    for _ in 0..CASES {
        let length = rng.random_range(0.05..1.0);
        let s_lo = rng.random_range(0.0..0.3) * length;
        let sigma = rng.random_range(s_lo..length);
        let beta = layout::beta_of_sigma(sigma, s_lo, length);
        let (back, _) = layout::sigma_of_beta(beta, s_lo, length);
        assert!((back - sigma).abs() < 1e-12 * length, "σ = {sigma}, back {back}");
        let b = rng.random_range(-1.5..1.5);
        let (s, ds) = layout::sigma_of_beta(b, s_lo, length);
        assert!((layout::beta_of_sigma(s, s_lo, length) - b).abs() < 1e-9);
        let e = 1e-6;
        let fd =
            (layout::sigma_of_beta(b + e, s_lo, length).0 - layout::sigma_of_beta(b - e, s_lo, length).0) / (2.0 * e);
        assert!((fd - ds).abs() < 1e-6 * length);

        let h = rng.random_range(0.001..0.05);
        let nominal = rng.random_range(0.0..length);
        let alpha = rng.random_range(-3.0..3.0);
        let clamped = layout::clamp_alpha(nominal, alpha, h, length);
        let (s, ds) = layout::s_of_alpha(nominal, clamped, h, length);
        assert!((0.0..=length).contains(&s));
        let inside = nominal + 0.5 * h * alpha.sin();
        if (0.0..=length).contains(&inside) {
            assert_eq!(clamped, alpha);
            assert!((s - inside).abs() < 1e-15);
            let fd = (layout::s_of_alpha(nominal, alpha + e, h, length).0
                - layout::s_of_alpha(nominal, alpha - e, h, length).0)
                / (2.0 * e);
            if (nominal + 0.5 * h * (alpha + 2.0 * e).sin()).clamp(0.0, length)
                == nominal + 0.5 * h * (alpha + 2.0 * e).sin()
                && (nominal + 0.5 * h * (alpha - 2.0 * e).sin()).clamp(0.0, length)
                    == nominal + 0.5 * h * (alpha - 2.0 * e).sin()
            {
                assert!((fd - ds).abs() < 1e-6 * h, "fd {fd} vs {ds}");
            }
        }
    }
}
