//! The tendon robot of tests/tendon.rs and tests/tendon_route.rs: the backbone, and the
//! two checks both files make of a routing: equilibrium (T9) and the shooting Jacobian against
//! central differences; and the central difference of two rod states in tangent coordinates
//! (tests/fit_tension.rs, tests/direction_prior.rs).
#![allow(dead_code)]

use nalgebra::Vector3;
use rodload::math::so3;
use rodload::rod::{
    self, BasePose, DistributedLoad, Frame, LoadSet, Material, PointLoad, Rod, RodState, Section, ShootingOptions,
    Tendon, TipWrench, resultant,
};

/// The backbone: 0.27 m, 1 mm, nitinol-like (E = 60 GPa, G = 23 GPa, 6450 kg/m³).
pub fn backbone() -> Rod {
    Rod::new(
        0.27,
        Section::Circle { diameter_m: 1e-3 },
        Material { youngs_modulus_pa: 60e9, shear_modulus_pa: 23e9, density_kg_m3: Some(6450.0) },
        Vector3::zeros(),
    )
    .expect("rod")
}

/// The solved rod's states at `outputs` \[m\].
pub fn solve(rod: &Rod, base: &BasePose, loads: &LoadSet, outputs: &[f64]) -> Vec<RodState> {
    let opts = ShootingOptions::new(rod);
    let sol = rod::solve_cantilever(rod, base, loads, &opts).expect("shooting");
    rod::shooting::sample(rod, loads, opts.method, &sol.initial_state(base), outputs).expect("sample")
}

/// n + 1 equal steps over [0, l].
pub fn grid(l: f64, n: usize) -> Vec<f64> {
    (0..=n).map(|i| l * i as f64 / n as f64).collect()
}

/// A point load at `s_m` of force `f` \[N\] in `frame`.
pub fn point(s_m: f64, f: [f64; 3], frame: Frame) -> PointLoad {
    PointLoad { s_m, force_n: Vector3::from(f), moment_nm: Vector3::zeros(), frame }
}

/// (T9) on the backbone with `tendons`, the point loads `points`, gravity and a tip wrench, on a
/// tilted clamp, 400 RK4 steps: the base wrench against n(0) = Σ F_ext − Σ τ_i t_i(0),
/// m(0) = M_ext(p0) − Σ (R r_i(0)) × τ_i t_i(0) (t_i(0) from the solved base strains), as
/// fractions of the load scale `scale_n` (force) and `scale_n` L (moment); and |n(0) − Σ F_ext|
/// \[N\], what the balance is off by without the tendons' pulls.
pub fn equilibrium_residuals(tendons: &[Tendon], points: Vec<PointLoad>, scale_n: f64) -> (f64, f64, f64) {
    let rod = backbone();
    let l = rod.length_m;
    let base = BasePose {
        position_m: Vector3::new(0.01, -0.02, 0.005),
        rotation: so3::euler_xyz_to_matrix(&Vector3::new(0.2, -0.4, 0.3)),
    };
    let weight = Vector3::new(0.0, 0.0, -9.81 * rod.mass_per_length_kg_m().unwrap_or(0.0));
    let gravity = DistributedLoad::uniform(0.0, l, weight, Frame::Global);
    let tip = TipWrench {
        force_n: Vector3::new(0.01, 0.0, -0.02),
        moment_nm: Vector3::new(0.0, 1e-4, 0.0),
        frame: Frame::Global,
    };
    let loads =
        LoadSet::new(l, points, vec![gravity], tip).expect("loads").with_tendons(l, tendons.to_vec()).expect("tendons");
    let mut opts = ShootingOptions::new(&rod);
    opts.method = rod::Method::rk4_steps(l, 400);
    let sol = rod::solve_cantilever(&rod, &base, &loads, &opts).expect("shooting");
    let y0 = sol.initial_state(&base);
    let st0 = RodState::from_y(0.0, &y0);
    let applied = resultant::applied_loads(&rod, &loads, opts.method, &y0).expect("applied");
    let (mut f_ext, mut m_ext) = (applied.total_force_n(), applied.total_moment_about_nm(&base.position_m));
    let k = rod.stiffness();
    let v = (st0.r.transpose() * st0.n_n).component_mul(&k.k_se_inv) + Vector3::z();
    let u = (st0.r.transpose() * st0.m_nm).component_mul(&k.k_bt_inv);
    for t in tendons {
        let rt = t.route(0.0);
        let pull = -t.tension_n * (st0.r * (v + u.cross(&rt.r) + rt.r_s).normalize());
        f_ext += pull;
        m_ext += (st0.r * rt.r).cross(&pull);
    }
    let (rn, rm) = ((st0.n_n - f_ext).norm() / scale_n, (st0.m_nm - m_ext).norm() / (scale_n * l));
    (rn, rm, (st0.n_n - applied.total_force_n()).norm())
}

/// The worst column of the shooting Jacobian ∂c/∂z at `z` against central differences of the
/// tip conditions (400 RK4 steps), relative to the column's norm.
pub fn worst_jacobian_column(rod: &Rod, base: &BasePose, loads: &LoadSet, z: &rod::shooting::Vec6) -> f64 {
    let method = rod::Method::rk4_steps(rod.length_m, 400);
    let (_, jac) = rod::shooting::tip_residual_and_jacobian(rod, base, loads, method, z).expect("jacobian");
    let mut worst: f64 = 0.0;
    for j in 0..6 {
        let h = 1e-6 * (1.0 + z[j].abs()) * if j < 3 { 1.0 } else { 0.01 };
        let (mut zp, mut zm) = (*z, *z);
        zp[j] += h;
        zm[j] -= h;
        let cp = rod::shooting::tip_residual(rod, base, loads, method, &zp).expect("c");
        let cm = rod::shooting::tip_residual(rod, base, loads, method, &zm).expect("c");
        worst = worst.max(((cp - cm) / (2.0 * h) - jac.column(j)).norm() / jac.column(j).norm());
    }
    worst
}

/// The central difference (a − b) / 2h of two rod states in tangent coordinates: position,
/// rotation as δR = R hat(δθ) at `r_at`, n and m.
pub fn state_difference(
    a: &rod::state::Y,
    b: &rod::state::Y,
    r_at: &nalgebra::Matrix3<f64>,
    h: f64,
) -> nalgebra::SVector<f64, { rod::state::TDIM }> {
    use rod::state;
    let mut out = nalgebra::SVector::<f64, { state::TDIM }>::zeros();
    let (ra, rb) = (so3::quat_to_matrix(&state::q(a)), so3::quat_to_matrix(&state::q(b)));
    let w = r_at.transpose() * (ra - rb) / (2.0 * h);
    let dth = Vector3::new(w[(2, 1)] - w[(1, 2)], w[(0, 2)] - w[(2, 0)], w[(1, 0)] - w[(0, 1)]) / 2.0;
    state::set_tangent_blocks(
        &mut out,
        &((state::p(a) - state::p(b)) / (2.0 * h)),
        &dth,
        &((state::n(a) - state::n(b)) / (2.0 * h)),
        &((state::m(a) - state::m(b)) / (2.0 * h)),
    );
    out
}
