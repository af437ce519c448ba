//! `import iisph`: the simulator from Python. One class, [`Simulation`], over the seq,
//! rayon and GPU backends of the `iisph` command line (the same `Solver`), with numpy
//! arrays in scene order and the command line's one-line error messages as exceptions.

use glam::Vec3;
use iisph_core::checkpoint::Checkpoint;
use iisph_core::io::{Fields, Wanted};
use iisph_core::scene::{Scene, BUNDLED};
use iisph_solver::{Backend, FrameRenderer, Solver, SolverError};
use iisph_solver::{ColorBy, RenderSettings, Style};
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::{PyException, PyFileNotFoundError, PyOSError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};

pyo3::create_exception!(
    iisph,
    SimulationError,
    PyException,
    "The simulation failed: NaN or a blow-up (the message names the step and the particle). \
     The state of the last good step is kept."
);
pyo3::create_exception!(
    iisph,
    GpuUnavailableError,
    PyException,
    "backend=\"gpu\" or rendering found no usable GPU adapter (lavapipe counts: apt-get install mesa-vulkan-drivers)."
);

fn py_err(e: SolverError) -> PyErr {
    let msg = e.to_string();
    match e {
        SolverError::Core(iisph_core::Error::Simulation(_)) => SimulationError::new_err(msg),
        SolverError::Gpu(iisph_solver::gpu::Error::Readback(_)) => SimulationError::new_err(msg),
        SolverError::NoGpu(_) | SolverError::Gpu(iisph_solver::gpu::Error::NoAdapter(_) | iisph_solver::gpu::Error::Device { .. }) => {
            GpuUnavailableError::new_err(msg)
        }
        SolverError::Core(iisph_core::Error::Io { .. }) => PyOSError::new_err(msg),
        _ => PyValueError::new_err(msg),
    }
}

/// A scene override value as the TOML text `--set KEY=VALUE` takes.
fn override_text(key: &str, v: &Bound<'_, PyAny>) -> PyResult<String> {
    if v.is_instance_of::<PyBool>() {
        return Ok(if v.extract::<bool>()? { "true" } else { "false" }.into());
    }
    if v.is_instance_of::<PyInt>() || v.is_instance_of::<PyFloat>() {
        return Ok(v.str()?.to_string());
    }
    if v.is_instance_of::<PyString>() {
        return v.extract::<String>();
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let items = v.try_iter()?.map(|item| override_text(key, &item?)).collect::<PyResult<Vec<_>>>()?;
        return Ok(format!("[{}]", items.join(", ")));
    }
    Err(PyValueError::new_err(format!("overrides[{key:?}]: expected a number, bool, string or list, got {}", v.get_type().name()?)))
}

fn vec3s(a: &PyReadonlyArray2<'_, f32>) -> Vec<Vec3> {
    let s = a.as_array();
    s.outer_iter().map(|r| Vec3::new(r[0], r[1], r[2])).collect()
}

fn array_n3<'py>(py: Python<'py>, v: &[Vec3]) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let flat: Vec<f32> = v.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
    PyArray1::from_vec(py, flat).reshape([v.len(), 3])
}

/// `surface_mesh`'s (vertices, triangles).
type Mesh<'py> = (Bound<'py, PyArray2<f32>>, Bound<'py, PyArray2<u32>>);

/// A running simulation of one scene.
///
/// ``Simulation(scene="breaking_dam", backend="auto", overrides=None)``: ``scene`` is a
/// scene file (str or path) or a bundled scene name (see ``iisph.scenes()``); ``backend``
/// is ``"seq"``, ``"rayon"``, ``"gpu"`` or ``"auto"`` (a hardware GPU if there is one,
/// else rayon); ``overrides`` maps scene keys to values, as ``iisph run --set`` does,
/// e.g. ``{"simulation.time_step": 0.002}``. Arrays are in scene order (index = the
/// particle's id in the scene's initial order), float32.
#[pyclass(module = "iisph")]
struct Simulation {
    solver: Solver,
    renderer: Option<(RenderSettings, FrameRenderer)>,
    /// The scene's `[[probe]]` gauges.
    probes: iisph_core::probes::Probes,
}

#[pymethods]
impl Simulation {
    #[new]
    #[pyo3(signature = (scene = "breaking_dam".into(), backend = "auto", overrides = None))]
    fn new(py: Python<'_>, scene: std::path::PathBuf, backend: &str, overrides: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let backend: Backend = backend.parse().map_err(PyValueError::new_err)?;
        let name = scene.to_string_lossy().into_owned();
        let looks_like_path = name.ends_with(".toml") || name.contains(std::path::MAIN_SEPARATOR) || name.contains('/');
        if looks_like_path && !scene.is_file() {
            return Err(PyFileNotFoundError::new_err(format!("scene file `{name}` does not exist")));
        }
        let mut o = Vec::new();
        if let Some(d) = overrides {
            for (k, v) in d.iter() {
                let key: String = k.extract().map_err(|_| {
                    PyValueError::new_err(format!(
                        "overrides: keys must be strings, got {}",
                        k.repr().map(|r| r.to_string()).unwrap_or_default()
                    ))
                })?;
                o.push((key.clone(), override_text(&key, &v)?));
            }
        }
        let scene = Scene::load(&name, &o).map_err(|e| py_err(e.into()))?;
        let (solver, note) = py.detach(|| Solver::new(backend, scene)).map_err(py_err)?;
        if let Some(note) = note {
            py.import("warnings")?.call_method1("warn", (format!("iisph: backend=\"auto\": {note}"),))?;
        }
        let probes = iisph_core::probes::Probes::new(solver.scene());
        Ok(Self { solver, renderer: None, probes })
    }

    /// Continues a run from a checkpoint file (``iisph run --checkpoint-every`` writes
    /// them, and so does ``save_checkpoint``). A seq or rayon run resumed from a seq or
    /// rayon checkpoint is bitwise the uninterrupted run.
    #[staticmethod]
    #[pyo3(signature = (path, backend = "auto"))]
    fn from_checkpoint(py: Python<'_>, path: std::path::PathBuf, backend: &str) -> PyResult<Self> {
        let backend: Backend = backend.parse().map_err(PyValueError::new_err)?;
        if !path.is_file() {
            return Err(PyFileNotFoundError::new_err(format!("checkpoint `{}` does not exist", path.display())));
        }
        let ck = Checkpoint::read(&path).map_err(|e| py_err(e.into()))?;
        let (solver, note) = py.detach(|| Solver::from_checkpoint(backend, ck)).map_err(py_err)?;
        if let Some(note) = note {
            py.import("warnings")?.call_method1("warn", (format!("iisph: backend=\"auto\": {note}"),))?;
        }
        let probes = iisph_core::probes::Probes::new(solver.scene());
        Ok(Self { solver, renderer: None, probes })
    }

    /// Writes the whole state to a checkpoint file, atomically (the CLI's format).
    fn save_checkpoint(&self, path: std::path::PathBuf) -> PyResult<()> {
        let ck = self.solver.checkpoint().map_err(py_err)?;
        ck.write(&path).map_err(|e| py_err(e.into()))
    }

    /// Advances ``n`` time steps with the GIL released. Ctrl-C (KeyboardInterrupt)
    /// stops after the step in progress, leaving a consistent state. Raises
    /// ``SimulationError`` on a blow-up, keeping the last good state (CPU backends).
    #[pyo3(signature = (n = 1))]
    fn step(&mut self, py: Python<'_>, n: i64) -> PyResult<()> {
        if n < 0 {
            return Err(PyValueError::new_err(format!("step(n): n must be at least 0, got {n}")));
        }
        for _ in 0..n {
            let solver = &mut self.solver;
            py.detach(|| solver.step()).map_err(py_err)?;
            py.check_signals()?;
        }
        Ok(())
    }

    /// Steps until simulated time `t` (s), the last step shortened to end there exactly
    /// (as `iisph run --until` does); returns the number of steps taken.
    fn advance_to(&mut self, py: Python<'_>, t: f64) -> PyResult<u64> {
        if !t.is_finite() {
            return Err(PyValueError::new_err(format!("advance_to(t): t must be a finite time in seconds, got {t}")));
        }
        if t < self.solver.time() {
            return Err(PyValueError::new_err(format!("advance_to(t): t = {t} s is before the current time {} s", self.solver.time())));
        }
        let mut taken = 0;
        while self.solver.time() < t {
            let solver = &mut self.solver;
            py.detach(|| solver.step_until(t)).map_err(py_err)?;
            taken += 1;
            py.check_signals()?;
        }
        Ok(taken)
    }

    /// Fluid positions, (N, 3) float32, m.
    #[getter]
    fn positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        array_n3(py, &self.fields(Wanted::X)?.x)
    }

    /// Setting the positions keeps the velocities (and the pressures, as the next step's
    /// warm start); the particles are re-sorted and their densities recomputed.
    #[setter]
    fn set_positions(&mut self, value: &Bound<'_, PyAny>) -> PyResult<()> {
        let x = self.checked_n3("positions", value)?;
        self.solver.set_positions(&x).map_err(py_err)
    }

    /// Fluid velocities, (N, 3) float32, m/s.
    #[getter]
    fn velocities<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        array_n3(py, &self.fields(Wanted::V)?.v)
    }

    /// Setting the velocities writes them alone: nothing moves, nothing is recomputed.
    #[setter]
    fn set_velocities(&mut self, value: &Bound<'_, PyAny>) -> PyResult<()> {
        let v = self.checked_n3("velocities", value)?;
        self.solver.set_velocities(&v).map_err(py_err)
    }

    /// Fluid densities, (N,) float32, kg/m^3.
    #[getter]
    fn densities<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f32>>> {
        Ok(PyArray1::from_vec(py, self.fields(Wanted::RHO)?.rho))
    }

    /// Fluid pressures, (N,) float32, Pa.
    #[getter]
    fn pressures<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f32>>> {
        Ok(PyArray1::from_vec(py, self.fields(Wanted::P)?.p))
    }

    /// The last step's statistics: step, time, iterations, solver_error (the solver's
    /// estimate), avg_density_error and max_density_error (measured), max_speed,
    /// escaped (outside the box now), breached (in a wall's core: 0 after an
    /// accepted step while the steps are checked), lost (removed so far), hit_max_iterations,
    /// physics_ms, time_step (the step's own), rejected (attempts of the step rejected by
    /// the step checks and retaken with half the step).
    #[getter]
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = self.solver.last_stats();
        let d = PyDict::new(py);
        d.set_item("step", s.step)?;
        d.set_item("time", self.solver.time())?;
        d.set_item("iterations", s.iterations)?;
        d.set_item("solver_error", s.solver_error)?;
        d.set_item("avg_density_error", s.avg_density_error)?;
        d.set_item("max_density_error", s.max_density_error)?;
        d.set_item("max_speed", s.max_speed)?;
        d.set_item("escaped", s.escaped)?;
        d.set_item("breached", s.breached)?;
        d.set_item("lost", s.lost)?;
        d.set_item("drained", s.drained)?;
        d.set_item("hit_max_iterations", s.hit_max_iterations)?;
        d.set_item("physics_ms", s.physics_ms)?;
        d.set_item("time_step", s.dt)?;
        d.set_item("rejected", s.rejected)?;
        Ok(d)
    }

    /// The scene's probes (its ``[[probe]]`` sections) read off the current state, by
    /// column: metres for ``level`` and ``front``, Pa for ``pressure``, N and N m for the
    /// components of ``force`` (``NAME_pressure_x``, ...; the columns of ``iisph run``'s
    /// probes.csv, whose force probes are means over the steps between samples: these are
    /// the current step's values). Empty for a scene without probes.
    fn probes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        if self.probes.is_empty() {
            return Ok(d);
        }
        // The particles in the simulation (as iisph run samples them).
        let (f, _) = self.solver.live_fields().map_err(py_err)?;
        let boundary_p = self.solver.boundary_pressures().map_err(py_err)?;
        let state = iisph_core::probes::State {
            time: self.solver.time(),
            x: &f.x,
            v: &f.v,
            rho: &f.rho,
            p: &f.p,
            boundary_p: &boundary_p,
            integrated: self.solver.integrated(),
        };
        for (name, v) in self.probes.names().iter().zip(self.probes.sample(&state)) {
            d.set_item(name, v)?;
        }
        Ok(d)
    }

    /// The scene's rigid bodies (its ``[obstacle.body]`` tables) now, by column as ``iisph
    /// run`` writes them to bodies.csv: ``obstacle.N.x`` ... the centre of mass (m), the
    /// rotation (2D ``angle`` in degrees, 3D the quaternion ``qw qx qy qz``), the velocity
    /// (m/s) and angular velocity (degrees/s), and the fluid's force (N; 2D N/m) and torque
    /// about the centre of mass averaged over the steps since the previous ``bodies()``
    /// call (each step weighted by its length). Empty for a scene without bodies.
    fn bodies<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let scene = self.solver.scene();
        let values = self.solver.bodies().iter().flat_map(|b| b.values(scene.is_planar())).collect::<Vec<_>>();
        for (name, v) in iisph_core::bodies::columns(scene).iter().zip(values) {
            d.set_item(name, v)?;
        }
        self.solver.mark_bodies();
        Ok(d)
    }

    /// The fluid's surface mesh now (splashsurf_lib's marching cubes, as ``iisph run
    /// --mesh-every`` writes it): ``(vertices, triangles)``, float32 (V, 3) in metres and
    /// uint32 (T, 3) vertex indices, outward. The settings default from the scene (particle
    /// radius half a spacing, support radius two spacings, cubes of 0.75 particle radii,
    /// iso 0.6, 25 smoothing iterations of the vertices and 10 of the normals, which the
    /// OBJ files carry and this leaves out; ``smoothing_iters=0`` gives the raw
    /// marching-cubes surface); a 2D scene raises ValueError.
    #[pyo3(signature = (cube_size = None, support_radius = None, particle_radius = None, iso = None, smoothing_iters = None, normal_smoothing_iters = None))]
    #[allow(clippy::too_many_arguments)]
    fn surface_mesh<'py>(
        &self,
        py: Python<'py>,
        cube_size: Option<f32>,
        support_radius: Option<f32>,
        particle_radius: Option<f32>,
        iso: Option<f32>,
        smoothing_iters: Option<u32>,
        normal_smoothing_iters: Option<u32>,
    ) -> PyResult<Mesh<'py>> {
        let core = |e: iisph_core::Error| py_err(e.into());
        let settings = iisph_core::mesh::MeshSettings::for_scene(self.solver.scene())
            .and_then(|d| d.overridden([particle_radius, support_radius, cube_size], iso, [smoothing_iters, normal_smoothing_iters]))
            .map_err(core)?;
        let x = self.fields(Wanted::X)?.x;
        let mesh = py.detach(|| iisph_core::mesh::reconstruct(&x, &settings)).map_err(core)?;
        let (nv, nt) = (mesh.vertices.len(), mesh.triangles.len());
        let vertices = PyArray1::from_vec(py, mesh.vertices.into_iter().flatten().collect()).reshape([nv, 3])?;
        let triangles = PyArray1::from_vec(py, mesh.triangles.into_iter().flatten().collect()).reshape([nt, 3])?;
        Ok((vertices, triangles))
    }

    /// Simulated time, s.
    #[getter]
    fn time(&self) -> f64 {
        self.solver.time()
    }

    /// Steps completed.
    #[getter]
    fn steps(&self) -> u64 {
        self.solver.steps()
    }

    /// The particles the arrays hold (the capacity: the initial fluid and every particle
    /// the scene's emitters will deliver).
    #[getter]
    fn fluid_count(&self) -> usize {
        self.solver.fluid_count()
    }

    /// The particles born so far: ids below it are (or were) fluid, the rest wait, unborn,
    /// under the grid.
    #[getter]
    fn born_count(&self) -> usize {
        self.solver.born_count()
    }

    /// Which particles are in the simulation now, (N,) bool: born, and neither lost nor
    /// drained.
    fn live<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, numpy::PyArray1<bool>>> {
        let x = self.fields(Wanted::X)?.x;
        Ok(numpy::PyArray1::from_vec(py, self.solver.live(&x).map_err(py_err)?))
    }

    #[getter]
    fn boundary_count(&self) -> usize {
        self.solver.boundary_count()
    }

    /// "seq", "rayon" or "gpu".
    #[getter]
    fn backend(&self) -> &'static str {
        self.solver.backend_name()
    }

    /// The GPU adapter's name, or None on the CPU backends.
    #[getter]
    fn adapter(&self) -> Option<String> {
        self.solver.adapter()
    }

    /// The scene's name.
    #[getter]
    fn scene(&self) -> String {
        self.solver.scene().name.clone()
    }

    /// Bytes of memory the solver allocated (GPU memory on the GPU backend).
    #[getter]
    fn memory_bytes(&self) -> usize {
        self.solver.memory_bytes()
    }

    /// Hash of the positions and velocities in scene order: the ``state_hash`` of the
    /// command line's summary.json.
    fn state_hash(&self) -> PyResult<String> {
        self.solver.state_hash().map_err(py_err)
    }

    /// Writes the fluid as binary PLY (as ``iisph run --ply-every``).
    fn write_ply(&self, path: std::path::PathBuf) -> PyResult<()> {
        self.solver.write_ply(&path).map_err(py_err)
    }

    /// Renders the image of the CLI's ``--png-every`` to a PNG file and returns the render
    /// time in ms. ``style`` is ``"spheres"`` (billboards coloured by ``color``,
    /// ``"speed"``, ``"pressure"``, ``"density-error"`` or ``"vorticity"``; no colour bar)
    /// or ``"water"`` (the shaded free surface); the
    /// container (floor, walls, obstacles) is drawn unless ``show_container=False``.
    #[pyo3(signature = (path, color = "speed", show_boundary = false, width = 960, height = 540, show_container = true, style = "spheres"))]
    #[allow(clippy::too_many_arguments)] // the Python keyword arguments, one each
    fn render(
        &mut self,
        py: Python<'_>,
        path: std::path::PathBuf,
        color: &str,
        show_boundary: bool,
        width: u32,
        height: u32,
        show_container: bool,
        style: &str,
    ) -> PyResult<f64> {
        let color_by: ColorBy = color.parse().map_err(PyValueError::new_err)?;
        let style: Style = style.parse().map_err(PyValueError::new_err)?;
        let settings = RenderSettings { width, height, style, color_by, range: None, show_boundary, show_container, ..Default::default() };
        if self.renderer.as_ref().is_none_or(|(s, _)| *s != settings) {
            self.renderer = Some((settings, FrameRenderer::new(&self.solver, settings).map_err(py_err)?));
        }
        let (solver, (_, r)) = (&self.solver, self.renderer.as_mut().expect("made above"));
        py.detach(|| r.save_png(solver, &path)).map_err(py_err)
    }

    fn __repr__(&self) -> String {
        format!(
            "iisph.Simulation(scene={:?}, backend={:?}, fluid_count={}, steps={})",
            self.solver.scene().name,
            self.solver.backend_name(),
            self.solver.fluid_count(),
            self.solver.steps()
        )
    }
}

impl Simulation {
    fn fields(&self, wanted: Wanted) -> PyResult<Fields> {
        self.solver.fields_of(wanted).map_err(py_err)
    }

    /// A float32 (N, 3) array of this simulation's N, or a ValueError naming what is wrong.
    fn checked_n3(&self, what: &str, value: &Bound<'_, PyAny>) -> PyResult<Vec<Vec3>> {
        let n = self.solver.fluid_count();
        let a: PyReadonlyArray2<'_, f32> = value.extract().map_err(|_| {
            let dtype = value.getattr("dtype").and_then(|d| d.str()).map(|s| s.to_string()).unwrap_or_else(|_| "not an array".into());
            let shape = value.getattr("shape").and_then(|d| d.str()).map(|s| s.to_string()).unwrap_or_default();
            PyValueError::new_err(format!("{what} must be a float32 numpy array of shape ({n}, 3), got {dtype} {shape}"))
        })?;
        if a.shape() != [n, 3] {
            return Err(PyValueError::new_err(format!("{what} must have shape ({n}, 3), got {:?}", a.shape())));
        }
        Ok(vec3s(&a))
    }
}

/// The names of the bundled scenes.
#[pyfunction]
fn scenes() -> Vec<&'static str> {
    BUNDLED.iter().map(|(n, _)| *n).collect()
}

/// Implicit Incompressible SPH fluid simulation on the CPU and the GPU: the compiled
/// part of the `iisph` package, which re-exports it (python/iisph/__init__.py).
#[pymodule]
fn _iisph(m: &Bound<'_, PyModule>) -> PyResult<()> {
    // As the CLI does: no Mesa "XDG_RUNTIME_DIR is invalid" line on headless machines.
    // Import runs before this module has started any thread.
    iisph_solver::gpu::default_xdg_runtime_dir();
    m.add_class::<Simulation>()?;
    m.add_function(wrap_pyfunction!(scenes, m)?)?;
    m.add("SimulationError", m.py().get_type::<SimulationError>())?;
    m.add("GpuUnavailableError", m.py().get_type::<GpuUnavailableError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
