//! Peg contact against references that do not come from the contact solver itself:
//!
//! - statics of the solved rod: with no other load, n(0) = Σ F_k and m(0) = Σ (p(σ_k) − p(0)) × F_k;
//! - the frictionless contact law, checked on the sampled shape with plain vector algebra
//!   (no parry): |(I − a aᵀ)(p(σ) − c)| = r_peg + r_rod, F ∥ that offset, F · R(σ) e3 = 0;
//! - the Euler–Bernoulli cantilever for a small push (P = 3 E I δ / σ³);
//! - the plain shooting solver, fed the solved contact forces as dead point loads;
//! - rigid-motion invariance (the same pegboard, moved and turned with the clamp);
//! - complementarity on multi-peg boards: μ ≥ 0, gap ≥ 0, μ · gap = 0, with the gaps measured
//!   here on the sampled centreline.
//!
//! The rod is the paper's 1.4 mm spring-steel wire clamped at the origin along +z; it bends
//! in the x-z plane and the pegs' axes are +y. A peg at (x_c, 0, z_c) with approach +x pushes
//! the rod towards +x, and touches it where the centreline is r_peg + r_rod = 3.7 mm from its axis.

use nalgebra::{Matrix3, Vector3};
use rodload::contact::{ContactOptions, ContactSolution, Peg, solve_contact};
use rodload::rod::shooting::{self, BasePose};
use rodload::rod::{self, Frame, LoadSet, Method, PointLoad, Rod, RodState, ShootingOptions, TipWrench};

const PEG_RADIUS_M: f64 = 3e-3;

/// A peg with its axis along +y through (x, 0, z), pressed in along ±x.
fn peg(x_m: f64, z_m: f64, approach_x: f64) -> Peg {
    Peg {
        center_m: Vector3::new(x_m, 0.0, z_m),
        axis: Vector3::y(),
        radius_m: PEG_RADIUS_M,
        half_length_m: 0.02,
        approach: Some(Vector3::new(approach_x, 0.0, 0.0)),
        friction: 0.0,
    }
}

/// The integrator of the final solution (and of every comparison): RK4, 1000 steps.
fn fine(rod: &Rod) -> Method {
    Method::rk4_steps(rod.length_m, 1000)
}

fn solve_on(rod: &Rod, base: &BasePose, pegs: &[Peg]) -> ContactSolution {
    let opts = ContactOptions::new(rod, fine(rod));
    solve_contact(rod, base, &LoadSet::none(), pegs, &opts).unwrap_or_else(|e| panic!("contact solve failed: {e}"))
}

fn solve(rod: &Rod, pegs: &[Peg]) -> ContactSolution {
    solve_on(rod, &BasePose::default(), pegs)
}

/// The solved rod's states at the ascending arc lengths `s` (left limits at the contacts).
fn states_on(rod: &Rod, base: &BasePose, sol: &ContactSolution, s: &[f64]) -> Vec<RodState> {
    let y0 = base.initial_state(&sol.base_force_n, &sol.base_moment_nm);
    shooting::sample(rod, &sol.loads, fine(rod), &y0, s).expect("sample the solved rod")
}

fn states(rod: &Rod, sol: &ContactSolution, s: &[f64]) -> Vec<RodState> {
    states_on(rod, &BasePose::default(), sol, s)
}

/// `n + 1` evenly spaced arc lengths on [0, L], merged with `extra` (ascending, no duplicates).
fn grid(length_m: f64, n: usize, extra: &[f64]) -> Vec<f64> {
    let mut s: Vec<f64> = (0..=n).map(|i| length_m * i as f64 / n as f64).chain(extra.iter().copied()).collect();
    s.sort_by(f64::total_cmp);
    s.dedup_by(|a, b| (*a - *b).abs() < 1e-12);
    s
}

/// Offset of `p` from the axis of `peg` (perpendicular to the axis), by plain vector algebra.
fn axis_offset(peg: &Peg, p: &Vector3<f64>) -> Vector3<f64> {
    let d = p - peg.center_m;
    d - peg.axis * peg.axis.dot(&d)
}

/// Smallest surface gap |offset| − r_peg − r_rod between a peg and the sampled centreline,
/// over the samples that lie along the peg's length, with the arc length where it occurs.
fn geometric_gap(peg: &Peg, shape: &[RodState], rod_radius_m: f64) -> (f64, f64) {
    shape
        .iter()
        .filter(|st| peg.axis.dot(&(st.p_m - peg.center_m)).abs() <= peg.half_length_m)
        .map(|st| (axis_offset(peg, &st.p_m).norm() - peg.radius_m - rod_radius_m, st.s_m))
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .unwrap_or((f64::INFINITY, f64::NAN))
}

fn rel(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    (a - b).norm() / b.norm().max(1e-300)
}

/// One peg, checked on the state at the contact σ (from `shooting::sample` with the solution's
/// loads): force and moment balance of the whole rod, and the frictionless contact law.
fn check_single_contact(rod: &Rod, base: &BasePose, p: &Peg, sol: &ContactSolution) {
    let r_sum = p.radius_m + rod.section.outer_radius_m();
    assert_eq!(sol.contacts.len(), 1, "one peg, one contact: {:?}", sol.contacts);
    let c = sol.contacts[0];
    assert_eq!(c.peg, 0);
    assert!(!c.at_tip, "the contact should lie inside the rod, at s = {} m", c.s_m);
    let f = c.force_n;
    assert!(c.magnitude_n > 0.0 && (f.norm() - c.magnitude_n).abs() <= 1e-12 * c.magnitude_n);
    let st = states_on(rod, base, sol, &[0.0, c.s_m]);
    let (p0, at) = (&st[0], &st[1]);

    // Force balance: the clamp supplies the only external force (and n(0) from the sample agrees).
    let force_res = rel(&sol.base_force_n, &f);
    // Moment balance about the clamp: n = F on [0, σ), 0 beyond, so m(0) = (p(σ) − p(0)) × F.
    let moment_res = rel(&sol.base_moment_nm, &(at.p_m - p0.p_m).cross(&f));
    // Left limit at σ carries the whole contact force.
    let n_left_res = rel(&at.n_n, &f);
    // Normal to the rod: F ⟂ R(σ) e3, and ⟂ the peg axis.
    let tangential = f.dot(&at.r.column(2)) / c.magnitude_n;
    let axial = f.dot(&p.axis) / c.magnitude_n;
    // Touching: the centreline is r_peg + r_rod from the axis, and F points from the axis to it.
    let offset = axis_offset(p, &at.p_m);
    let touch_m = offset.norm() - r_sum;
    let direction = (f / c.magnitude_n - offset.normalize()).norm();
    println!(
        "one peg: s = {:.4} mm, |F| = {:.6} N, force balance {force_res:.1e}, moment balance {moment_res:.1e}, \
         n(σ⁻) {n_left_res:.1e}, F·t/|F| = {tangential:.1e}, F·a/|F| = {axial:.1e}, touch {touch_m:.1e} m, \
         direction {direction:.1e}, min gap {:.2e} m, {} levels",
        c.s_m * 1e3,
        c.magnitude_n,
        sol.min_gap_m,
        sol.levels
    );
    assert!(force_res < 1e-9, "n(0) = {:?} vs F = {f:?}: {force_res:e} relative", sol.base_force_n);
    assert!(rel(&p0.n_n, &sol.base_force_n) < 1e-12, "sampled n(0) differs from the solution's");
    assert!(moment_res < 1e-9, "m(0) = {:?} vs (p(σ) − p(0)) × F: {moment_res:e} relative", sol.base_moment_nm);
    assert!(n_left_res < 1e-9, "n(σ⁻) = {:?} vs F = {f:?}", at.n_n);
    assert!(tangential.abs() < 1e-8, "F · R(σ) e3 / |F| = {tangential:e}: not normal to the rod");
    assert!(axial.abs() < 1e-12, "F · axis / |F| = {axial:e}: a frictionless peg pushes perpendicular to its axis");
    assert!(touch_m.abs() < 1e-9, "the centreline is {touch_m:e} m off the contact distance {r_sum} m");
    assert!(direction < 1e-9, "F is not along the offset from the peg axis to the rod ({direction:e})");
    if let Some(a) = p.approach {
        assert!(f.dot(&a) > 0.0, "the peg pushes against its approach direction: F = {f:?}");
    }
    assert!(sol.min_gap_m >= -1e-6, "penetration {:e} m", -sol.min_gap_m);
}

#[test]
fn one_peg_balances_and_pushes_normal_to_the_rod() {
    let rod = Rod::spring_steel_wire(0.2);
    // Pushed 2 mm past the straight rod at mid-span: the centreline ends up at x ≈ 5.7 mm there.
    let p = peg(2e-3, 0.1, 1.0);
    let sol = solve(&rod, &[p]);
    check_single_contact(&rod, &BasePose::default(), &p, &sol);
    // The shape near the contact: the rod wraps the peg from outside and nowhere enters it.
    let c = sol.contacts[0];
    let shape = states(&rod, &sol, &grid(rod.length_m, 4000, &[c.s_m]));
    let (gap, s_gap) = geometric_gap(&p, &shape, rod.section.outer_radius_m());
    println!("one peg: geometric gap {gap:.2e} m at s = {:.4} mm (contact at {:.4} mm)", s_gap * 1e3, c.s_m * 1e3);
    assert!(gap > -1e-9 && gap < 1e-9, "smallest gap along the rod {gap:e} m (should touch, without penetrating)");
}

/// A small push (δ ≈ 0.5 mm at σ ≈ 0.1 m, slope 7.5 mrad): the Euler–Bernoulli cantilever
/// P = 3 E I δ / σ³, slope θ(s) = (P / E I)(σ s − s²/2), and the contact where the rod normal
/// passes through the peg axis, z(σ) = z_c − (r_peg + r_rod) sin θ(σ); the arc length exceeds
/// z by the foreshortening ∫ (1 − cos θ) ds = (P / E I)² σ⁵ / 15 (1.5 µm here). Shear
/// (P σ / GA ≈ 1e-4 of δ) is within the Euler–Bernoulli tolerance and included in the
/// Timoshenko one; the large-deflection correction is of order θ² ≈ 6e-5 times a small factor.
#[test]
fn small_push_matches_euler_bernoulli() {
    let rod = Rod::spring_steel_wire(0.2);
    let (ei, ga) = (rod.stiffness().k_bt.x, rod.stiffness().k_se.x);
    let r_sum = PEG_RADIUS_M + rod.section.outer_radius_m();
    let (x_c, z_c) = (0.5e-3 - r_sum, 0.1);
    let p = peg(x_c, z_c, 1.0);
    let sol = solve(&rod, &[p]);
    check_single_contact(&rod, &BasePose::default(), &p, &sol);
    let c = sol.contacts[0];
    let at = states(&rod, &sol, &[c.s_m])[0];
    let delta = at.p_m.x;
    let p_eb = 3.0 * ei * delta / c.s_m.powi(3);
    // Timoshenko (shear coefficient 1, as in K_se): δ = P σ³ / (3 E I) + P σ / (G A).
    let p_t = delta / (c.s_m.powi(3) / (3.0 * ei) + c.s_m / ga);
    let rel_t = (c.magnitude_n - p_t).abs() / p_t;
    let theta = p_eb * c.s_m * c.s_m / (2.0 * ei);
    let theta_rod = at.r[(0, 2)].atan2(at.r[(2, 2)]);
    let z_eb = z_c - r_sum * theta.sin();
    let sigma_eb = z_eb + (p_eb / ei).powi(2) * c.s_m.powi(5) / 15.0;
    let rel_p = (c.magnitude_n - p_eb).abs() / p_eb;
    let rel_theta = (theta_rod - theta).abs() / theta;
    println!(
        "small push: δ = {:.5} mm, |F| = {:.6e} N, Euler–Bernoulli {p_eb:.6e} N (rel {rel_p:.1e}), \
         Timoshenko rel {rel_t:.1e}; slope rel \
         {rel_theta:.1e}; z(σ) − prediction {:.1e} m, σ − prediction {:.1e} m",
        delta * 1e3,
        c.magnitude_n,
        at.p_m.z - z_eb,
        c.s_m - sigma_eb
    );
    assert!((delta - 0.5e-3).abs() < 1e-6, "the push should be about 0.5 mm, is {delta:e} m");
    assert!(rel_p < 1e-3, "|F| = {} N vs Euler–Bernoulli {p_eb} N", c.magnitude_n);
    assert!(rel_t < 2e-5, "|F| = {} N vs Timoshenko {p_t} N", c.magnitude_n);
    assert!(rel_theta < 1e-3, "slope at σ {theta_rod} rad vs Euler–Bernoulli {theta} rad");
    assert!((at.p_m.z - z_eb).abs() < 5e-8, "z(σ) = {} m vs {z_eb} m", at.p_m.z);
    assert!((c.s_m - sigma_eb).abs() < 5e-8, "σ = {} m vs {sigma_eb} m", c.s_m);
}

/// The same pegboard moved and turned rigidly with the clamp gives the same contact
/// (arc length, magnitude) and the rotated force; and the balance holds off-plane.
#[test]
fn rigid_motion_of_board_and_clamp_moves_the_solution_rigidly() {
    let rod = Rod::spring_steel_wire(0.2);
    let p = peg(2e-3, 0.1, 1.0);
    let sol = solve(&rod, &[p]);
    // R = Rx(0.3) Ry(−0.5) Rz(0.7), built here from elementary rotations.
    let (a, b, g) = (0.3_f64, -0.5_f64, 0.7_f64);
    let rx = Matrix3::new(1.0, 0.0, 0.0, 0.0, a.cos(), -a.sin(), 0.0, a.sin(), a.cos());
    let ry = Matrix3::new(b.cos(), 0.0, b.sin(), 0.0, 1.0, 0.0, -b.sin(), 0.0, b.cos());
    let rz = Matrix3::new(g.cos(), -g.sin(), 0.0, g.sin(), g.cos(), 0.0, 0.0, 0.0, 1.0);
    let r = rx * ry * rz;
    let t = Vector3::new(0.03, -0.01, 0.02);
    let base = BasePose { position_m: t, rotation: r };
    let moved = Peg { center_m: r * p.center_m + t, axis: r * p.axis, approach: p.approach.map(|v| r * v), ..p };
    let sol_moved = solve_on(&rod, &base, &[moved]);
    check_single_contact(&rod, &base, &moved, &sol_moved);
    let (c0, c1) = (sol.contacts[0], sol_moved.contacts[0]);
    let ds = (c1.s_m - c0.s_m).abs();
    let df = rel(&c1.force_n, &(r * c0.force_n));
    let dn = rel(&sol_moved.base_force_n, &(r * sol.base_force_n));
    let dm = rel(&sol_moved.base_moment_nm, &(r * sol.base_moment_nm));
    println!("rigid motion: Δσ = {ds:.1e} m, force {df:.1e}, n(0) {dn:.1e}, m(0) {dm:.1e} (relative)");
    assert!(ds < 1e-9, "σ moved by {ds:e} m");
    assert!(df < 1e-7 && dn < 1e-7 && dm < 1e-7, "force {df:e}, n(0) {dn:e}, m(0) {dm:e}");
    let s = grid(rod.length_m, 100, &[]);
    let (a0, a1) = (states(&rod, &sol, &s), states_on(&rod, &base, &sol_moved, &s));
    let worst = a0.iter().zip(&a1).map(|(x, y)| (r * x.p_m + t - y.p_m).norm()).fold(0.0, f64::max);
    println!("rigid motion: worst position difference {worst:.1e} m");
    assert!(worst < 1e-9, "the moved shape differs from the rigidly moved shape by {worst:e} m");
}

/// Re-solve with the contact forces as dead point loads at the contact arc lengths: the plain
/// shooting solver must give the same shape (and base wrench), since a dead load equal to the
/// contact force in the solved configuration is the same load there.
fn check_reproduced_by_point_loads(what: &str, rod: &Rod, sol: &ContactSolution) {
    let points: Vec<PointLoad> = sol
        .contacts
        .iter()
        .map(|c| PointLoad { s_m: c.s_m, force_n: c.force_n, moment_nm: Vector3::zeros(), frame: Frame::Global })
        .collect();
    let loads = LoadSet::new(rod.length_m, points, vec![], TipWrench::default()).expect("point loads");
    let mut opts = ShootingOptions::new(rod);
    opts.method = fine(rod);
    let base = BasePose::default();
    let cant = rod::solve_cantilever(rod, &base, &loads, &opts).expect("shooting with the contact forces");
    let s = grid(rod.length_m, 400, &[]);
    let a = states(rod, sol, &s);
    let b = shooting::sample(rod, &loads, opts.method, &cant.initial_state(&base), &s).expect("sample");
    let worst = a.iter().zip(&b).map(|(x, y)| (x.p_m - y.p_m).norm()).fold(0.0, f64::max);
    let (dn, dm) = (rel(&cant.base_force_n, &sol.base_force_n), rel(&cant.base_moment_nm, &sol.base_moment_nm));
    println!(
        "{what}: {} contacts as dead loads: worst position difference {worst:.1e} m, n(0) {dn:.1e}, m(0) {dm:.1e}",
        sol.contacts.len()
    );
    assert!(worst < 1e-9, "{what}: shapes differ by {worst:e} m");
    assert!(dn < 1e-8 && dm < 1e-8, "{what}: base wrench differs: n(0) {dn:e}, m(0) {dm:e} relative");
}

#[test]
fn contact_forces_as_point_loads_reproduce_the_shape() {
    let rod = Rod::spring_steel_wire(0.2);
    let one = solve(&rod, &[peg(2e-3, 0.1, 1.0)]);
    check_reproduced_by_point_loads("one peg", &rod, &one);
    // A double bend on the 0.3 m wire: +x at 70 mm, −x at 150 mm, +x at 240 mm.
    let rod = Rod::spring_steel_wire(0.3);
    let three = solve(&rod, &[peg(1e-3, 0.07, 1.0), peg(9e-3, 0.15, -1.0), peg(1e-3, 0.24, 1.0)]);
    assert_eq!(three.contacts.len(), 3, "{:?}", three.contacts);
    check_reproduced_by_point_loads("three pegs", &rod, &three);
}

/// Complementarity, measured on the sampled centreline: every contact pushes (μ ≥ 0), touches
/// (gap 0 at its σ) and nothing penetrates; every other peg is clear (gap > 0, no force).
fn check_complementarity(what: &str, rod: &Rod, pegs: &[Peg], sol: &ContactSolution) -> Vec<f64> {
    let rr = rod.section.outer_radius_m();
    let sigmas: Vec<f64> = sol.contacts.iter().map(|c| c.s_m).collect();
    let shape = states(rod, sol, &grid(rod.length_m, 6000, &sigmas));
    assert!(sol.min_gap_m >= -1e-6, "{what}: solver's min_gap_m = {:e} m (penetration)", sol.min_gap_m);
    let mut gaps = Vec::new();
    for (k, p) in pegs.iter().enumerate() {
        let (gap, s_gap) = geometric_gap(p, &shape, rr);
        gaps.push(gap);
        match sol.contacts.iter().find(|c| c.peg == k) {
            Some(c) => {
                let at = shape.iter().find(|st| (st.s_m - c.s_m).abs() < 1e-12).expect("σ on the grid");
                let touch = axis_offset(p, &at.p_m).norm() - p.radius_m - rr;
                println!(
                    "{what}: peg {k} active at {:.3} mm, |F| = {:.5} N, gap at σ {touch:.1e} m, smallest gap \
                     {gap:.1e} m at {:.3} mm",
                    c.s_m * 1e3,
                    c.magnitude_n,
                    s_gap * 1e3
                );
                assert!(c.magnitude_n >= 0.0, "{what}: peg {k} pulls ({} N)", c.magnitude_n);
                if let Some(a) = p.approach {
                    assert!(c.force_n.dot(&a) > 0.0, "{what}: peg {k} pushes against its approach");
                }
                assert!(touch.abs() < 1e-9, "{what}: peg {k} is active but its gap at σ is {touch:e} m");
                assert!(gap >= -1e-6, "{what}: peg {k} penetrates the rod by {:e} m", -gap);
            }
            None => {
                println!("{what}: peg {k} inactive, smallest gap {gap:.3e} m at {:.3} mm", s_gap * 1e3);
                assert!(gap > 0.0, "{what}: peg {k} is inactive but the rod enters it by {:e} m", -gap);
            }
        }
    }
    gaps
}

/// Two pegs on opposite sides (a double bend) and a third peg 15 mm to the side of the rod:
/// the two touch and push, the third carries nothing.
#[test]
fn multi_peg_board_is_complementary_and_a_clear_peg_is_inactive() {
    let rod = Rod::spring_steel_wire(0.2);
    let pegs = [peg(1e-3, 0.07, 1.0), peg(12e-3, 0.15, -1.0), peg(-15e-3, 0.12, 1.0)];
    let sol = solve(&rod, &pegs);
    let active: Vec<usize> = sol.contacts.iter().map(|c| c.peg).collect();
    assert_eq!(active, [0, 1], "pegs 0 and 1 should be the active ones: {:?}", sol.contacts);
    let gaps = check_complementarity("double bend + clear peg", &rod, &pegs, &sol);
    assert!(gaps[2] > 10e-3, "the clear peg should stay about 11 mm or more from the rod, is {:e} m", gaps[2]);
    // Opposite sides: the two forces point against each other.
    assert!(sol.contacts[0].force_n.dot(&sol.contacts[1].force_n) < 0.0);
    // Force balance with two contacts.
    let total: Vector3<f64> = sol.contacts.iter().map(|c| c.force_n).sum();
    assert!(rel(&sol.base_force_n, &total) < 1e-9, "n(0) = {:?} vs Σ F = {total:?}", sol.base_force_n);
}

/// A peg that would have to pull. Peg 1 (at 150 mm, pressed towards +x to 1.3 mm past the
/// straight rod) does press the rod on its own. With peg 0 at 60 mm pressing +x as well, the
/// rod swings past peg 1 towards +x: to stay in contact peg 1 would have to pull it back.
/// It must be released, and the solution must be that of peg 0 alone.
#[test]
fn a_peg_that_would_pull_is_released() {
    let rod = Rod::spring_steel_wire(0.2);
    let rr = rod.section.outer_radius_m();
    let (proximal, distal) = (peg(2e-3, 0.06, 1.0), peg(-2.4e-3, 0.15, 1.0));

    // Alone, the distal peg interferes with the rod and pushes it.
    let alone = solve(&rod, &[distal]);
    assert_eq!(alone.contacts.len(), 1, "the distal peg alone should press the rod: {:?}", alone.contacts);
    assert!(alone.contacts[0].magnitude_n > 0.0);
    println!("distal peg alone: |F| = {:.4} N at {:.2} mm", alone.contacts[0].magnitude_n, alone.contacts[0].s_m * 1e3);

    let only_proximal = solve(&rod, &[proximal]);
    let both = solve(&rod, &[proximal, distal]);
    let active: Vec<usize> = both.contacts.iter().map(|c| c.peg).collect();
    assert_eq!(active, [0], "only the proximal peg should stay in contact: {:?}", both.contacts);
    let gaps = check_complementarity("would pull", &rod, &[proximal, distal], &both);
    assert!(gaps[1] > 1e-3, "the released peg should be clearly clear of the rod, gap {:e} m", gaps[1]);

    // The rod passes peg 1 on the side peg 1 pushes towards: contact would need a pulling force.
    let shape = states(&rod, &both, &grid(rod.length_m, 2000, &[]));
    let nearest = shape
        .iter()
        .min_by(|a, b| axis_offset(&distal, &a.p_m).norm().total_cmp(&axis_offset(&distal, &b.p_m).norm()))
        .expect("samples");
    let side = axis_offset(&distal, &nearest.p_m).dot(&distal.approach.expect("approach"));
    assert!(side > distal.radius_m + rr, "the rod should pass peg 1 on its +x side, offset {side:e} m");

    // An inactive peg changes nothing: same base wrench and shape as the proximal peg alone.
    let s = grid(rod.length_m, 200, &[]);
    let worst = states(&rod, &both, &s)
        .iter()
        .zip(&states(&rod, &only_proximal, &s))
        .map(|(a, b)| (a.p_m - b.p_m).norm())
        .fold(0.0, f64::max);
    let dn = rel(&both.base_force_n, &only_proximal.base_force_n);
    println!("would pull: released peg's gap {:.3} mm, shape vs proximal peg alone {worst:.1e} m", gaps[1] * 1e3);
    assert!(worst < 1e-9 && dn < 1e-9, "the released peg still changes the solution: {worst:e} m, n(0) {dn:e}");
}

/// A peg just beyond the free end: the rod's end rests on it (an end contact, σ = L). The
/// force still balances the clamp, points from the peg axis through p(L), and p(L) is at the
/// contact distance; the tangent condition does not apply to a corner contact.
#[test]
fn end_contact_balances_and_touches_at_the_tip() {
    let rod = Rod::spring_steel_wire(0.2);
    let l = rod.length_m;
    let r_sum = PEG_RADIUS_M + rod.section.outer_radius_m();
    let p = peg(1e-3, l + 1.5e-3, 1.0);
    let sol = solve(&rod, &[p]);
    assert_eq!(sol.contacts.len(), 1, "{:?}", sol.contacts);
    let c = sol.contacts[0];
    let st = states(&rod, &sol, &[0.0, l]);
    let offset = axis_offset(&p, &st[1].p_m);
    let (ef, em) =
        (rel(&sol.base_force_n, &c.force_n), rel(&sol.base_moment_nm, &(st[1].p_m - st[0].p_m).cross(&c.force_n)));
    let direction = (c.force_n / c.magnitude_n - offset.normalize()).norm();
    println!(
        "end contact: at_tip {}, s = {:.4} mm, |F| = {:.5} N, force balance {ef:.1e}, moment balance {em:.1e}, \
         touch {:.1e} m, direction {direction:.1e}, F·t/|F| = {:.3}",
        c.at_tip,
        c.s_m * 1e3,
        c.magnitude_n,
        offset.norm() - r_sum,
        c.force_n.dot(&st[1].r.column(2)) / c.magnitude_n
    );
    assert!(c.at_tip && c.s_m == l, "the contact should be at the free end: {c:?}");
    assert!(c.magnitude_n > 0.0);
    assert!(ef < 1e-9 && em < 1e-9, "force balance {ef:e}, moment balance {em:e}");
    assert!((offset.norm() - r_sum).abs() < 1e-9, "p(L) is {:e} m off the contact distance", offset.norm() - r_sum);
    assert!(direction < 1e-9, "the force is not along the offset from the peg axis to p(L)");
    let shape = states(&rod, &sol, &grid(l, 4000, &[]));
    let (gap, _) = geometric_gap(&p, &shape, rod.section.outer_radius_m());
    assert!(gap > -1e-9, "the rod enters the peg by {:e} m", -gap);
}
