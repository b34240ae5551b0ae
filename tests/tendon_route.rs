//! Issue 28: a tendon routed along a table r(s) (rows s, x, y; a C² not-a-knot cubic spline,
//! `rod::RouteTable`) against independent references (docs/tendons.md):
//!
//! - a table of a constant position is the straight tendon: the exact arc (T8);
//! - a table sampled from a helix converges to the helix's solution as the rows get denser, at
//!   the order the spline's errors predict;
//! - a routing that is neither (a varying offset and angle): equilibrium (T9) and the shooting
//!   Jacobian against central differences;
//! - the `route` and `route_file` keys, and their errors.

use nalgebra::Vector3;

#[path = "support/tendon_robot.rs"]
mod tendon_robot;
use tendon_robot::{backbone, equilibrium_residuals, grid, point, solve, worst_jacobian_column};

use rodload::math::so3;
use rodload::rod::{self, BasePose, Frame, LoadSet, RodState, RouteTable, Tendon, TipWrench};

fn tendon_loads(l: f64, t: Tendon) -> LoadSet {
    LoadSet::none().with_tendons(l, vec![t]).expect("tendon")
}

/// Largest distance between two solutions' centrelines \[m\].
fn max_distance(a: &[RodState], b: &[RodState]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x.p_m - y.p_m).norm()).fold(0.0, f64::max)
}

/// A constant table (uneven rows) is a straight tendon: r' = r'' = 0 exactly, r to rounding. On a
/// free rod its centreline is the exact arc of T8, p(s) = (v_z/κ)[(1 − cos κs) r̂ + sin(κs) e_z],
/// κ = τρ/EI, v_z = 1 − τ/EA; and it is the helix code's straight tendon up to the RK4 error
/// (the table's rows are breakpoints of the steps, so the step partitions differ).
#[test]
fn constant_table_bends_the_exact_arc() {
    let rod = backbone();
    let l = rod.length_m;
    let k = rod.stiffness();
    let (rho, theta, tension_n) = (0.008, f64::to_radians(85.4), 3.8);
    let (x, y) = (rho * theta.cos(), rho * theta.sin());
    let rows = [0.0, 0.02, 0.1, 0.13, 0.2, 0.27].map(|s| [s, x, y]).to_vec();
    let tab = Tendon::tabulated(RouteTable::new(rows).expect("table"), tension_n, l);
    let rt = tab.route(0.1234);
    assert_eq!((rt.r_s, rt.r_ss), (Vector3::zeros(), Vector3::zeros()));
    let s = grid(l, 27);
    let states = solve(&rod, &BasePose::default(), &tendon_loads(l, tab), &s);
    let kappa = tension_n * rho / k.k_bt.x;
    let vz = 1.0 - tension_n / k.k_se.z;
    let rhat = Vector3::new(theta.cos(), theta.sin(), 0.0);
    let worst = states
        .iter()
        .map(|st| {
            let exact = (vz / kappa) * ((1.0 - (kappa * st.s_m).cos()) * rhat + (kappa * st.s_m).sin() * Vector3::z());
            (st.p_m - exact).norm()
        })
        .fold(0.0, f64::max);
    let straight = solve(&rod, &BasePose::default(), &tendon_loads(l, Tendon::straight(rho, theta, tension_n, l)), &s);
    let same = max_distance(&states, &straight);
    eprintln!(
        "constant table, τ = {tension_n} N: bend {:.3} rad, max |p − arc| = {:.2e} L, against the straight tendon {:.2e} L",
        kappa * l,
        worst / l,
        same / l
    );
    assert!(worst < 1e-4 * l, "{worst} m");
    // The same model on two step partitions: they differ by the RK4 error, each being 6e-9 L
    // from the arc.
    assert!(same < 1e-8 * l, "{same} m");
}

/// A table sampled from a helix (n + 1 rows, spacing h = L/n) against the helix itself, on a free
/// rod. The spline errs by O(h⁴) in r, O(h³) in r', O(h²) in r''; the frictionless tendon's loads
/// telescope (n + τ t and m + (R r) × τ t are constant between loads, T9), so the section moment
/// and hence the shape depend on r and r' pointwise, and on r'' only through their integral:
/// the shape errs by O(h³) at most. Measured: orders 3.9–5.3 (r' errs by h³ with alternating
/// sign between rows, which the integral averages), down to 6e-10 L at 65 rows for a third of a
/// turn, where the RK4 error of the 200 steps is reached.
#[test]
fn helix_table_converges_to_the_helix() {
    let rod = backbone();
    let l = rod.length_m;
    let s = grid(l, 27);
    for (turns, tension_n) in [(1.0 / 3.0, 2.0), (1.0, 1.0)] {
        let rate = turns * std::f64::consts::TAU / l;
        let helix = Tendon::helix(0.008, 0.4, rate, tension_n, l);
        let exact = solve(&rod, &BasePose::default(), &tendon_loads(l, helix.clone()), &s);
        let mut errors = Vec::new();
        for n in [8, 16, 32, 64] {
            let rows = grid(l, n)
                .into_iter()
                .map(|s| {
                    let r = helix.route(s).r;
                    [s, r.x, r.y]
                })
                .collect();
            let tab = Tendon::tabulated(RouteTable::new(rows).expect("table"), tension_n, l);
            let got = solve(&rod, &BasePose::default(), &tendon_loads(l, tab), &s);
            errors.push(max_distance(&got, &exact) / l);
        }
        let orders: Vec<f64> = errors.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
        eprintln!(
            "helix of {turns:.2} turns at {tension_n} N, tables of 9, 17, 33, 65 rows: max |p − helix| {} L, \
             observed orders {:.2?}",
            errors.iter().map(|e| format!("{e:.2e}")).collect::<Vec<_>>().join(", "),
            orders
        );
        for (i, o) in orders.iter().enumerate() {
            assert!(*o > 3.0, "order {o} between tables {i} and {}: {errors:?}", i + 1);
        }
        assert!(errors[3] < 1e-5, "{errors:?}");
    }
}

/// A routing that is neither straight nor helical: the offset and the angle both vary,
/// ρ(s) = 6 mm (1 + 0.3 sin(2πs/L)), θ(s) = 0.5 + 4 s/L + 3 (s/L)², tabulated at 28 uneven rows.
fn wavy_table(l: f64) -> RouteTable {
    let rows = (0..28)
        .map(|i| {
            let x = i as f64 / 27.0;
            let s = l * (x + 0.02 * (std::f64::consts::TAU * x).sin());
            let rho = 0.006 * (1.0 + 0.3 * (std::f64::consts::TAU * s / l).sin());
            let th = 0.5 + 4.0 * s / l + 3.0 * (s / l).powi(2);
            [s, rho * th.cos(), rho * th.sin()]
        })
        .collect();
    RouteTable::new(rows).expect("table")
}

/// T9 for the tabulated routing: the tendon's loads telescope to its pull where it leaves the
/// base, whatever r(s): n(0) = Σ F_ext − Σ τ t(0), m(0) = M_ext(p0) − Σ (R r(0)) × τ t(0); with a
/// straight tendon ending mid-rod, gravity, point loads and a tip wrench, on a tilted clamp.
#[test]
fn tabulated_tendon_robot_is_in_equilibrium() {
    let l = backbone().length_m;
    let tendons = vec![Tendon::tabulated(wavy_table(l), 2.5, l), Tendon::straight(0.006, 3.6, 1.2, 0.6 * l)];
    let points = vec![point(0.1, [0.05, -0.02, 0.01], Frame::Global), point(0.6 * l, [0.0, 0.03, 0.0], Frame::Local)];
    let (rn, rm, _) = equilibrium_residuals(&tendons, points, 2.5 + 1.2);
    eprintln!("tabulated routing, equilibrium residual: force {rn:.2e}, moment {rm:.2e} (of τ, τ L)");
    assert!(rn < 1e-9 && rm < 1e-9, "force {rn:e}, moment {rm:e}");
    // r' of the table enters t(0): without it the balance is off.
    assert!(tendons[0].route(0.0).r_s.norm() > 0.01);
}

/// The shooting Jacobian with the tabulated tendon (its r, r', r'' from the spline in T6)
/// against central differences of the tip conditions; 400 RK4 steps as in tests/tendon.rs.
#[test]
fn shooting_jacobian_with_a_tabulated_tendon_matches_central_differences() {
    let rod = backbone();
    let l = rod.length_m;
    let base =
        BasePose { position_m: Vector3::zeros(), rotation: so3::euler_xyz_to_matrix(&Vector3::new(0.2, -0.4, 0.3)) };
    let loads = LoadSet::new(l, vec![point(0.1, [0.05, -0.02, 0.01], Frame::Global)], vec![], TipWrench::default())
        .expect("loads")
        .with_tendons(l, vec![Tendon::tabulated(wavy_table(l), 2.5, 0.8 * l)])
        .expect("tendons");
    let z = rod::shooting::Vec6::new(0.1, -0.2, -2.5, 0.004, -0.01, 0.002);
    let worst = worst_jacobian_column(&rod, &base, &loads, &z);
    eprintln!("tabulated tendon: worst column of ∂c/∂z against central differences {worst:.2e}");
    assert!(worst < 1e-6, "{worst:e}");
}

const ROD: &str = "[rod]\nlength_m = 0.27\ndiameter_m = 1e-3\nyoungs_modulus_pa = 60e9\nshear_modulus_pa = 23e9\n";

/// `route` inline and `route_file` give the same tendon; every bad table is refused with its key
/// and, for a row, the row; never a panic.
#[test]
fn route_keys_are_read_and_checked() {
    let dir = std::env::temp_dir().join(format!("rodload-route-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let toml = dir.join("robot.toml");
    let parse = |extra: &str| rodload::scenario::Scenario::from_toml_str(&format!("{ROD}{extra}"), &toml);
    let inline = "[[tendon]]\ntension_n = 2\nend_s_m = 0.2\nroute = [[0, 0.008, 0], [0.1, 0.007, 0.001], [0.15, 0.006, 0.002], [0.25, 0.005, 0.003]]\n";
    let a = parse(inline).expect("inline table");
    std::fs::write(
        dir.join("route.csv"),
        "s_m,x_m,y_m\n0,0.008,0\n0.1,0.007,0.001\n\n0.15,0.006,0.002\n0.25,0.005,0.003\n",
    )
    .expect("write");
    let b = parse("[[tendon]]\ntension_n = 2\nend_s_m = 0.2\nroute_file = \"route.csv\"\n").expect("route_file");
    assert_eq!(a.loads.tendons(), b.loads.tendons());
    let t = &a.loads.tendons()[0];
    assert_eq!(t.table.as_ref().map(|t| t.rows().len()), Some(4));
    assert!((t.route(0.1).r - Vector3::new(0.007, 0.001, 0.0)).norm() < 1e-15);
    std::fs::write(dir.join("header.csv"), "s,x,y\n0,0.008,0\n").expect("write");
    std::fs::write(dir.join("text.csv"), "s_m,x_m,y_m\n0,0.008,0\n0.1,zero,0\n").expect("write");
    let row = |rows: &str| format!("[[tendon]]\ntension_n = 2\nroute = [{rows}]\n");
    let four = "[0, 0.008, 0], [0.1, 0.008, 0], [0.2, 0.008, 0], [0.27, 0.008, 0]";
    for (extra, needles) in [
        (format!("{}offset_m = 0.008\n", row(four)), vec!["tendon[0].offset_m", "drop offset_m"]),
        (format!("{}angle_deg = 3\n", row(four)), vec!["tendon[0].angle_deg"]),
        (format!("{}route_file = \"route.csv\"\n", row(four)), vec!["tendon[0].route_file", "not both"]),
        (row("[0, 0.008, 0], [0.1, 0.008, 0], [0.27, 0.008, 0]"), vec!["tendon[0].route", "3 rows"]),
        (row("[0, 0.008, 0], [0.2, 0.008, 0], [0.1, 0.008, 0], [0.27, 0.008, 0]"), vec!["row 2", "sorted"]),
        (row("[0, 0.008, 0], [0.1, 0.008, 0], [0.2, 0.008, 0], [0.26, 0.008, 0]"), vec!["cover", "0.27"]),
        (row("[0.01, 0.008, 0], [0.1, 0.008, 0], [0.2, 0.008, 0], [0.27, 0.008, 0]"), vec!["row 0", "cover"]),
        (row("[0, 0.008, 0], [0.1, 8, 0], [0.2, 0.008, 0], [0.27, 0.008, 0]"), vec!["row 1", "fifth"]),
        (row("[0, 0.008, 0], [0.1, 0.008, nan], [0.2, 0.008, 0], [0.27, 0.008, 0]"), vec!["row 1", "finite"]),
        (
            "[[tendon]]\ntension_n = 2\nroute_file = \"absent.csv\"\n".into(),
            vec!["tendon[0].route_file", "cannot read"],
        ),
        ("[[tendon]]\ntension_n = 2\nroute_file = \"header.csv\"\n".into(), vec!["header s_m,x_m,y_m"]),
        ("[[tendon]]\ntension_n = 2\nroute_file = \"text.csv\"\n".into(), vec!["line 3"]),
        ("[[tendon]]\ntension_n = 2\n".into(), vec!["tendon[0].offset_m", "route_file"]),
    ] {
        let err = parse(&extra).expect_err(&extra).to_string();
        for needle in needles {
            assert!(err.contains(needle), "{extra}: {err} (wanted {needle})");
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// The command line with a `route_file`: `simulate` and `estimate` read it relative to the
/// scenario, and both JSONs describe the tendon by its rows (`route`, no offset or angle).
#[test]
fn tabulated_tendon_through_the_command_line() {
    let dir = std::env::temp_dir().join(format!("rodload-route-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let rows: Vec<String> = (0..10)
        .map(|i| {
            let s = 0.03 * i as f64;
            format!("{s},{},{}", 0.008 * (1.0 - s), 0.002 * s)
        })
        .collect();
    std::fs::write(dir.join("route.csv"), format!("s_m,x_m,y_m\n{}\n", rows.join("\n"))).expect("write");
    let scenario = format!(
        "{ROD}density_kg_m3 = 6450\n[[tendon]]\nroute_file = \"route.csv\"\ntension_n = 1.2\n\
         [[point_load]]\ns_m = 0.2\nforce_n = [0.0, 0.1, 0.0]\n[observation]\npoints = 15\nnoise_sd_m = 5e-4\n"
    );
    std::fs::write(dir.join("robot.toml"), scenario).expect("write");
    let run = |args: &[&str]| {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_rodload")).args(args).output().expect("runs");
        assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
    };
    let path = |f: &str| dir.join(f).to_string_lossy().into_owned();
    run(&["simulate", &path("robot.toml"), "--out", &path("sim"), "--no-plot"]);
    let points = path("sim/points.csv");
    run(&[
        "estimate",
        "--rod",
        &path("robot.toml"),
        "--points",
        &points,
        "--model",
        "dirac",
        "--out",
        &path("e.json"),
        "--quiet",
    ]);
    for file in ["sim/truth.json", "e.json"] {
        let doc: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join(file)).expect("read")).expect("json");
        let t = &doc["tendons"][0];
        assert_eq!(t["route"].as_array().map(Vec::len), Some(10), "{file}: {t}");
        assert!((t["route"][3][1].as_f64().unwrap_or(f64::NAN) - 0.008 * 0.91).abs() < 1e-15, "{file}: {t}");
        assert!(t.get("offset_m").is_none() && t.get("angle_deg").is_none(), "{file}: {t}");
        assert!(t["base_force_n"].is_array(), "{file}: {t}");
    }
    std::fs::remove_dir_all(&dir).ok();
}
