//! `rodload._native`: the extension module behind the Python package `rodload`
//! (python/rodload/, docs/python.md). Conversion code only: every estimate goes through
//! [`rodload::api`], the code path of `rodload estimate`, so `Estimate.to_dict()` is the CLI's
//! JSON; every tracked frame through [`rodload::api::tracker`] and
//! [`rodload::output::track_json_line`], those of `rodload track`. The GIL is released around
//! every solve; errors carry the CLI's messages, as
//! `rodload.InputError` (a `ValueError`) for bad input and `rodload.RodloadError` otherwise.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use nalgebra::Vector3;
use numpy::ndarray::Array2;
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3, PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyType;
use rayon::prelude::*;
use rodload::api::{self, EstimateOptions, TrackerOptions};
use rodload::cli::{ModelArg, Terms};
use rodload::estimate::Steps;
use rodload::scenario::Scenario;

/// The exception class `name` of `rodload._errors`, raised with `message` (`fallback` if the
/// pure-Python part is not importable, e.g. the module loaded alone).
fn raise(py: Python<'_>, name: &str, message: String, fallback: fn(String) -> PyErr) -> PyErr {
    let class = py.import("rodload._errors").and_then(|m| m.getattr(name));
    match class.ok().and_then(|c| c.cast_into::<PyType>().ok()) {
        Some(t) => PyErr::from_type(t, message),
        None => fallback(message),
    }
}

/// `rodload.InputError` (a `ValueError`): the input is wrong, with the CLI's message.
fn input_error(py: Python<'_>, e: &anyhow::Error) -> PyErr {
    raise(py, "InputError", rodload::error::cli_message(e), PyValueError::new_err)
}

/// `rodload.RodloadError`: a solve failed, with the CLI's message.
fn solve_error(py: Python<'_>, e: &anyhow::Error) -> PyErr {
    raise(py, "RodloadError", rodload::error::cli_message(e), PyRuntimeError::new_err)
}

/// A validated scenario (a rod file is a scenario whose loads, pegs and observation the
/// estimate ignores): `Scenario.from_path(path)` or `Scenario.from_json(text)`.
#[pyclass(frozen, module = "rodload._native", name = "Scenario")]
struct PyScenario {
    inner: Arc<Scenario>,
    label: String,
}

#[pymethods]
impl PyScenario {
    /// Read and validate a scenario (or rod) TOML file.
    #[staticmethod]
    fn from_path(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let s = py.detach(|| Scenario::from_path(&path)).map_err(|e| input_error(py, &e.into()))?;
        Ok(Self { inner: Arc::new(s), label: path.display().to_string() })
    }

    /// Validate a scenario given as JSON text (a dict of the TOML's tables, `json.dumps`ed);
    /// `label` names it in messages.
    #[staticmethod]
    #[pyo3(signature = (text, label = "<dict>"))]
    fn from_json(py: Python<'_>, text: &str, label: &str) -> PyResult<Self> {
        let parse = || -> anyhow::Result<Scenario> {
            let value: serde_json::Value = serde_json::from_str(text)?;
            let toml = toml::to_string(&value).map_err(|e| {
                anyhow::anyhow!("{label}: {e} (a scenario holds numbers, strings, booleans, lists and tables; no None)")
            })?;
            Ok(Scenario::from_toml_str(&toml, Path::new(label))?)
        };
        let s = parse().map_err(|e| input_error(py, &e))?;
        Ok(Self { inner: Arc::new(s), label: label.to_string() })
    }

    /// The scenario's name (the file stem unless set).
    #[getter]
    fn name(&self) -> String {
        self.inner.name.clone()
    }

    /// The rod length L \[m\].
    #[getter]
    fn length_m(&self) -> f64 {
        self.inner.rod.length_m
    }

    /// The number of frames of a scenario with `[motion]` (None without).
    #[getter]
    fn frames(&self) -> Option<usize> {
        self.inner.motion.as_ref().map(|m| m.frames)
    }

    /// Where it came from: the path, or the label of the dict.
    #[getter]
    fn source(&self) -> String {
        self.label.clone()
    }

    fn __repr__(&self) -> String {
        format!("Scenario(name={:?}, length_m={}, source={:?})", self.inner.name, self.inner.rod.length_m, self.label)
    }
}

/// The options of an estimate, checked by the estimate (the CLI's flags and defaults).
#[pyclass(frozen, module = "rodload._native", name = "Options")]
struct PyOptions {
    inner: EstimateOptions,
}

#[pymethods]
impl PyOptions {
    #[new]
    #[pyo3(signature = (model = "auto", terms = None, tol_m = None, alpha = 0.01, known_base = false,
        max_terms = 6, keep_out_m = None, steps = None, known_tip = false, roughness_tau = None,
        sparsity = None, prune_z = None, probe = false, noise_sd_m = None, at_discs = false,
        fit_tension = false, direction = None, max_force_n = None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        model: &str,
        terms: Option<usize>,
        tol_m: Option<f64>,
        alpha: f64,
        known_base: bool,
        max_terms: usize,
        keep_out_m: Option<f64>,
        steps: Option<usize>,
        known_tip: bool,
        roughness_tau: Option<f64>,
        sparsity: Option<f64>,
        prune_z: Option<f64>,
        probe: bool,
        noise_sd_m: Option<f64>,
        at_discs: bool,
        fit_tension: bool,
        direction: Option<Vec<f64>>,
        max_force_n: Option<f64>,
    ) -> PyResult<Self> {
        let model = model_arg(py, model)?;
        let direction = match direction.as_deref() {
            None => None,
            Some(&[x, y, z]) => Some([x, y, z]),
            Some(v) => {
                let e =
                    anyhow::anyhow!("`direction`: give three components [x, y, z] (e.g. [0, 0, -1]), not {}", v.len());
                return Err(input_error(py, &e));
            }
        };
        let d = EstimateOptions::default();
        Ok(Self {
            inner: EstimateOptions {
                model,
                terms: terms.map(Terms::Count),
                tol_m,
                alpha,
                known_base,
                max_terms,
                keep_out_m,
                // None: the estimate chooses its own (`--steps auto`).
                steps: steps.map_or(Steps::Auto, Steps::Fixed),
                known_tip,
                roughness_tau: roughness_tau.unwrap_or(d.roughness_tau),
                sparsity: sparsity.unwrap_or(d.sparsity),
                prune_z: prune_z.unwrap_or(d.prune_z),
                probe,
                noise_sd_m,
                at_discs,
                fit_tension,
                direction,
                max_force_n,
            },
        })
    }

    fn __repr__(&self) -> String {
        format!("Options({:?})", self.inner)
    }
}

/// An (N, 3) float64 array as points; anything else is an input error.
fn points_of(py: Python<'_>, a: &PyReadonlyArray2<'_, f64>, origin: &str) -> PyResult<Vec<Vector3<f64>>> {
    let shape = a.shape();
    if shape[1] != 3 {
        let e = anyhow::anyhow!(
            "{origin}: an array of shape ({}, {}); expected (N, 3): one row x, y, z [m] per point, clamp to tip",
            shape[0],
            shape[1]
        );
        return Err(input_error(py, &e));
    }
    Ok(a.as_array().rows().into_iter().map(|r| Vector3::new(r[0], r[1], r[2])).collect())
}

/// Either failure of one estimate, classified.
enum Failure {
    Input(anyhow::Error),
    Solve(anyhow::Error),
}

impl Failure {
    fn into_py(self, py: Python<'_>) -> PyErr {
        match self {
            Self::Input(e) => input_error(py, &e),
            Self::Solve(e) => solve_error(py, &e),
        }
    }
}

/// What one estimate returns to Python: the JSON text, the CLI's notes, and the time spent in
/// the library for them \[s\] (the baseline of benches/python_overhead.py).
/// An estimate for the Python side: (the CLI's JSON, its lean text without `profile` and
/// `distribution` (what the attributes read), the notes, the library's time \[s\]).
type Estimated = (String, String, Vec<String>, f64);

/// One estimate, without Python.
fn run_one(
    s: &Scenario,
    points: Vec<Vector3<f64>>,
    s_m: Option<&[f64]>,
    origin: &str,
    o: &EstimateOptions,
) -> Result<Estimated, Failure> {
    let start = std::time::Instant::now();
    api::check_options(o).map_err(Failure::Input)?;
    let observed = api::observed_points(points, s_m, s.rod.length_m, origin).map_err(Failure::Input)?;
    let problem = api::problem(s, observed, origin, o).map_err(Failure::Input)?;
    let (request, notes) = api::request(o, &problem).map_err(Failure::Input)?;
    let prior = api::disc_prior(s, &problem, o).map_err(Failure::Input)?;
    let t0 = std::time::Instant::now();
    let run = api::solve_at(problem, &request, prior.as_ref(), o).map_err(Failure::Solve)?;
    let elapsed_s = t0.elapsed().as_secs_f64();
    let json = run.json(elapsed_s).map_err(|e| Failure::Solve(e.into()))?;
    let library_s = start.elapsed().as_secs_f64();
    // The lean text is the bindings' own work: outside the library's time.
    let lean = run.json_lean(elapsed_s).map_err(|e| Failure::Solve(e.into()))?;
    let t_lean = std::time::Instant::now();
    drop(run); // freeing the fit's matrices is part of the library's time
    Ok((json, lean, notes, library_s + t_lean.elapsed().as_secs_f64()))
}

/// Estimate the loads of one shape: (the JSON of `rodload estimate`, its notes, the time in
/// the library \[s\]). The GIL is released during the estimate.
#[pyfunction]
#[pyo3(signature = (points, scenario, options, s_m=None))]
fn estimate(
    py: Python<'_>,
    points: PyReadonlyArray2<'_, f64>,
    scenario: &PyScenario,
    options: &PyOptions,
    s_m: Option<PyReadonlyArray1<'_, f64>>,
) -> PyResult<Estimated> {
    let p = points_of(py, &points, "points")?;
    let arc: Option<Vec<f64>> = s_m.map(|a| a.as_array().to_vec());
    let (s, o) = (scenario.inner.clone(), options.inner.clone());
    py.detach(move || run_one(&s, p, arc.as_deref(), "points", &o)).map_err(|f| f.into_py(py))
}

/// Estimate many shapes on every core (rayon), the GIL released; the first failure (by
/// index) is raised, its message prefixed with `points[i]`.
#[pyfunction]
#[pyo3(signature = (points, scenario, options, s_m=None))]
fn estimate_many(
    py: Python<'_>,
    points: Vec<PyReadonlyArray2<'_, f64>>,
    scenario: &PyScenario,
    options: &PyOptions,
    s_m: Option<Vec<Option<PyReadonlyArray1<'_, f64>>>>,
) -> PyResult<Vec<Estimated>> {
    let all = points
        .iter()
        .enumerate()
        .map(|(i, a)| points_of(py, a, &format!("points[{i}]")))
        .collect::<PyResult<Vec<_>>>()?;
    let mut arcs: Vec<Option<Vec<f64>>> = match s_m {
        Some(v) if v.len() != all.len() => {
            let e = anyhow::anyhow!("s_m: {} arrays for {} shapes; give one per shape (or None)", v.len(), all.len());
            return Err(input_error(py, &e));
        }
        Some(v) => v.into_iter().map(|a| a.map(|a| a.as_array().to_vec())).collect(),
        None => Vec::new(),
    };
    arcs.resize(all.len(), None);
    let (s, o) = (scenario.inner.clone(), options.inner.clone());
    let results: Vec<_> = py.detach(move || {
        all.into_par_iter()
            .zip(arcs)
            .enumerate()
            .map(|(i, (p, arc))| run_one(&s, p, arc.as_deref(), &format!("points[{i}]"), &o))
            .collect()
    });
    results.into_iter().map(|r| r.map_err(|f| f.into_py(py))).collect()
}

/// The library's own time per estimate of `points` \[s\], `repeats` times, without Python
/// (the baseline of benches/python_overhead.py): `rodload::api::estimate` alone, and with its
/// JSON text.
#[pyfunction]
fn bench_library(
    py: Python<'_>,
    points: PyReadonlyArray2<'_, f64>,
    scenario: &PyScenario,
    options: &PyOptions,
    repeats: usize,
) -> PyResult<(Vec<f64>, Vec<f64>)> {
    let p = points_of(py, &points, "points")?;
    let (s, o) = (scenario.inner.clone(), options.inner.clone());
    py.detach(move || {
        let (mut solve, mut with_json) = (Vec::new(), Vec::new());
        for _ in 0..repeats {
            let t0 = std::time::Instant::now();
            let (run, _) = api::estimate(&s, p.clone(), "points", &o)?;
            solve.push(t0.elapsed().as_secs_f64());
            let json = run.json(0.0)?;
            drop(run);
            with_json.push(t0.elapsed().as_secs_f64());
            std::hint::black_box(json);
        }
        Ok((solve, with_json))
    })
    .map_err(|e: anyhow::Error| solve_error(py, &e))
}

/// The model keyword as the CLI's `--model`.
fn model_arg(py: Python<'_>, model: &str) -> PyResult<ModelArg> {
    match model {
        "auto" => Ok(ModelArg::Auto),
        "dirac" => Ok(ModelArg::Dirac),
        "fourier" => Ok(ModelArg::Fourier),
        other => {
            let e = anyhow::anyhow!("invalid model = {other:?}: give \"auto\", \"dirac\" or \"fourier\"");
            Err(input_error(py, &e))
        }
    }
}

/// `smooth_motion`'s value as the CLI's `--smooth-motion`.
fn motion_of(py: Python<'_>, motion: &str) -> PyResult<rodload::estimate::Motion> {
    use rodload::estimate::Motion;
    [Motion::RandomWalk, Motion::ConstantVelocity].into_iter().find(|m| m.name() == motion).ok_or_else(|| {
        let e = anyhow::anyhow!("invalid smooth_motion = {motion:?}: give \"random-walk\" or \"constant-velocity\"");
        input_error(py, &e)
    })
}

/// A tracker of one rod's loads over a sequence of frames (`rodload track`): built by
/// [`api::tracker`] from the CLI's flags, each frame written by
/// [`rodload::output::track_json_line`]. The Rust tracker sits behind a mutex taken with the
/// GIL released, so a second thread's update waits for the first without blocking Python.
#[pyclass(frozen, module = "rodload._native", name = "Tracker")]
struct PyTracker {
    inner: Mutex<rodload::estimate::Tracker>,
    /// The rod length L \[m\] (for the points' measured arc lengths).
    length_m: f64,
    /// The known noise per coordinate \[m\] (`noise_sd_m`), told with every frame.
    noise_sd_m: Option<f64>,
}

impl PyTracker {
    /// The tracker (a panic in an earlier update leaves it usable: at worst reset).
    fn lock(&self) -> std::sync::MutexGuard<'_, rodload::estimate::Tracker> {
        self.inner.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }
}

#[pymethods]
impl PyTracker {
    #[new]
    #[pyo3(signature = (scenario, model = "dirac", terms = None, alpha = 0.01, max_terms = 6,
        known_base = false, known_tip = false, keep_out_m = None, steps = 100, max_iterations = 20,
        cold = false, smooth_location_m = None, smooth_force_n = None, smooth_motion = "random-walk",
        noise_sd_m = None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        scenario: &PyScenario,
        model: &str,
        terms: Option<usize>,
        alpha: f64,
        max_terms: usize,
        known_base: bool,
        known_tip: bool,
        keep_out_m: Option<f64>,
        steps: usize,
        max_iterations: usize,
        cold: bool,
        smooth_location_m: Option<f64>,
        smooth_force_n: Option<f64>,
        smooth_motion: &str,
        noise_sd_m: Option<f64>,
    ) -> PyResult<Self> {
        let o = TrackerOptions {
            model: model_arg(py, model)?,
            terms: terms.map(Terms::Count),
            alpha,
            max_terms,
            known_base,
            known_tip,
            keep_out_m,
            steps,
            max_iterations,
            cold,
            smooth_location_m,
            smooth_force_n,
            smooth_motion: motion_of(py, smooth_motion)?,
            noise_sd_m,
        };
        let t = api::tracker(&scenario.inner, &o).map_err(|e| input_error(py, &e))?;
        Ok(Self { inner: Mutex::new(t), length_m: scenario.inner.rod.length_m, noise_sd_m })
    }

    /// Estimate the loads of the next frame, numbered `frame`: (the JSON line of
    /// `rodload track`, the time in the library \[s\]). The GIL is released. A refused frame
    /// raises (`InputError` for its points, `RodloadError` for a failed fit) and leaves the
    /// tracker as it was.
    #[pyo3(signature = (points, frame, s_m=None))]
    fn update(
        &self,
        py: Python<'_>,
        points: PyReadonlyArray2<'_, f64>,
        frame: u64,
        s_m: Option<PyReadonlyArray1<'_, f64>>,
    ) -> PyResult<(String, f64)> {
        let p = points_of(py, &points, "points")?;
        let arc: Option<Vec<f64>> = s_m.map(|a| a.as_array().to_vec());
        py.detach(|| {
            let start = std::time::Instant::now();
            let observed = api::observed_points(p, arc.as_deref(), self.length_m, "points")
                .and_then(|o| api::with_known_noise(o, self.noise_sd_m, self.length_m, "points"))
                .map_err(|e| Failure::Input(e.context(format!("frame {frame}"))))?;
            let mut tracker = self.lock();
            let t0 = std::time::Instant::now();
            let f = tracker.update_observed(observed).map_err(|e| {
                let input = !matches!(e, rodload::estimate::EstimateError::Solve(_));
                let e = anyhow::Error::from(e).context(format!("frame {frame}"));
                if input { Failure::Input(e) } else { Failure::Solve(e) }
            })?;
            drop(tracker);
            let json = rodload::output::track_json_line(frame, &f, t0.elapsed().as_secs_f64())
                .map_err(|e| Failure::Solve(e.into()))?;
            drop(f);
            Ok((json, start.elapsed().as_secs_f64()))
        })
        .map_err(|f: Failure| f.into_py(py))
    }

    /// Forget the last solution: the next frame is estimated cold (`cold_first`).
    fn reset(&self, py: Python<'_>) {
        py.detach(|| self.lock().reset());
    }
}

/// An (n, k) array of rows.
fn matrix<'py, const K: usize>(
    py: Python<'py>,
    rows: impl ExactSizeIterator<Item = [f64; K]>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let n = rows.len();
    let flat: Vec<f64> = rows.flatten().collect();
    let a = Array2::from_shape_vec((n, K), flat).map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    Ok(a.into_pyarray(py))
}

/// What `simulate` returns to the Python side.
type Simulated<'py> =
    (String, Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>, Vec<bool>, Vec<String>);

/// Solve a scenario (as `rodload simulate`): (truth.json's text, the shape as shape.csv's 14
/// columns, the observed points (N, 3), behind them `nominal_s_m, s_m, x_m, y_m, z_m` (N, 5),
/// which are outliers, warnings). `frame`: frame k of a scenario with `[motion]` (as
/// `simulate` writes it to frames.csv: the motion at k, the observation seed + k). The GIL is
/// released during the solve.
#[pyfunction]
#[pyo3(signature = (scenario, frame=None))]
fn simulate<'py>(py: Python<'py>, scenario: &PyScenario, frame: Option<usize>) -> PyResult<Simulated<'py>> {
    let label = scenario.label.clone();
    let s = match (frame, scenario.inner.motion.as_ref()) {
        (None, _) => scenario.inner.clone(),
        (Some(_), None) => {
            let e = anyhow::anyhow!("{label}: frame: the scenario has no [motion], so no frames");
            return Err(input_error(py, &e));
        }
        (Some(f), Some(m)) if f >= m.frames => {
            let e = anyhow::anyhow!("{label}: frame = {f}: the scenario's [motion] has frames 0..={}", m.frames - 1);
            return Err(input_error(py, &e));
        }
        (Some(f), Some(_)) => Arc::new(scenario.inner.at_frame(f).map_err(|e| input_error(py, &e.into()))?),
    };
    let label = frame.map_or(label.clone(), |f| format!("frame {f} of {label}"));
    let (gt, json, warnings) = py
        .detach(move || -> anyhow::Result<_> {
            let (gt, warnings) = api::simulate(&s, &label)?;
            let json = rodload::output::truth_json(&s, &gt)?;
            Ok((gt, json, warnings))
        })
        .map_err(|e| solve_error(py, &e))?;
    let shape = matrix(
        py,
        gt.shape.iter().map(|st| {
            let q = rodload::math::so3::matrix_to_quat(&st.r);
            let (p, n, m) = (st.p_m, st.n_n, st.m_nm);
            [st.s_m, p.x, p.y, p.z, n.x, n.y, n.z, m.x, m.y, m.z, q[0], q[1], q[2], q[3]]
        }),
    )?;
    let o = &gt.observation;
    let points = matrix(py, o.points_m.iter().map(|p| [p.x, p.y, p.z]))?;
    let behind = matrix(
        py,
        (0..o.points_m.len()).map(|i| {
            let c = o.clean_m[i];
            [o.nominal_s_m[i], o.true_s_m[i], c.x, c.y, c.z]
        }),
    )?;
    Ok((json, shape, points, behind, o.outlier.clone(), warnings))
}

/// The (N, 3) points \[m\] and their (N,) arc lengths from the clamp \[m\].
type PointsWithArc<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<f64>>);

/// One photograph: an (H, W, 3) uint8 RGB array or an image path.
fn image_of(py: Python<'_>, image: &Bound<'_, PyAny>) -> PyResult<image::RgbImage> {
    if let Ok(path) = image.extract::<PathBuf>() {
        return rodload::commands::extract::read_image(&path).map_err(|e| input_error(py, &e));
    }
    let a: PyReadonlyArray3<'_, u8> = image.extract().map_err(|_| {
        input_error(py, &anyhow::anyhow!("image: give an (H, W, 3) uint8 RGB array or the path of a PNG or JPEG"))
    })?;
    let shape = a.shape();
    if shape[2] != 3 {
        let e =
            anyhow::anyhow!("image: shape ({}, {}, {}); expected (H, W, 3) RGB, uint8", shape[0], shape[1], shape[2]);
        return Err(input_error(py, &e));
    }
    let bytes: Vec<u8> = a.as_array().iter().copied().collect();
    image::RgbImage::from_raw(shape[1] as u32, shape[0] as u32, bytes)
        .ok_or_else(|| input_error(py, &anyhow::anyhow!("image: its pixels do not match its shape")))
}

/// Extract the rod's points from a photograph, or two views of it (as `rodload extract`, its
/// default options but the method): the images ((H, W, 3) uint8 RGB arrays or image paths),
/// their camera files, the scenario (rod length, diameter, clamp), `normal` or `window` → the
/// (N, 3) points \[m\], clamp to tip, and each one's arc length from the clamp \[m\]. The GIL
/// is released.
#[pyfunction]
fn extract<'py>(
    py: Python<'py>,
    images: Vec<Bound<'py, PyAny>>,
    cameras: Vec<PathBuf>,
    scenario: &PyScenario,
    method: &str,
) -> PyResult<PointsWithArc<'py>> {
    let method = match method {
        "normal" => rodload::cli::MethodArg::Normal,
        "window" => rodload::cli::MethodArg::Window,
        m => return Err(input_error(py, &anyhow::anyhow!("method: `{m}`; expected \"normal\" or \"window\""))),
    };
    if images.len() != cameras.len() || !(1..=2).contains(&images.len()) {
        let e = anyhow::anyhow!(
            "{} images and {} cameras: give one photograph and its camera, or two views and their two cameras",
            images.len(),
            cameras.len()
        );
        return Err(input_error(py, &e));
    }
    if images.len() == 2 && method == rodload::cli::MethodArg::Window {
        let e = anyhow::anyhow!("method \"window\" with two views: two views are triangulated from the normal method");
        return Err(input_error(py, &e));
    }
    let imgs = images.iter().map(|i| image_of(py, i)).collect::<PyResult<Vec<_>>>()?;
    let s = scenario.inner.clone();
    let ex = py
        .detach(move || -> anyhow::Result<rodload::camera::Extraction> {
            let files =
                cameras.iter().map(|c| rodload::camera::CameraFile::from_path(c)).collect::<Result<Vec<_>, _>>()?;
            let args = rodload::cli::ExtractArgs {
                image: vec![],
                camera: cameras.clone(),
                rod: PathBuf::new(),
                out: PathBuf::new(),
                method,
                colour: None,
                plane_normal: None,
                points: None,
                max_gap_px: None,
                debug: None,
            };
            let opts = rodload::commands::extract::options(&args, &files[0])?;
            let rod = rodload::commands::extract::rod_geometry(&s);
            let ex = if imgs.len() == 2 {
                rodload::camera::extract_two_views(
                    [&imgs[0], &imgs[1]],
                    [&files[0].camera, &files[1].camera],
                    &rod,
                    &opts,
                )
            } else {
                rodload::camera::extract(&imgs[0], &files[0].camera, &rod, &opts)
            };
            ex.map_err(|e| anyhow::Error::from(e).context("extracting the rod from the image"))
        })
        .map_err(|e| input_error(py, &e))?;
    Ok((matrix(py, ex.points_m.iter().map(|p| [p.x, p.y, p.z]))?, ex.s_m.into_pyarray(py)))
}

/// The extension module.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyScenario>()?;
    m.add_class::<PyOptions>()?;
    m.add_class::<PyTracker>()?;
    m.add_function(wrap_pyfunction!(estimate, m)?)?;
    m.add_function(wrap_pyfunction!(estimate_many, m)?)?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(extract, m)?)?;
    m.add_function(wrap_pyfunction!(bench_library, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
