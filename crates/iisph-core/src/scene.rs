//! Scenes: the TOML schema (documented in `scenes/README.md`), loading with overrides,
//! validation, and the particle set-up a scene describes.
//!
//! A scene is data: lengths in metres, times in seconds, densities in kg/m^3. Unknown keys
//! are refused, so a typo never silently falls back to a default.

use crate::grid::GridGeometry;
use crate::Error;
use glam::Vec3;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The scenes bundled into the library, by name, with their TOML text.
pub const BUNDLED: &[(&str, &str)] = &[
    ("breaking_dam", include_str!("../../../scenes/breaking_dam.toml")),
    ("simple", include_str!("../../../scenes/simple.toml")),
    ("two_blocks", include_str!("../../../scenes/two_blocks.toml")),
    ("gallery", include_str!("../../../scenes/gallery.toml")),
    ("hydrostatic", include_str!("../../../scenes/hydrostatic.toml")),
    ("dam_break_mm", include_str!("../../../scenes/dam_break_mm.toml")),
    ("dam_break_mm_2d", include_str!("../../../scenes/dam_break_mm_2d.toml")),
    ("hydrostatic_2d", include_str!("../../../scenes/hydrostatic_2d.toml")),
    ("dam_break_pressure_2d", include_str!("../../../scenes/dam_break_pressure_2d.toml")),
];

/// The scene `iisph run` uses when none is named.
pub const DEFAULT_SCENE: &str = "breaking_dam";

/// Support radius in particle spacings (h = 2 * spacing, about 30 neighbours in 3D).
pub const SUPPORT_PER_SPACING: f32 = 2.0;

/// Most particles a scene may create (fluid plus boundary); more is refused before any
/// allocation.
pub const MAX_PARTICLES: u64 = 1 << 28;

/// A whole scene file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Name used in output; defaults to the file stem or bundled name.
    #[serde(default)]
    pub name: String,
    /// Free text.
    #[serde(default)]
    pub description: String,
    pub simulation: SimulationSettings,
    #[serde(default)]
    pub solver: SolverSettings,
    pub domain: Domain,
    /// Fluid blocks (`[[fluid]]`).
    #[serde(default, rename = "fluid")]
    pub fluids: Vec<FluidBlock>,
    /// Obstacles made of boundary particles (`[[obstacle]]`).
    #[serde(default, rename = "obstacle")]
    pub obstacles: Vec<Obstacle>,
    /// Probes sampled into `probes.csv` (`[[probe]]`, see [`crate::probes`]).
    #[serde(default, rename = "probe", skip_serializing_if = "Vec::is_empty")]
    pub probes: Vec<ProbeSpec>,
    #[serde(default)]
    pub camera: Camera,
}

/// `[simulation]`: resolution, time and material.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimulationSettings {
    /// 3, or 2 for a scene in the x-y plane: every vector of the file then has two
    /// components, the particles sit at z = 0, the kernel is normalised in 2D, the grid is
    /// one cell deep and the walls and obstacles are lines of particles (no side walls).
    /// Masses and forces are then per metre of depth, densities and pressures as in 3D.
    #[serde(default = "three")]
    pub dimensions: u32,
    /// Particle spacing in metres (the support radius is twice this).
    pub spacing: f32,
    /// Time step in seconds.
    pub time_step: f32,
    /// Frames to simulate (ignored when `end_time` is set).
    #[serde(default = "default_frames")]
    pub frames: u32,
    /// Time steps per frame (statistics and output are per frame). A frame is
    /// `steps_per_frame * time_step` seconds of simulated time ([`Scene::frame_interval`]);
    /// with `adaptive_time_step` a frame takes as many steps as it needs, the last one
    /// shortened so that the frame ends at exactly that time.
    #[serde(default = "one")]
    pub steps_per_frame: u32,
    /// Simulated time to run to, s: the run takes `ceil(end_time / frame_interval)` frames,
    /// the last one ending at exactly `end_time` (its last step shortened when needed), with
    /// fixed and adaptive time steps alike. Unset: `frames` decides.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub end_time: Option<f64>,
    /// Multiplies every length of the geometry (domain, fluid blocks, obstacles, camera),
    /// not the spacing: particle counts grow as `scale^3` (2D: `scale^2`). This is the thesis's knob for
    /// sweeping a scene from 4 000 to 200 000 particles.
    #[serde(default = "one_f")]
    pub scale: f32,
    /// Gravity in m/s^2.
    #[serde(default = "default_gravity")]
    pub gravity: [f32; 3],
    /// Rest density in kg/m^3.
    #[serde(default = "default_rest_density")]
    pub rest_density: f32,
    /// The stabilising viscosity, m^2/s: an artificial kinematic viscosity in the
    /// fluid-fluid Laplacian term ([`crate::passes`], `viscous_acceleration`), there to
    /// damp the particle noise of a coarse resolution, not a property of the fluid (the
    /// default 0.001 is a thousand times water's). 0 disables it. Until session 7 this
    /// was `viscosity`.
    #[serde(default = "default_viscosity")]
    pub artificial_viscosity: f32,
    /// The fluid's physical (laminar) kinematic viscosity, m^2/s (water: 1e-6), added to
    /// the artificial one in the same term; default 0. The SPH Laplacian delivers 0.70 of
    /// it for a shear flow on the h = 2 spacings lattice (tested).
    #[serde(default)]
    pub laminar_viscosity: f32,
    /// Adapt the time step every step (see [`crate::timestep::adapt_time_step`]);
    /// `time_step` is then the first step, and the steps stay within `min_time_step` and
    /// `max_time_step`.
    #[serde(default)]
    pub adaptive_time_step: bool,
    /// CFL number of the adaptive step: dt <= cfl * spacing / v_max (0.2 is
    /// SPlisHSPlasH's 0.5 * 0.4 of the particle diameter).
    #[serde(default = "default_cfl")]
    pub cfl: f32,
    /// The smallest adaptive step, s; no step is shorter, not even one retaken after a
    /// rejection ([`crate::timestep`]; for a fixed step the floor of the retakes is the
    /// smaller of this and `time_step / 16`).
    #[serde(default = "default_min_time_step")]
    pub min_time_step: f32,
    /// The largest adaptive step, s (default: `time_step`); at most a frame
    /// (`steps_per_frame * time_step`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_time_step: Option<f32>,
    /// The largest fluid speed a step may produce, m/s; a step past it is rejected and
    /// retaken with half the step ([`crate::timestep`]). Default: 10 times
    /// `sqrt(2 |g| H)` plus the largest initial speed, `H` the domain's extent along
    /// gravity, and at least 1 m/s: a net for garbage velocities (impact jets reach 1.5-4.0
    /// `sqrt(2 |g| H)` in the bundled scenes, [`SPEED_LIMIT_FACTOR`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed_limit: Option<f32>,
    /// How often a rejected step is retaken with half the step before the run fails
    /// ([`crate::timestep`]); 0 fails at the first rejection (to see where a method fails
    /// by itself, as the WCSPH stability test does). At most 20.
    #[serde(default = "default_max_retakes")]
    pub max_retakes: u32,
    /// Judge every step ([`crate::timestep`]; default true). false leaves only the
    /// failures a step cannot survive (a NaN, a move of more than the support radius) and
    /// never retakes: the stability study's setting, which measures a method by itself.
    #[serde(default = "yes")]
    pub check_steps: bool,
}

/// Which pressure solver.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Implicit incompressible SPH (Ihmsen et al. 2014).
    #[default]
    Iisph,
    /// Weakly compressible SPH with the Tait equation (Becker and Teschner 2007).
    Wcsph,
}

/// Retakes of one step (each with half the step of the one before) before the run fails:
/// the default of `simulation.max_retakes`.
pub const MAX_RETAKES: u32 = 5;

/// The default speed limit is this many times `sqrt(2 |g| H)` (see
/// [`Scene::speed_limit`]; the rule is [`crate::timestep`]'s): a net for garbage velocities, not a bound on physical jets.
/// Impacts make thin jets well past the free-fall speed: measured at the scenes' own
/// settings to 1.2 s, the largest speeds are 1.5 (dam_break_mm_2d, the run-up at the far
/// wall) to 4.0 (simple, the flat block's bottom edges on landing) times `sqrt(2 |g| H)`
/// (BENCHMARKS.md, "Time steps").
pub const SPEED_LIMIT_FACTOR: f32 = 10.0;

/// Where the boundary's pressure comes from in IISPH's pressure solve
/// ([`crate::passes`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum BoundaryPressure {
    /// Akinci et al. 2012 as SPlisHSPlasH runs it: a boundary sample pushes with the
    /// pressure of the fluid particle it meets (`p_b = p_i`, weight 1).
    #[default]
    Mirrored,
    /// Band et al. 2018: every boundary sample within reach of the fluid gets its own row
    /// of the pressure equation, and its pressure is solved with the fluid's.
    Solved,
    /// Adami et al. 2012: every boundary sample within reach of the fluid takes the fluid's
    /// pressure around it, extrapolated with the hydrostatic term, at each iteration.
    Extrapolated,
}

impl BoundaryPressure {
    pub fn name(self) -> &'static str {
        match self {
            BoundaryPressure::Mirrored => "mirrored",
            BoundaryPressure::Solved => "solved",
            BoundaryPressure::Extrapolated => "extrapolated",
        }
    }

    /// Whether the boundary pushes with the fluid's own pressure (no pressures of its own).
    pub fn is_mirrored(self) -> bool {
        self == BoundaryPressure::Mirrored
    }
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Method::Iisph => "iisph",
            Method::Wcsph => "wcsph",
        }
    }
}

/// `[solver]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolverSettings {
    /// `"iisph"` or `"wcsph"`.
    #[serde(default)]
    pub method: Method,
    /// IISPH: the average density error to reach, as a fraction (0.001 = 0.1 %).
    #[serde(default = "default_eta")]
    pub eta: f32,
    /// IISPH: fewest pressure iterations per step.
    #[serde(default = "default_min_iterations")]
    pub min_iterations: u32,
    /// IISPH: most pressure iterations per step.
    #[serde(default = "default_max_iterations")]
    pub max_iterations: u32,
    /// IISPH: relaxed Jacobi weight omega.
    #[serde(default = "default_omega")]
    pub omega: f32,
    /// IISPH: the boundary's pressure, `"mirrored"` (Akinci et al. 2012), `"solved"` (Band
    /// et al. 2018) or `"extrapolated"` (Adami et al. 2012).
    #[serde(default)]
    pub boundary_pressure: BoundaryPressure,
    /// WCSPH: speed of sound in m/s. Default: 10 * sqrt(2 g H), H the domain height, so the
    /// Mach number stays near 0.1 and compression near 1 %.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed_of_sound: Option<f32>,
    /// WCSPH: Tait exponent gamma.
    #[serde(default = "default_tait_exponent")]
    pub tait_exponent: f32,
}

impl Default for SolverSettings {
    fn default() -> Self {
        Self {
            method: Method::Iisph,
            eta: default_eta(),
            min_iterations: default_min_iterations(),
            max_iterations: default_max_iterations(),
            omega: default_omega(),
            boundary_pressure: BoundaryPressure::default(),
            speed_of_sound: None,
            tait_exponent: default_tait_exponent(),
        }
    }
}

/// `[domain]`: a box of static boundary particles, open at the top.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Domain {
    /// Inner lower corner (the fluid side of the floor and walls).
    pub min: [f32; 3],
    /// Inner upper corner; the walls end at `max[1]`. Particles leaving the box count as
    /// escaped.
    pub max: [f32; 3],
    /// Layers of boundary particles in each wall (1 to 4).
    #[serde(default = "default_wall_layers")]
    pub wall_layers: u32,
    /// Wall friction of the floor and walls: the kinematic viscosity nu_b (m^2/s) of the
    /// boundary viscosity term ([`crate::passes`], `viscous_acceleration`); 0 (default):
    /// slip walls.
    #[serde(default)]
    pub friction: f32,
}

/// `[[fluid]]`: a box of fluid particles on a cubic lattice.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FluidBlock {
    pub min: [f32; 3],
    pub max: [f32; 3],
    /// Initial velocity in m/s.
    #[serde(default)]
    pub velocity: [f32; 3],
}

/// `[[obstacle]]`: a box whose surface is lined with `wall_layers` of boundary particles.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Obstacle {
    pub min: [f32; 3],
    pub max: [f32; 3],
    /// Wall friction of the obstacle's faces, as `domain.friction`.
    #[serde(default)]
    pub friction: f32,
}

/// What a probe measures.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ProbeKind {
    /// The water depth above the floor at a horizontal position, m.
    Level,
    /// The pressure on a wall or obstacle face, averaged over a patch, Pa.
    Pressure,
    /// The leading edge of the fluid body along an axis, m.
    Front,
    /// The force and torque the fluid exerts on an obstacle or a wall, pressure and
    /// friction apart: N and N m (2D: per metre of depth).
    Force,
}

impl ProbeKind {
    pub fn name(self) -> &'static str {
        match self {
            ProbeKind::Level => "level",
            ProbeKind::Pressure => "pressure",
            ProbeKind::Front => "front",
            ProbeKind::Force => "force",
        }
    }
}

/// `[[probe]]`: a gauge sampled at frame ends into `probes.csv` ([`crate::probes`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProbeSpec {
    /// The column name in `probes.csv` (unique; letters, digits, `_`, `-`, `.`).
    pub name: String,
    pub kind: ProbeKind,
    /// `level`: the gauge's horizontal position (y ignored); `pressure`: the centre of the
    /// sensor, on a wall or obstacle face. Scaled with the geometry.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position: Option<[f32; 3]>,
    /// `pressure`: the sensor's edge (a square in 3D, a segment in 2D), m, at least one
    /// spacing. Scaled with the geometry.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub size: Option<f32>,
    /// `front`: `"x"` (default), `"y"` or `"z"`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub axis: Option<String>,
    /// `force`: what the force acts on, `"obstacle.N"` (the N-th `[[obstacle]]`, from 0),
    /// `"floor"`, a side wall `"x_min"`, `"x_max"`, `"z_min"`, `"z_max"` (3D), or
    /// `"domain"` (floor and side walls together).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target: Option<String>,
    /// Seconds between samples (default: every frame); samples fall on frame ends.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub interval: Option<f64>,
}

impl ProbeSpec {
    /// The axis of a front probe, 0 (x) by default.
    pub fn axis_index(&self) -> usize {
        match self.axis.as_deref() {
            Some("y") => 1,
            Some("z") => 2,
            _ => 0,
        }
    }
}

/// What a boundary particle belongs to ([`Scene::boundary_part`]), and what a force probe
/// sums over ([`Scene::force_target`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BoundaryPart {
    Obstacle(usize),
    Floor,
    /// A side wall: the axis (0 x, 2 z) and whether it is the wall at the box's maximum.
    Side(usize, bool),
}

/// A force probe's target: a part, or the whole domain box (floor and side walls).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ForceTarget {
    Part(BoundaryPart),
    Domain,
}

impl ForceTarget {
    /// Whether a boundary particle of `part` counts.
    pub fn holds(self, part: BoundaryPart) -> bool {
        match self {
            ForceTarget::Part(p) => p == part,
            ForceTarget::Domain => !matches!(part, BoundaryPart::Obstacle(_)),
        }
    }
}

/// The face a pressure probe sits on: a plane through `origin` with the unit `normal`
/// into the fluid, the sensor's half edge along the face's tangents, and the boundary's
/// depth behind it.
#[derive(Clone, Copy, Debug)]
pub struct Face {
    pub origin: Vec3,
    pub normal: Vec3,
    tangents: [Vec3; 2],
    half: f32,
    depth: f32,
    spacing: f32,
    planar: bool,
}

impl Face {
    /// Whether boundary particle `x` lies behind the sensor's patch.
    pub fn covers(&self, x: Vec3) -> bool {
        let r = x - self.origin;
        let behind = -r.dot(self.normal);
        let tol = 1e-3 * self.spacing;
        let along = |t: Vec3| r.dot(t).abs() <= self.half + tol;
        behind > 0.0 && behind < self.depth + tol && along(self.tangents[0]) && (self.planar || along(self.tangents[1]))
    }

    /// Whether boundary particle `x` (behind the patch) is in the wall's first layer,
    /// the one whose particles each stand for a spacing (2D) or a spacing squared of face.
    pub fn first_layer(&self, x: Vec3) -> bool {
        -(x - self.origin).dot(self.normal) < self.spacing
    }
}

/// `[camera]`, for rendering.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Camera {
    pub eye: [f32; 3],
    pub target: [f32; 3],
    #[serde(default = "default_up")]
    pub up: [f32; 3],
    /// Vertical field of view in degrees.
    #[serde(default = "default_fov")]
    pub fov_deg: f32,
}

impl Default for Camera {
    fn default() -> Self {
        Self { eye: [2.0, 2.5, 7.0], target: [2.0, 0.8, 1.0], up: default_up(), fov_deg: default_fov() }
    }
}

fn default_frames() -> u32 {
    300
}
fn one() -> u32 {
    1
}
fn three() -> u32 {
    3
}
fn one_f() -> f32 {
    1.0
}
fn default_gravity() -> [f32; 3] {
    [0.0, -9.81, 0.0]
}
fn default_rest_density() -> f32 {
    1000.0
}
fn default_cfl() -> f32 {
    0.2
}
fn yes() -> bool {
    true
}
fn default_max_retakes() -> u32 {
    MAX_RETAKES
}
fn default_min_time_step() -> f32 {
    1e-4
}
fn default_viscosity() -> f32 {
    0.001
}
fn default_eta() -> f32 {
    0.001
}
fn default_min_iterations() -> u32 {
    2
}
fn default_max_iterations() -> u32 {
    100
}
fn default_omega() -> f32 {
    0.5
}
fn default_tait_exponent() -> f32 {
    7.0
}
fn default_wall_layers() -> u32 {
    2
}
fn default_up() -> [f32; 3] {
    [0.0, 1.0, 0.0]
}
fn default_fov() -> f32 {
    45.0
}

/// One line, `file:line:col: message`, from a TOML error.
fn toml_error(origin: &str, text: &str, e: &toml::de::Error) -> Error {
    let msg = e.message().trim().replace('\n', " ");
    match e.span() {
        Some(span) => {
            let before = &text[..span.start.min(text.len())];
            let line = before.matches('\n').count() + 1;
            let col = before.len() - before.rfind('\n').map_or(0, |p| p + 1) + 1;
            Error::Scene(format!("{origin}:{line}:{col}: {msg}"))
        }
        None => Error::Scene(format!("{origin}: {msg}")),
    }
}

/// Sets `path = value` (dotted; numbers index arrays of tables) in a TOML table.
fn apply_override(table: &mut toml::Table, path: &str, value: &str) -> Result<(), String> {
    let parsed: toml::Value = match format!("v = {value}").parse::<toml::Table>() {
        Ok(mut t) => t.remove("v").expect("the key just written"),
        Err(_) => toml::Value::String(value.to_string()),
    };
    let parts: Vec<&str> = path.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err("the key is empty or has an empty part".into());
    }
    let mut root = toml::Value::Table(std::mem::take(table));
    let result = set_path(&mut root, &parts, parsed, "");
    let toml::Value::Table(t) = root else { unreachable!("the root stays a table") };
    *table = t;
    result
}

/// Walks `parts` below `node` (reached by the dotted path `seen`) and sets the value.
fn set_path(node: &mut toml::Value, parts: &[&str], value: toml::Value, seen: &str) -> Result<(), String> {
    let (head, rest) = parts.split_first().expect("at least one part");
    let here = if seen.is_empty() { head.to_string() } else { format!("{seen}.{head}") };
    let child = match node {
        toml::Value::Table(t) => {
            if rest.is_empty() {
                t.insert(head.to_string(), value);
                return Ok(());
            }
            t.entry(head.to_string()).or_insert_with(|| toml::Value::Table(toml::Table::new()))
        }
        toml::Value::Array(items) => {
            let index: usize = head.parse().map_err(|_| format!("`{seen}` is a list: index it with a number, as in {seen}.0"))?;
            let len = items.len();
            let item = items.get_mut(index).ok_or_else(|| format!("`{seen}` has {len} entries, no index {index}"))?;
            if rest.is_empty() {
                *item = value;
                return Ok(());
            }
            item
        }
        _ => return Err(format!("`{seen}` is a value, not a table")),
    };
    set_path(child, rest, value, &here)
}

/// Splits `KEY=VALUE`.
pub fn parse_override(arg: &str) -> Result<(String, String), Error> {
    match arg.split_once('=') {
        Some((k, v)) if !k.trim().is_empty() => Ok((k.trim().to_string(), v.trim().to_string())),
        _ => Err(Error::Scene(format!("--set {arg}: expected KEY=VALUE, as in simulation.time_step=0.002"))),
    }
}

impl Scene {
    /// Parses scene TOML; `origin` names it in errors. Overrides are applied before the
    /// scene is checked, so they are held to the same schema.
    pub fn from_toml(origin: &str, text: &str, overrides: &[(String, String)]) -> Result<Self, Error> {
        let mut table: toml::Table = text.parse().map_err(|e| toml_error(origin, text, &e))?;
        for (k, v) in overrides {
            apply_override(&mut table, k, v).map_err(|e| Error::Scene(format!("--set {k}={v}: {e}")))?;
        }
        if table.get("simulation").and_then(|s| s.get("viscosity")).is_some() {
            return Err(Error::Scene(format!(
                "{origin}: simulation.viscosity was renamed: simulation.artificial_viscosity is the stabilising term it was, \
                 simulation.laminar_viscosity the fluid's physical viscosity (water: 1e-6 m^2/s)"
            )));
        }
        let planar = lift_planar_vectors(&mut table).map_err(|e| Error::Scene(format!("{origin}: {e}")))?;
        let mut scene: Scene = if overrides.is_empty() && !planar {
            // From the text, so that a wrong value is reported with its line and column.
            toml::from_str(text).map_err(|e| toml_error(origin, text, &e))?
        } else {
            let keys = overrides.iter().map(|(k, v)| format!("--set {k}={v}")).collect::<Vec<_>>();
            let what = if keys.is_empty() { origin.to_string() } else { format!("{origin} with {}", keys.join(", ")) };
            table.try_into().map_err(|e: toml::de::Error| Error::Scene(format!("{what}: {}", e.message().trim())))?
        };
        if scene.name.is_empty() {
            scene.name = origin.to_string();
        }
        scene.validate()?;
        Ok(scene)
    }

    /// Loads a scene from a path, or else by bundled name.
    pub fn load(scene: &str, overrides: &[(String, String)]) -> Result<Self, Error> {
        let path = Path::new(scene);
        if path.is_file() {
            let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
            let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or(scene).to_string();
            let mut s = Self::from_toml(&path.display().to_string(), &text, overrides)?;
            if s.name == path.display().to_string() {
                s.name = stem;
            }
            return Ok(s);
        }
        if let Some((name, text)) = BUNDLED.iter().find(|(n, _)| *n == scene) {
            return Self::from_toml(name, text, overrides);
        }
        let names: Vec<&str> = BUNDLED.iter().map(|(n, _)| *n).collect();
        Err(Error::Scene(format!("scene `{scene}` is neither a file nor a bundled scene ({})", names.join(", "))))
    }

    /// The scene as TOML that [`Scene::from_toml`] reads back to the same scene (a 2D
    /// scene's vectors with their two components).
    pub fn to_toml(&self) -> String {
        let mut table = toml::Table::try_from(self).expect("a scene serialises");
        if self.is_planar() {
            drop_planar_z(&mut table);
        }
        toml::to_string(&table).expect("a table serialises")
    }

    /// Whether the scene is 2D (`simulation.dimensions = 2`).
    pub fn is_planar(&self) -> bool {
        self.simulation.dimensions == 2
    }

    /// Support radius h in metres.
    pub fn support_radius(&self) -> f32 {
        SUPPORT_PER_SPACING * self.simulation.spacing
    }

    /// The solids a picture shows, as boxes (min, max): the floor slab and the walls around
    /// the domain (wall_layers spacings thick, up to the wall tops; no walls in z in 2D),
    /// and the obstacles. In 2D the boxes are the particles' plane, one spacing deep.
    pub fn solid_boxes(&self) -> (Vec<Aabb>, Vec<Aabb>) {
        let (lo, hi, _) = self.snapped_domain();
        let t = self.domain.wall_layers as f32 * self.simulation.spacing;
        let (zlo, zhi) = if self.is_planar() { (lo.z, hi.z) } else { (lo.z - t, hi.z + t) };
        let mut walls = vec![
            (Vec3::new(lo.x - t, lo.y - t, zlo), Vec3::new(hi.x + t, lo.y, zhi)),
            (Vec3::new(lo.x - t, lo.y, zlo), Vec3::new(lo.x, hi.y, zhi)),
            (Vec3::new(hi.x, lo.y, zlo), Vec3::new(hi.x + t, hi.y, zhi)),
        ];
        if !self.is_planar() {
            walls.push((Vec3::new(lo.x, lo.y, lo.z - t), Vec3::new(hi.x, hi.y, lo.z)));
            walls.push((Vec3::new(lo.x, lo.y, hi.z), Vec3::new(hi.x, hi.y, hi.z + t)));
        }
        let obstacles = self.obstacles.iter().map(|o| self.extent(o.min, o.max)).collect();
        (walls, obstacles)
    }

    /// The wall friction (m^2/s) of boundary particle `x`: its obstacle's (the first
    /// whose box holds it), else the domain's.
    pub fn friction_at(&self, x: Vec3) -> f32 {
        match self.boundary_part(x) {
            BoundaryPart::Obstacle(k) => self.obstacles[k].friction,
            _ => self.domain.friction,
        }
    }

    /// What boundary particle `x` belongs to: an obstacle whose box holds it (the first),
    /// else the floor (below the domain's inner floor), else a side wall, x before z (a
    /// vertical corner column counts to its x wall).
    pub fn boundary_part(&self, x: Vec3) -> BoundaryPart {
        let tol = 1e-3 * self.simulation.spacing;
        if let Some(k) = self.obstacles.iter().position(|o| {
            let (lo, hi) = self.extent(o.min, o.max);
            x.cmpge(lo - tol).all() && x.cmple(hi + tol).all()
        }) {
            return BoundaryPart::Obstacle(k);
        }
        let (dmin, dmax, _) = self.snapped_domain();
        if x.y < dmin.y {
            return BoundaryPart::Floor;
        }
        if x.x < dmin.x || x.x > dmax.x {
            return BoundaryPart::Side(0, x.x > dmax.x);
        }
        BoundaryPart::Side(2, x.z > dmax.z)
    }

    /// A force probe's target (its `target` key), or why it names none.
    pub fn force_target(&self, p: &ProbeSpec) -> Result<ForceTarget, String> {
        let t = p.target.as_deref().unwrap_or("");
        let planar = self.is_planar();
        let part = match t {
            "domain" => return Ok(ForceTarget::Domain),
            "floor" => BoundaryPart::Floor,
            "x_min" => BoundaryPart::Side(0, false),
            "x_max" => BoundaryPart::Side(0, true),
            "z_min" if !planar => BoundaryPart::Side(2, false),
            "z_max" if !planar => BoundaryPart::Side(2, true),
            _ => match t.strip_prefix("obstacle.").and_then(|k| k.parse::<usize>().ok()) {
                Some(k) if k < self.obstacles.len() => BoundaryPart::Obstacle(k),
                Some(k) => {
                    return Err(format!(
                        "target `{t}`: the scene has {} obstacles (obstacle.0 is the first), not {}",
                        self.obstacles.len(),
                        k + 1
                    ))
                }
                None => {
                    let walls = if planar { "floor, x_min, x_max" } else { "floor, x_min, x_max, z_min, z_max" };
                    return Err(format!("target must be obstacle.N, domain, {walls}; got `{t}`"));
                }
            },
        };
        Ok(ForceTarget::Part(part))
    }

    /// The point a force probe's torque is taken about: an obstacle's centre, else the
    /// centre of the wall's inner face (the floor's, or a side wall's up to the wall top),
    /// the domain box's centre for `domain`.
    pub fn force_centre(&self, target: ForceTarget) -> Vec3 {
        let (dmin, dmax, _) = self.snapped_domain();
        let mid = 0.5 * (dmin + dmax);
        let planar_z = |v: Vec3| if self.is_planar() { Vec3::new(v.x, v.y, 0.0) } else { v };
        planar_z(match target {
            ForceTarget::Domain => mid,
            ForceTarget::Part(BoundaryPart::Obstacle(k)) => {
                let (lo, hi) = self.extent(self.obstacles[k].min, self.obstacles[k].max);
                0.5 * (lo + hi)
            }
            ForceTarget::Part(BoundaryPart::Floor) => Vec3::new(mid.x, dmin.y, mid.z),
            ForceTarget::Part(BoundaryPart::Side(a, at_max)) => {
                let mut c = mid;
                c[a] = if at_max { dmax[a] } else { dmin[a] };
                c
            }
        })
    }

    /// The `probes.csv` columns of probe `p`: its name, or for a force probe one column per
    /// component, `{name}_pressure_x`, ..., `{name}_friction_x`, ..., then the torques
    /// `{name}_torque_pressure_x`, ... (2D: forces in x and y, torques about z).
    pub fn probe_columns(&self, p: &ProbeSpec) -> Vec<String> {
        if p.kind != ProbeKind::Force {
            return vec![p.name.clone()];
        }
        let (forces, torques): (&[&str], &[&str]) =
            if self.is_planar() { (&["x", "y"], &["z"]) } else { (&["x", "y", "z"], &["x", "y", "z"]) };
        let mut c = Vec::new();
        for part in ["pressure", "friction"] {
            c.extend(forces.iter().map(|a| format!("{}_{part}_{a}", p.name)));
        }
        for part in ["pressure", "friction"] {
            c.extend(torques.iter().map(|a| format!("{}_torque_{part}_{a}", p.name)));
        }
        c
    }

    /// Whether any wall has friction.
    pub fn has_friction(&self) -> bool {
        self.domain.friction > 0.0 || self.obstacles.iter().any(|o| o.friction > 0.0)
    }

    /// A probe's `position`, scaled with the geometry (the origin where it has none).
    pub fn probe_position(&self, p: &ProbeSpec) -> Vec3 {
        self.scaled(p.position.unwrap_or_default())
    }

    /// The wall or obstacle face a pressure probe lies on: the nearest face plane whose
    /// rectangle holds the probe's position, within one spacing of it.
    pub fn probe_face(&self, p: &ProbeSpec) -> Result<Face, String> {
        let s = self.simulation.spacing;
        let q = self.probe_position(p);
        let half = 0.5 * p.size.unwrap_or(0.0) * self.simulation.scale;
        let planar = self.is_planar();
        let depth = self.domain.wall_layers as f32 * s;
        let (dmin, dmax, _) = self.snapped_domain();
        // (point on the plane, normal into the fluid, the face's box, an obstacle's) per
        // candidate face.
        let mut faces: Vec<(Vec3, Vec3, Vec3, Vec3, bool)> = Vec::new();
        let top = Vec3::new(dmax.x, dmax.y, dmax.z);
        faces.push((dmin, Vec3::Y, dmin, Vec3::new(dmax.x, dmin.y, dmax.z), false));
        faces.push((dmin, Vec3::X, dmin, Vec3::new(dmin.x, top.y, dmax.z), false));
        faces.push((dmax, -Vec3::X, Vec3::new(dmax.x, dmin.y, dmin.z), top, false));
        if !planar {
            faces.push((dmin, Vec3::Z, dmin, Vec3::new(dmax.x, top.y, dmin.z), false));
            faces.push((dmax, -Vec3::Z, Vec3::new(dmin.x, dmin.y, dmax.z), top, false));
        }
        for o in &self.obstacles {
            let (lo, hi) = self.extent(o.min, o.max);
            let e = ((hi - lo) / s).round() * s;
            let hi = lo + e;
            for a in 0..if planar { 2 } else { 3 } {
                let n = Vec3::from_array(std::array::from_fn(|k| if k == a { 1.0 } else { 0.0 }));
                let (mut flo, mut fhi) = (lo, hi);
                fhi[a] = lo[a];
                faces.push((lo, -n, flo, fhi, true));
                (flo[a], fhi[a]) = (hi[a], hi[a]);
                faces.push((hi, n, flo, fhi, true));
            }
        }
        let tol = 1e-3 * s;
        let best = faces
            .into_iter()
            .filter(|(_, n, lo, hi, _)| {
                // The position within the face's rectangle (any value along the normal).
                let inside = |a: usize| n[a] != 0.0 || (q[a] >= lo[a] - tol && q[a] <= hi[a] + tol);
                (0..3).all(|a| (planar && a == 2) || inside(a))
            })
            .map(|(o, n, lo, hi, obstacle)| ((q - o).dot(n).abs(), o, n, obstacle.then_some((lo, hi))))
            .min_by(|a, b| a.0.total_cmp(&b.0));
        if let Some((d, _, n, Some((lo, hi)))) = best {
            // Next to an obstacle's convex edge (one not against the floor or a wall) the
            // fluid fills half a neighbourhood and the mirrored boundary pressure reads
            // about half the true value beside it and negative values on the top: refused.
            let h = self.support_radius();
            let axes = (0..3).filter(|&a| n[a] == 0.0 && !(planar && a == 2));
            for a in axes {
                let (low_free, high_free) = ((lo[a] - dmin[a]).abs() > tol, (dmax[a] - hi[a]).abs() > tol);
                let near_low = low_free && q[a] - half - lo[a] < h - tol;
                let near_high = high_free && hi[a] - (q[a] + half) < h - tol;
                if d <= s && (near_low || near_high) {
                    let edge = if near_low { lo[a] } else { hi[a] };
                    return Err(format!(
                        "its patch reaches within one support radius ({h} m) of an obstacle's convex edge at {} = {edge} m, where the \
                         mirrored boundary pressure reads about half the true value (the fluid fills half a neighbourhood) and \
                         negative values on the top: place it at least {h} m from the edge",
                        ["x", "y", "z"][a]
                    ));
                }
            }
        }
        match best.map(|(d, o, n, _)| (d, o, n)) {
            Some((d, o, n)) if d <= s => {
                // The face's origin: the probe's position moved onto the plane.
                let origin = q - (q - o).dot(n) * n;
                let t0 = if n.x != 0.0 { Vec3::Y } else { Vec3::X };
                let t1 = if planar { Vec3::Z } else { n.cross(t0) };
                Ok(Face { origin, normal: n, tangents: [t0, t1], half, depth, spacing: s, planar })
            }
            Some((d, _, _)) => Err(format!("its position is {d:.3} m from the nearest wall or obstacle face (at most one spacing, {s} m)")),
            None => Err("its position is on no wall or obstacle face".into()),
        }
    }

    /// The smoothing kernel: the cubic spline of support [`Scene::support_radius`],
    /// normalised in the scene's dimensions.
    pub fn kernel(&self) -> crate::kernel::CubicSpline {
        crate::kernel::CubicSpline::with_dimensions(self.support_radius(), self.simulation.dimensions)
    }

    /// Mass of one fluid particle, rest density times spacing cubed (kg; in 2D spacing
    /// squared, kg per metre of depth).
    pub fn particle_mass(&self) -> f32 {
        let s = self.simulation.spacing;
        if self.is_planar() {
            self.simulation.rest_density * s * s
        } else {
            self.simulation.rest_density * s * s * s
        }
    }

    /// WCSPH speed of sound, given or derived (see [`SolverSettings::speed_of_sound`]).
    pub fn speed_of_sound(&self) -> f32 {
        self.solver.speed_of_sound.unwrap_or_else(|| {
            let g = Vec3::from(self.simulation.gravity).length().max(1e-3);
            10.0 * (2.0 * g * self.domain_height()).sqrt()
        })
    }

    /// The camera's eye and target, scaled with the geometry. In 2D the eye looks at the
    /// plane along -z from where the domain and its headroom fill the vertical field of
    /// view (its x and y are the file's `eye`).
    pub fn camera_eye_target(&self) -> (Vec3, Vec3) {
        let (eye, target) = (self.scaled(self.camera.eye), self.scaled(self.camera.target));
        if !self.is_planar() {
            return (eye, target);
        }
        let (min, max) = (self.scaled(self.domain.min), self.scaled(self.domain.max));
        let tan = (0.5 * self.camera.fov_deg.to_radians()).tan();
        // The domain's height plus a quarter above it, or its width at a 16:9 frame.
        let half = (0.625 * (max.y - min.y)).max(0.5 * (max.x - min.x) * 9.0 / 16.0) * 1.1;
        (Vec3::new(eye.x, eye.y, half / tan), target)
    }

    /// Height of the domain (m, scaled): the depth scale for colour ranges and WCSPH.
    pub fn domain_height(&self) -> f32 {
        (self.domain.max[1] - self.domain.min[1]) * self.simulation.scale
    }

    fn scaled(&self, v: [f32; 3]) -> Vec3 {
        Vec3::from(v) * self.simulation.scale
    }

    /// The box from `min` to `max`, scaled; in 2D one spacing deep around z = 0 (so that
    /// the lattice code builds one layer at z = 0 exactly: -s/2 + (0 + 0.5) s).
    fn extent(&self, min: [f32; 3], max: [f32; 3]) -> (Vec3, Vec3) {
        let (mut lo, mut hi) = (self.scaled(min), self.scaled(max));
        if self.is_planar() {
            let half = 0.5 * self.simulation.spacing;
            (lo.z, hi.z) = (-half, half);
        }
        (lo, hi)
    }

    /// A vector of the file as the file writes it (two components in 2D), for messages.
    fn show(&self, v: &[f32; 3]) -> String {
        format!("{:?}", &v[self.axes()])
    }

    /// The axes the scene has: x, y (and z in 3D).
    fn axes(&self) -> std::ops::Range<usize> {
        0..self.simulation.dimensions.min(3) as usize
    }

    /// The domain after growing it to a whole number of spacings: (min, max, spacings per axis).
    fn snapped_domain(&self) -> (Vec3, Vec3, [u32; 3]) {
        let s = self.simulation.spacing;
        let (min, max) = self.extent(self.domain.min, self.domain.max);
        let extent = max - min;
        let n = [extent.x, extent.y, extent.z].map(|e| (e / s - 1e-3).ceil().max(0.0) as u32);
        (min, min + Vec3::new(n[0] as f32, n[1] as f32, n[2] as f32) * s, n)
    }

    /// Lattice counts of a fluid block (particles along each axis).
    fn block_counts(&self, min: Vec3, max: Vec3) -> [u32; 3] {
        let e = (max - min) / self.simulation.spacing;
        [e.x, e.y, e.z].map(|v| (v + 1e-3).floor().max(0.0) as u32)
    }

    /// Checks every value and the geometry; names the first problem found.
    pub fn validate(&self) -> Result<(), Error> {
        let bad = |m: String| Err(Error::Scene(format!("scene `{}`: {m}", self.name)));
        let sim = &self.simulation;
        if !(2..=3).contains(&sim.dimensions) {
            return bad(format!("simulation.dimensions must be 2 or 3, got {}", sim.dimensions));
        }
        let positive = [
            ("simulation.spacing", sim.spacing),
            ("simulation.time_step", sim.time_step),
            ("simulation.scale", sim.scale),
            ("simulation.rest_density", sim.rest_density),
        ];
        for (key, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return bad(format!("{key} must be a positive number, got {v}"));
            }
        }
        for (key, nu) in [("artificial_viscosity", sim.artificial_viscosity), ("laminar_viscosity", sim.laminar_viscosity)] {
            if !(nu.is_finite() && nu >= 0.0) {
                return bad(format!("simulation.{key} must be zero or positive, got {nu}"));
            }
        }
        if !(sim.cfl > 0.0 && sim.cfl <= 1.0) {
            return bad(format!("simulation.cfl must be in (0, 1], got {}", sim.cfl));
        }
        // min_time_step bounds only the adaptive step: a fixed time_step below its default
        // (1e-4 s) is a valid scene.
        if sim.adaptive_time_step && !(sim.min_time_step > 0.0 && sim.min_time_step <= sim.time_step) {
            return bad(format!(
                "simulation.min_time_step must be positive and at most simulation.time_step ({}), got {}",
                sim.time_step, sim.min_time_step
            ));
        }
        if sim.frames == 0 || sim.steps_per_frame == 0 {
            return bad("simulation.frames and simulation.steps_per_frame must be at least 1".into());
        }
        if let Some(max) = sim.max_time_step {
            let frame = self.frame_interval() as f32;
            if !(max.is_finite() && max >= sim.time_step && max <= frame * (1.0 + 1e-6)) {
                return bad(format!(
                    "simulation.max_time_step must be at least simulation.time_step ({}) and at most a frame \
                     (steps_per_frame * time_step = {frame} s), got {max}",
                    sim.time_step
                ));
            }
        }
        if sim.max_retakes > 20 {
            return bad(format!(
                "simulation.max_retakes must be at most 20 (a step of a millionth of the wanted one), got {}",
                sim.max_retakes
            ));
        }
        if let Some(v) = sim.speed_limit {
            if !(v.is_finite() && v > 0.0) {
                return bad(format!("simulation.speed_limit must be a positive speed in m/s, got {v}"));
            }
        }
        if let Some(t) = sim.end_time {
            if !(t.is_finite() && t > 0.0) {
                return bad(format!("simulation.end_time must be a positive number of seconds, got {t}"));
            }
            if t / self.frame_interval() > u32::MAX as f64 {
                return bad(format!("simulation.end_time {t} s is more than {} frames of {} s", u32::MAX, self.frame_interval()));
            }
        }
        if sim.gravity.iter().any(|g| !g.is_finite()) {
            return bad(format!("simulation.gravity must be finite, got {}", self.show(&sim.gravity)));
        }
        let sol = &self.solver;
        if !(sol.eta > 0.0 && sol.eta < 1.0) {
            return bad(format!("solver.eta is a fraction in (0, 1) (0.001 = 0.1 %), got {}", sol.eta));
        }
        if sol.min_iterations == 0 || sol.max_iterations < sol.min_iterations {
            return bad(format!(
                "solver.min_iterations ({}) must be at least 1 and at most solver.max_iterations ({})",
                sol.min_iterations, sol.max_iterations
            ));
        }
        if !(sol.omega > 0.0 && sol.omega <= 1.0) {
            return bad(format!("solver.omega must be in (0, 1], got {}", sol.omega));
        }
        if sol.boundary_pressure != BoundaryPressure::Mirrored && sol.method == Method::Wcsph {
            return bad(format!(
                "solver.boundary_pressure = \"{}\" needs solver.method = \"iisph\" (WCSPH solves no pressure equation)",
                sol.boundary_pressure.name()
            ));
        }
        if let Some(c) = sol.speed_of_sound {
            if !(c.is_finite() && c > 0.0) {
                return bad(format!("solver.speed_of_sound must be a positive number, got {c}"));
            }
        }
        if !(sol.tait_exponent.is_finite() && sol.tait_exponent >= 1.0) {
            return bad(format!("solver.tait_exponent must be at least 1, got {}", sol.tait_exponent));
        }
        let all_finite = |v: &[f32; 3]| v.iter().all(|x| x.is_finite());
        let d = &self.domain;
        if !(all_finite(&d.min) && all_finite(&d.max)) || self.axes().any(|a| d.max[a] <= d.min[a]) {
            return bad(format!("domain.max {} must exceed domain.min {} on every axis", self.show(&d.max), self.show(&d.min)));
        }
        let frictions = std::iter::once(("domain.friction".to_string(), d.friction))
            .chain(self.obstacles.iter().enumerate().map(|(k, o)| (format!("obstacle.{k}.friction"), o.friction)));
        for (key, f) in frictions {
            if !(f.is_finite() && f >= 0.0) {
                return bad(format!("{key} must be zero or positive (m^2/s), got {f}"));
            }
        }
        if !(1..=4).contains(&d.wall_layers) {
            return bad(format!("domain.wall_layers must be 1 to 4, got {}", d.wall_layers));
        }
        let (dmin, dmax, dn) = self.snapped_domain();
        if self.axes().any(|a| dn[a] < 2) {
            return bad(format!(
                "simulation.spacing {} m is too coarse for the domain (extent {:?} m at scale {}): \
                 it needs at least 2 spacings along every axis",
                sim.spacing,
                &(self.scaled(d.max) - self.scaled(d.min)).to_array()[self.axes()],
                sim.scale
            ));
        }
        let too_many = |fluid: u64, walls: u64| {
            bad(format!(
                "{} fluid and {} wall particles at simulation.scale = {} and simulation.spacing = {} m \
                 exceed the limit of {MAX_PARTICLES}: raise simulation.spacing or lower simulation.scale",
                count_text(fluid),
                count_text(walls),
                sim.scale,
                sim.spacing
            ))
        };
        // The walls before the blocks: a domain too large for the lattice's u32 counts or
        // for f32 rounding would otherwise leave the blocks "outside the domain".
        let walls = self.wall_estimate();
        if walls > MAX_PARTICLES {
            return too_many(self.fluid_estimate(), walls);
        }
        if self.fluids.is_empty() {
            return bad("no fluid: add at least one [[fluid]] block".into());
        }
        let tol = 1e-3 * sim.spacing;
        let inside = |min: Vec3, max: Vec3| min.cmpge(dmin - tol).all() && max.cmple(dmax + tol).all();
        for (i, f) in self.fluids.iter().enumerate() {
            let (min, max) = self.extent(f.min, f.max);
            if !(all_finite(&f.min) && all_finite(&f.max) && all_finite(&f.velocity)) {
                return bad(format!("fluid block {i} has a non-finite coordinate or velocity"));
            }
            if (0..3).any(|a| max[a] <= min[a]) {
                return bad(format!("fluid block {i}: max {} must exceed min {} on every axis", self.show(&f.max), self.show(&f.min)));
            }
            let speed = f.velocity.iter().map(|&c| (c as f64).powi(2)).sum::<f64>().sqrt() as f32;
            if speed * sim.time_step > self.support_radius() {
                return bad(format!(
                    "fluid block {i}: its speed {speed:e} m/s moves a particle more than the support radius ({} m) in one time step \
                     of {} s: lower the velocity or simulation.time_step",
                    self.support_radius(),
                    sim.time_step
                ));
            }
            if !inside(min, max) {
                return bad(format!(
                    "fluid block {i} [{}, {}] lies outside the domain [{}, {}]",
                    self.show(&f.min),
                    self.show(&f.max),
                    self.show(&d.min),
                    self.show(&d.max)
                ));
            }
            let n = self.block_counts(min, max);
            if n.contains(&0) {
                return bad(format!("fluid block {i} is thinner than one spacing ({} m) along some axis", sim.spacing));
            }
            for (k, g) in self.fluids.iter().enumerate().take(i) {
                let (gmin, gmax) = self.extent(g.min, g.max);
                if boxes_overlap(min, max, gmin, gmax) {
                    return bad(format!("fluid blocks {k} and {i} overlap"));
                }
            }
            for (k, o) in self.obstacles.iter().enumerate() {
                let (omin, omax) = self.extent(o.min, o.max);
                if boxes_overlap(min, max, omin, omax) {
                    return bad(format!("fluid block {i} overlaps obstacle {k}: fluid must start outside obstacles"));
                }
            }
        }
        for (k, o) in self.obstacles.iter().enumerate() {
            let (min, max) = self.extent(o.min, o.max);
            if !(all_finite(&o.min) && all_finite(&o.max)) || (0..3).any(|a| max[a] <= min[a]) {
                return bad(format!("obstacle {k}: max {} must exceed min {} on every axis", self.show(&o.max), self.show(&o.min)));
            }
            if !inside(min, max) {
                return bad(format!("obstacle {k} [{}, {}] lies outside the domain", self.show(&o.min), self.show(&o.max)));
            }
            if ((max - min) / sim.spacing).min_element() < 1.0 - 1e-3 {
                return bad(format!("obstacle {k} is thinner than one spacing ({} m)", sim.spacing));
            }
        }
        let fluid = self.fluid_estimate();
        if fluid.saturating_add(walls) > MAX_PARTICLES {
            return too_many(fluid, walls);
        }
        let c = &self.camera;
        if !(all_finite(&c.eye) && all_finite(&c.target) && all_finite(&c.up))
            || (!self.is_planar() && Vec3::from(c.eye) == Vec3::from(c.target))
            || !(c.fov_deg > 1.0 && c.fov_deg < 179.0)
        {
            return bad("camera: eye and target must differ (in 3D) and fov_deg must be in (1, 179)".into());
        }
        // The grid must be buildable.
        self.grid_geometry()?;
        self.validate_probes().map_or(Ok(()), bad)
    }

    /// The first problem of the `[[probe]]` sections, as a message.
    fn validate_probes(&self) -> Option<String> {
        let s = self.simulation.spacing;
        for (k, p) in self.probes.iter().enumerate() {
            let name = &p.name;
            let ok_name = !name.is_empty() && name != "time" && name.chars().all(|c| c.is_ascii_alphanumeric() || "_-.".contains(c));
            if !ok_name {
                return Some(format!("probe {k}: name `{name}` must be letters, digits, `_`, `-` or `.` (and not `time`)"));
            }
            if self.probes[..k].iter().any(|q| &q.name == name) {
                return Some(format!("probe `{name}`: two probes have this name"));
            }
            if let Some(q) =
                self.probes.iter().find(|q| q.kind == ProbeKind::Force && q.name != *name && self.probe_columns(q).contains(name))
            {
                return Some(format!("probe `{name}`: its name is a column of force probe `{}`", q.name));
            }
            let fail = |m: &str| Some(format!("probe `{name}` ({}): {m}", p.kind.name()));
            if let Some(i) = p.interval {
                if !(i.is_finite() && i > 0.0) {
                    return fail(&format!("interval must be a positive number of seconds, got {i}"));
                }
            }
            if p.position.is_some_and(|q| q.iter().any(|c| !c.is_finite())) || p.size.is_some_and(|z| !z.is_finite()) {
                return fail("position and size must be finite");
            }
            let wanted: &[&str] = match p.kind {
                ProbeKind::Level => &["position"],
                ProbeKind::Pressure => &["position", "size"],
                ProbeKind::Front => &[],
                ProbeKind::Force => &["target"],
            };
            let given = [
                ("position", p.position.is_some()),
                ("size", p.size.is_some()),
                ("axis", p.axis.is_some()),
                ("target", p.target.is_some()),
            ];
            for (key, given) in given {
                let wants = wanted.contains(&key) || (key == "axis" && p.kind == ProbeKind::Front);
                if given && !wants {
                    return fail(&format!("{key} does not apply to this kind of probe"));
                }
                if !given && wanted.contains(&key) {
                    return fail(&format!("needs a {key}"));
                }
            }
            match p.kind {
                ProbeKind::Level => {
                    let (min, max) = self.domain_box();
                    let q = self.probe_position(p);
                    let outside = q.x < min.x || q.x > max.x || (!self.is_planar() && (q.z < min.z || q.z > max.z));
                    if outside {
                        return fail(&format!(
                            "position {} is outside the domain (horizontally)",
                            self.show(&p.position.unwrap_or_default())
                        ));
                    }
                }
                ProbeKind::Pressure => {
                    if p.size.unwrap_or(0.0) * self.simulation.scale < s {
                        return fail(&format!("size must be at least one spacing ({s} m)"));
                    }
                    if let Err(e) = self.probe_face(p) {
                        return fail(&e);
                    }
                }
                ProbeKind::Force => {
                    if let Err(e) = self.force_target(p) {
                        return fail(&e);
                    }
                }
                ProbeKind::Front => {
                    let axes: &[&str] = if self.is_planar() { &["x", "y"] } else { &["x", "y", "z"] };
                    if let Some(a) = &p.axis {
                        if !axes.contains(&a.as_str()) {
                            return fail(&format!("axis must be one of {}, got `{a}`", axes.join(", ")));
                        }
                    }
                }
            }
        }
        None
    }

    /// The domain's wall particles, without building them (saturating: a count past u64 is
    /// past any limit).
    pub fn wall_estimate(&self) -> u64 {
        // In u128, where three u32 factors cannot overflow: the old u64 version saturated
        // both the outer and the inner box at u64::MAX and reported 0 walls.
        let (_, _, dn) = self.snapped_domain();
        if dn.contains(&u32::MAX) {
            // The f32 -> u32 conversion saturated: the true count is larger still.
            return u64::MAX;
        }
        let l = self.domain.wall_layers as u128;
        // A 2D scene has no walls in z.
        let lz = if self.is_planar() { 0 } else { l };
        let n = dn.map(|n| n as u128);
        let outer = (n[0] + 2 * l) * (n[2] + 2 * lz) * (n[1] + l);
        saturate(outer - n[0] * n[1] * n[2])
    }

    /// The fluid and wall particles the scene makes, without building them (saturating;
    /// obstacle shells not counted).
    pub fn particle_estimate(&self) -> u64 {
        self.fluid_estimate().saturating_add(self.wall_estimate())
    }

    /// The fluid particles the scene makes, without building them (saturating).
    pub fn fluid_estimate(&self) -> u64 {
        self.fluids.iter().fold(0u64, |t, f| {
            let (min, max) = self.extent(f.min, f.max);
            let n = self.block_counts(min, max);
            if n.contains(&u32::MAX) {
                return u64::MAX;
            }
            let n = n.map(|c| c as u128);
            t.saturating_add(saturate(n[0] * n[1] * n[2]))
        })
    }

    /// An upper-ish estimate of the CPU solver's peak memory, bytes, from the particle
    /// counts without building them: [`CPU_BYTES_PER_FLUID`] per fluid particle, 16 per
    /// wall particle (position and psi), 16 per cell key (fluid and boundary start and end
    /// tables) and [`CPU_BYTES_FIXED`] for the rest.
    pub fn cpu_memory_estimate(&self, key_count: u64) -> u64 {
        CPU_BYTES_PER_FLUID
            .saturating_mul(self.fluid_estimate())
            .saturating_add(16u64.saturating_mul(self.wall_estimate()))
            .saturating_add(16u64.saturating_mul(key_count))
            .saturating_add(CPU_BYTES_FIXED)
    }

    /// Refuses, before anything is allocated, a scene whose CPU solver needs more memory
    /// than the machine has available ([`available_memory`]), so that it fails with a
    /// sentence instead of an abort in the allocator. Where the available memory cannot be
    /// read, nothing is checked.
    pub fn check_cpu_memory(&self) -> Result<(), Error> {
        self.check_memory_against(available_memory())
    }

    /// [`Scene::check_cpu_memory`] against `available` bytes (None: no check).
    pub fn check_memory_against(&self, available: Option<u64>) -> Result<(), Error> {
        let Some(available) = available else { return Ok(()) };
        let keys = self.grid_geometry()?.key_count as u64;
        let need = self.cpu_memory_estimate(keys);
        if need <= available {
            return Ok(());
        }
        Err(Error::Scene(format!(
            "scene `{}` needs about {} MiB of memory ({} fluid, {} wall particles) but the machine has {} MiB available: \
             raise simulation.spacing or lower simulation.scale",
            self.name,
            need.div_ceil(1 << 20),
            count_text(self.fluid_estimate()),
            count_text(self.wall_estimate()),
            available >> 20
        )))
    }

    /// One line per fluid block, obstacle and the domain whose size is not a whole number
    /// of spacings, saying what is built instead: a fluid block is cut to the whole
    /// spacings that fit ([`Scene::build`]), an obstacle rounded to the nearest, the domain
    /// grown to the next (its walls move out). Empty when every size fits.
    pub fn geometry_warnings(&self) -> Vec<String> {
        let s = self.simulation.spacing;
        let fix = format!("make its size a multiple of simulation.spacing = {s} m");
        let axes = self.axes();
        let size = |e: [f64; 3]| e[axes.clone()].iter().map(|&v| metres(v)).collect::<Vec<_>>().join(" x ");
        let mut out = Vec::new();
        // (what, asked extent, lattice counts, "less"/"more" noun)
        let mut check = |what: String, asked: Vec3, n: [u32; 3], stuff: &str| {
            let built = n.map(|c| c as f64 * s as f64);
            let asked = asked.to_array().map(|a| a as f64);
            // Whole spacings to the lattice's own 1e-3 tolerance (block_counts, snapped_domain).
            if (0..3).all(|a| (asked[a] - built[a]).abs() <= 1e-3 * s as f64) {
                return;
            }
            let change = 100.0 * (built.iter().product::<f64>() / asked.iter().product::<f64>() - 1.0);
            let (more, pct) = if change < 0.0 { ("less", -change) } else { ("more", change) };
            let counts = n[axes.clone()].iter().map(|c| c.to_string()).collect::<Vec<_>>().join(" x ");
            out.push(format!(
                "{what}: {} m is built as {} m ({counts} spacings), {pct:.2} % {more} {stuff}: {fix}",
                size(asked),
                size(built)
            ));
        };
        for (i, f) in self.fluids.iter().enumerate() {
            let (min, max) = self.extent(f.min, f.max);
            check(format!("fluid block {i}"), max - min, self.block_counts(min, max), "water");
        }
        for (k, o) in self.obstacles.iter().enumerate() {
            let (min, max) = self.extent(o.min, o.max);
            let e = max - min;
            let n = (e / s).to_array().map(|v| (v.round() as u32).max(1));
            check(format!("obstacle {k}"), e, n, "volume");
        }
        let (_, _, dn) = self.snapped_domain();
        let (min, max) = self.extent(self.domain.min, self.domain.max);
        check("domain".into(), max - min, dn, "volume");
        out
    }

    /// The neighbour grid over domain and walls (the open top ends at the walls' top).
    /// The neighbour grid: the domain and its walls, plus headroom above the wall tops for
    /// the fluid that splashes over them. The headroom is at least a quarter of the box's
    /// height and two cells, then grown to fill the power of two of cells along y that the
    /// key space spends anyway (the cell-range tables do not grow with it). A particle that
    /// leaves the grid all the same flies on ballistically until it comes back in, or is
    /// lost once it falls below the bottom of the grid (past the floor, outside the walls):
    /// see `Simulation`.
    pub fn grid_geometry(&self) -> Result<GridGeometry, Error> {
        let (dmin, dmax, _) = self.snapped_domain();
        let wall = self.domain.wall_layers as f32 * self.simulation.spacing;
        let mut lo = dmin - Vec3::splat(wall);
        let h = self.support_radius();
        let headroom = (0.25 * (dmax.y - lo.y)).max(2.0 * h);
        let cells_y = (((dmax.y + headroom - lo.y) / h).ceil() as u32).max(1).next_power_of_two();
        // Half a cell under the power of two, so that rounding cannot add a cell.
        let mut hi = Vec3::new(dmax.x + wall, lo.y + (cells_y as f32 - 0.5) * h, dmax.z + wall);
        if self.is_planar() {
            // One cell deep around z = 0: the walk visits the 9 cells of the plane.
            (lo.z, hi.z) = (-0.5 * h, 0.5 * h);
        }
        GridGeometry::new(lo, hi, h)
    }

    /// The box the fluid is meant to stay in: the domain out to the centres of the walls'
    /// first particle layer (half a spacing past `domain.min`/`max`: fluid pressed into a
    /// wall sits a little past the domain's face) and up to the wall tops. A particle
    /// outside it is counted as escaped.
    pub fn domain_box(&self) -> (Vec3, Vec3) {
        let (dmin, dmax, _) = self.snapped_domain();
        let half = 0.5 * self.simulation.spacing;
        (dmin - Vec3::splat(half), dmax + Vec3::new(half, 0.0, half))
    }

    /// Simulated seconds per frame: `steps_per_frame * time_step`.
    pub fn frame_interval(&self) -> f64 {
        self.simulation.steps_per_frame as f64 * self.simulation.time_step as f64
    }

    /// Frames the run takes: with an end time, `end_time / frame_interval` rounded to the
    /// nearest whole number, at least 1 (so the last frame, which ends at `end_time`, is
    /// between half and one and a half frame intervals long: an end time just past a frame
    /// end does not make a frame of a sliver, whose step could not be solved); else
    /// `frames`.
    pub fn frame_count(&self) -> u32 {
        match self.simulation.end_time {
            Some(t) => ((t / self.frame_interval()) - 0.5).ceil().max(1.0).min(u32::MAX as f64) as u32,
            None => self.simulation.frames,
        }
    }

    /// The largest adaptive step: `simulation.max_time_step`, or `time_step`.
    pub fn max_time_step(&self) -> f32 {
        self.simulation.max_time_step.unwrap_or(self.simulation.time_step)
    }

    /// The largest fluid speed a step may produce (`simulation.speed_limit`, or its
    /// default from gravity, the domain and the initial speeds).
    pub fn speed_limit(&self) -> f32 {
        if let Some(v) = self.simulation.speed_limit {
            return v;
        }
        let g = Vec3::from(self.simulation.gravity);
        let (lo, hi) = self.domain_box();
        let height = (hi - lo).abs().dot(g.normalize_or_zero().abs());
        let initial = self.fluids.iter().map(|f| Vec3::from(f.velocity).length()).fold(0.0, f32::max);
        (SPEED_LIMIT_FACTOR * ((2.0 * g.length() * height).sqrt() + initial)).max(1.0)
    }

    /// The simulated time at which frame `frame` (1-based) ends: `frame * frame_interval`,
    /// and `end_time` for the last frame of a run with one.
    pub fn frame_end_time(&self, frame: u32) -> f64 {
        let t = frame as f64 * self.frame_interval();
        match self.simulation.end_time {
            Some(end) if frame >= self.frame_count() => end,
            _ => t,
        }
    }

    /// Builds the particles: fluid in scene order (block by block, x fastest), then the
    /// boundary (walls and obstacle shells).
    pub fn build(&self) -> Setup {
        let s = self.simulation.spacing;
        let mut fluid_x = Vec::new();
        let mut fluid_v = Vec::new();
        for f in &self.fluids {
            let (min, max) = self.extent(f.min, f.max);
            let n = self.block_counts(min, max);
            for k in 0..n[2] {
                for j in 0..n[1] {
                    for i in 0..n[0] {
                        fluid_x.push(min + (Vec3::new(i as f32, j as f32, k as f32) + 0.5) * s);
                        fluid_v.push(Vec3::from(f.velocity));
                    }
                }
            }
        }
        let (dmin, dmax, dn) = self.snapped_domain();
        let l = self.domain.wall_layers as i64;
        // A 2D scene has no walls in z: its walls are the lines of the floor and the sides.
        let lz = if self.is_planar() { 0 } else { l };
        let dn = dn.map(|n| n as i64);
        let mut boundary_x = Vec::new();
        for k in -lz..dn[2] + lz {
            for j in -l..dn[1] {
                for i in -l..dn[0] + l {
                    let inside = (0..dn[0]).contains(&i) && j >= 0 && (0..dn[2]).contains(&k);
                    if !inside {
                        boundary_x.push(dmin + (Vec3::new(i as f32, j as f32, k as f32) + 0.5) * s);
                    }
                }
            }
        }
        for o in &self.obstacles {
            let (min, max) = self.extent(o.min, o.max);
            let e = (max - min) / s;
            let n = [e.x, e.y, e.z].map(|v| (v.round() as i64).max(1));
            let shell = |c: i64, n: i64| c < l || c >= n - l;
            let planar = self.is_planar();
            for k in 0..n[2] {
                for j in 0..n[1] {
                    for i in 0..n[0] {
                        if shell(i, n[0]) || shell(j, n[1]) || (!planar && shell(k, n[2])) {
                            boundary_x.push(min + (Vec3::new(i as f32, j as f32, k as f32) + 0.5) * s);
                        }
                    }
                }
            }
        }
        Setup { fluid_x, fluid_v, boundary_x, domain_min: dmin, domain_max: dmax }
    }
}

/// CPU bytes per fluid particle at the solver's peak, for [`Scene::check_cpu_memory`]
/// (`Simulation::memory_bytes` counts the lasting part, `memory_by_array` each array):
/// eleven particle arrays (x, v, d_ii, s, v_adv as 12-byte vectors; p, id, rho, a_ii,
/// rho_adv, p_next as 4-byte words; the sort keys live in v_adv's buffer: 84 B), the kept
/// last accepted state of the step checks (x, v, p, id: 32 B, [`crate::timestep`]); the fluid
/// neighbour list (a start word and, per pair, an index and a gradient coefficient: 8 B
/// times about 31-35 neighbours at h = 2 spacings: 250-290 B), built in place (no
/// per-step copies since session 6); the boundary list and cell ranges: about 400 B, and
/// 700 B leaves room for compressed flows (more neighbours) and the allocator.
/// Measured in session 5 (before the in-place lists): 462 MB peak resident for
/// breaking_dam at scale 3 (675 000 fluid, 205 000 wall particles, rayon, 30 frames),
/// 680 B per fluid particle.
pub const CPU_BYTES_PER_FLUID: u64 = 700;

/// CPU bytes besides the particle and grid arrays (the program, thread stacks, the small
/// tables), for [`Scene::check_cpu_memory`]; measured about 7 MB, so this is generous.
pub const CPU_BYTES_FIXED: u64 = 64 << 20;

/// Memory this process may still allocate, bytes: `MemAvailable` of /proc/meminfo,
/// lowered to the cgroup v2 limit's headroom where one is set (a container). None where
/// neither can be read (not Linux).
pub fn available_memory() -> Option<u64> {
    let meminfo = std::fs::read_to_string("/proc/meminfo").ok()?;
    let available = parse_mem_available(&meminfo)?;
    let read = |p: &str| std::fs::read_to_string(p).ok().and_then(|t| t.trim().parse::<u64>().ok());
    let cgroup = match (read("/sys/fs/cgroup/memory.max"), read("/sys/fs/cgroup/memory.current")) {
        (Some(max), Some(current)) => Some(max.saturating_sub(current)),
        _ => None,
    };
    Some(cgroup.map_or(available, |c| c.min(available)))
}

/// The `MemAvailable:` line of /proc/meminfo text, in bytes.
fn parse_mem_available(meminfo: &str) -> Option<u64> {
    let line = meminfo.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let mut words = line.split_whitespace().skip(1);
    let value: u64 = words.next()?.parse().ok()?;
    match words.next() {
        Some("kB") => Some(value.saturating_mul(1024)),
        None => Some(value),
        Some(_) => None,
    }
}

/// A length in metres for a message: six significant digits, trailing zeros dropped (so
/// an f32 `1.2249999` reads `1.225`).
fn metres(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return v.to_string();
    }
    let decimals = (5 - v.abs().log10().floor() as i32).max(0) as usize;
    let t = format!("{v:.decimals$}");
    if t.contains('.') {
        t.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        t
    }
}

/// A count as u64, u64::MAX standing for "more than fits".
fn saturate(n: u128) -> u64 {
    u64::try_from(n).unwrap_or(u64::MAX)
}

/// A particle count for a message: exact below 10^10, then rounded; a saturated count
/// reads as what it is, a lower bound, never as the number u64::MAX.
fn count_text(n: u64) -> String {
    if n == u64::MAX {
        format!("more than {:.1e}", u64::MAX as f64)
    } else if n >= 10_000_000_000 {
        format!("about {:.1e}", n as f64)
    } else {
        n.to_string()
    }
}

/// A box by its lower and upper corners.
pub type Aabb = (Vec3, Vec3);

/// In a 2D scene (`simulation.dimensions = 2` in `table`), every vector of the file (an
/// array of numbers, wherever it is) must have two components; each gets z = 0, so the
/// rest of the code reads `[f32; 3]`. In 3D a two-component vector is refused with a hint.
/// Returns whether the scene is 2D; the error names the key, as in `fluid.0.min`.
fn lift_planar_vectors(table: &mut toml::Table) -> Result<bool, String> {
    let dims = table.get("simulation").and_then(|s| s.get("dimensions")).and_then(|d| d.as_integer());
    let planar = dims == Some(2);
    fn walk(v: &mut toml::Value, path: &str, planar: bool) -> Result<(), String> {
        match v {
            toml::Value::Table(t) => t.iter_mut().try_for_each(|(k, v)| walk(v, &join(path, k), planar)),
            toml::Value::Array(items) if !items.is_empty() && items.iter().all(|i| i.is_integer() || i.is_float()) => {
                match (planar, items.len()) {
                    (true, 2) => {
                        items.push(toml::Value::Float(0.0));
                        Ok(())
                    }
                    (true, n) => Err(format!("`{path}` has {n} components in a 2D scene (simulation.dimensions = 2): write [x, y]")),
                    (false, 2) => {
                        Err(format!("`{path}` has 2 components in a 3D scene: write [x, y, z], or set simulation.dimensions = 2"))
                    }
                    _ => Ok(()),
                }
            }
            toml::Value::Array(items) => items.iter_mut().enumerate().try_for_each(|(i, v)| walk(v, &join(path, &i.to_string()), planar)),
            _ => Ok(()),
        }
    }
    fn join(path: &str, key: &str) -> String {
        if path.is_empty() {
            key.to_string()
        } else {
            format!("{path}.{key}")
        }
    }
    table.iter_mut().try_for_each(|(k, v)| walk(v, k, planar))?;
    Ok(planar)
}

/// The inverse of [`lift_planar_vectors`] for a 2D scene: every vector back to [x, y].
fn drop_planar_z(table: &mut toml::Table) {
    fn walk(v: &mut toml::Value) {
        match v {
            toml::Value::Table(t) => t.iter_mut().for_each(|(_, v)| walk(v)),
            toml::Value::Array(items) if items.len() == 3 && items.iter().all(|i| i.is_float()) => {
                items.pop();
            }
            toml::Value::Array(items) => items.iter_mut().for_each(walk),
            _ => {}
        }
    }
    table.iter_mut().for_each(|(_, v)| walk(v));
}

fn boxes_overlap(amin: Vec3, amax: Vec3, bmin: Vec3, bmax: Vec3) -> bool {
    amin.cmplt(bmax).all() && bmin.cmplt(amax).all()
}

/// The particles a scene starts with.
#[derive(Clone, Debug)]
pub struct Setup {
    pub fluid_x: Vec<Vec3>,
    pub fluid_v: Vec<Vec3>,
    pub boundary_x: Vec<Vec3>,
    /// The domain after snapping to whole spacings.
    pub domain_min: Vec3,
    pub domain_max: Vec3,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_bundled_scene_parses_and_validates() {
        for (name, _) in BUNDLED {
            let s = Scene::load(name, &[]).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(s.name, *name);
            let setup = s.build();
            assert!(!setup.fluid_x.is_empty() && !setup.boundary_x.is_empty());
            let g = s.grid_geometry().unwrap();
            for &p in setup.fluid_x.iter().chain(&setup.boundary_x) {
                assert!(g.contains(p), "{name}: particle {p} outside the grid");
            }
        }
    }

    #[test]
    fn overrides_reach_nested_keys_and_lists() {
        let o = |k: &str, v: &str| (k.to_string(), v.to_string());
        let s = Scene::load(
            "breaking_dam",
            &[o("simulation.time_step", "0.002"), o("solver.method", "wcsph"), o("fluid.0.velocity", "[1, 0, 0]")],
        )
        .unwrap();
        assert_eq!(s.simulation.time_step, 0.002);
        assert_eq!(s.solver.method, Method::Wcsph);
        assert_eq!(s.fluids[0].velocity, [1.0, 0.0, 0.0]);
    }

    #[test]
    fn bad_input_names_the_problem() {
        let o = |k: &str, v: &str| vec![(k.to_string(), v.to_string())];
        let err = |ov: Vec<(String, String)>| Scene::load("breaking_dam", &ov).unwrap_err().to_string();
        assert!(err(o("simulation.viscosty", "0.1")).contains("unknown field `viscosty`"));
        let e = err(o("simulation.viscosity", "0.1"));
        assert!(e.contains("simulation.viscosity was renamed: simulation.artificial_viscosity"), "{e}");
        assert!(err(o("simulation.spacing", "-1")).contains("simulation.spacing must be a positive"));
        assert!(err(o("simulation.time_step", "\"fast\"")).contains("time_step"));
        assert!(err(o("fluid.7.velocity", "[0,0,0]")).contains("no index 7"));
        assert!(err(o("solver.method", "pcisph")).contains("unknown variant `pcisph`"));
        assert!(err(o("simulation.spacing", "3")).contains("too coarse"));
        let e = Scene::load("no_such_scene", &[]).unwrap_err().to_string();
        assert!(e.contains("neither a file nor a bundled scene"), "{e}");
        for msg in [err(o("simulation.viscosty", "0.1")), e] {
            assert!(!msg.contains('\n'), "not one line: {msg}");
        }
    }

    /// A 2D scene: two-component vectors (a third refused, and two refused in 3D, each
    /// naming its key), particles at z = 0 on the square lattice, walls of lines (no side
    /// walls: the counts are the 2D ones), a one-cell-deep grid, the 2D mass and kernel,
    /// and a round trip through `to_toml` (what checkpoints store).
    #[test]
    fn planar_scene_is_built_in_the_plane() {
        let s = Scene::load("dam_break_mm_2d", &[]).unwrap();
        assert!(s.is_planar());
        let setup = s.build();
        assert_eq!(setup.fluid_x.len(), 20 * 40);
        assert!(setup.fluid_x.iter().chain(&setup.boundary_x).all(|p| p.z == 0.0));
        // 120 x 60 spacings inside two layers of floor and side walls.
        assert_eq!(setup.boundary_x.len(), (120 + 4) * (60 + 2) - 120 * 60);
        assert_eq!(s.wall_estimate(), setup.boundary_x.len() as u64);
        assert_eq!(s.fluid_estimate(), 800);
        assert_eq!(s.grid_geometry().unwrap().dims[2], 1);
        assert_eq!(s.particle_mass(), 1000.0 * 0.02 * 0.02);
        assert_eq!(s.kernel().sigma(), crate::kernel::CubicSpline::with_dimensions(0.04, 2).sigma());
        assert_eq!(Scene::from_toml("again", &s.to_toml(), &[]).unwrap(), s);
        let o = |k: &str, v: &str| vec![(k.to_string(), v.to_string())];
        let err = |scene: &str, ov: Vec<(String, String)>| Scene::load(scene, &ov).unwrap_err().to_string();
        let e = err("dam_break_mm_2d", o("fluid.0.velocity", "[1.0, 0.0, 0.0]"));
        assert!(e.contains("`fluid.0.velocity` has 3 components in a 2D scene"), "{e}");
        let e = err("dam_break_mm", o("domain.max", "[2.4, 1.2]"));
        assert!(e.contains("`domain.max` has 2 components in a 3D scene"), "{e}");
        let e = err("dam_break_mm", o("simulation.dimensions", "4"));
        assert!(e.contains("simulation.dimensions must be 2 or 3"), "{e}");
        let e = err("dam_break_mm_2d", o("fluid.0.max", "[3.0, 0.8]"));
        assert!(e.contains("lies outside the domain [[0.0, 0.0], [2.4, 1.2]]"), "{e}");
        // An obstacle is a ring of wall_layers lines, hollow inside: 10 x 10 spacings; its
        // particles have its friction, the walls the domain's.
        let ob = [o("obstacle", "[{min = [1.0, 0.0], max = [1.2, 0.2], friction = 0.02}]"), o("domain.friction", "0.01")].concat();
        let ob = Scene::load("dam_break_mm_2d", &ob).unwrap();
        let bx = ob.build().boundary_x;
        assert_eq!(bx.len() - setup.boundary_x.len(), 10 * 10 - 6 * 6);
        assert_eq!(bx.iter().filter(|&&b| ob.friction_at(b) == 0.02).count(), 10 * 10 - 6 * 6);
        assert_eq!(bx.iter().filter(|&&b| ob.friction_at(b) == 0.01).count(), setup.boundary_x.len());
        let e = err("dam_break_mm_2d", o("domain.friction", "-1"));
        assert!(e.contains("domain.friction must be zero or positive"), "{e}");
    }

    #[test]
    fn malformed_toml_reports_line_and_column() {
        let e = Scene::from_toml("bad.toml", "[simulation]\nspacing = 0.1\ntime_step = = 2\n", &[]).unwrap_err();
        let msg = e.to_string();
        assert!(msg.starts_with("bad.toml:3:"), "{msg}");
        assert!(!msg.contains('\n'));
    }

    /// A fixed time step below the default min_time_step (1e-4 s) was refused, though
    /// min_time_step bounds only the adaptive step.
    #[test]
    fn issue_fixed_time_step_below_min_time_step_is_valid() {
        let o = |k: &str, v: &str| (k.to_string(), v.to_string());
        let s = Scene::load("breaking_dam", &[o("simulation.time_step", "5e-5")]).unwrap();
        assert_eq!(s.simulation.time_step, 5e-5);
        let e = Scene::load("breaking_dam", &[o("simulation.time_step", "5e-5"), o("simulation.adaptive_time_step", "true")])
            .unwrap_err()
            .to_string();
        assert!(e.contains("simulation.min_time_step must be positive and at most"), "{e}");
        let s = Scene::load(
            "breaking_dam",
            &[o("simulation.time_step", "5e-5"), o("simulation.adaptive_time_step", "true"), o("simulation.min_time_step", "1e-5")],
        );
        assert!(s.is_ok());
    }

    /// `--set simulation.scale=1e6` was refused with "18446744073709551615 fluid and about
    /// 0 wall particles": a saturated count printed as a number, and the wall count lost
    /// to a subtraction of two saturated products.
    #[test]
    fn issue_huge_scale_reports_honest_counts() {
        let o = |v: &str| vec![("simulation.scale".to_string(), v.to_string())];
        for scale in ["1e6", "300", "1e12"] {
            let e = Scene::load("breaking_dam", &o(scale)).unwrap_err().to_string();
            assert!(!e.contains("18446744073709551615"), "{e}");
            assert!(!e.contains(" 0 wall"), "{e}");
            assert!(e.contains("simulation.scale"), "{e}");
            assert!(!e.contains('\n'), "{e}");
        }
        // Counts that fit stay exact, and the wall count grows with the domain.
        let mut s = Scene::load("breaking_dam", &[]).unwrap();
        let walls = s.wall_estimate();
        let b = s.build();
        assert_eq!(s.fluid_estimate(), b.fluid_x.len() as u64);
        assert_eq!(walls, b.boundary_x.len() as u64, "breaking_dam has no obstacles");
        s.simulation.scale = 1e6;
        assert!(s.wall_estimate() > walls && s.fluid_estimate() > MAX_PARTICLES);
        assert_eq!(count_text(u64::MAX), "more than 1.8e19");
        assert_eq!(count_text(12_345), "12345");
    }

    /// A scene too large for the machine's memory aborted in the allocator; now it is
    /// refused with the numbers.
    #[test]
    fn issue_cpu_memory_is_checked_before_allocating() {
        let s = Scene::load("breaking_dam", &[]).unwrap();
        let keys = s.grid_geometry().unwrap().key_count as u64;
        let need = s.cpu_memory_estimate(keys);
        assert!(need > CPU_BYTES_PER_FLUID * s.fluid_estimate());
        assert!(s.check_memory_against(None).is_ok(), "unknown memory: no check");
        assert!(s.check_memory_against(Some(need)).is_ok());
        let e = s.check_memory_against(Some(need - 1)).unwrap_err();
        assert!(matches!(e, Error::Scene(_)), "{e:?}");
        let msg = e.to_string();
        let expect = format!(
            "scene `breaking_dam` needs about {} MiB of memory ({} fluid, {} wall particles) but the machine has {} MiB available",
            need.div_ceil(1 << 20),
            s.fluid_estimate(),
            s.wall_estimate(),
            (need - 1) >> 20
        );
        assert!(msg.starts_with(&expect), "{msg}");
        assert!(msg.ends_with("raise simulation.spacing or lower simulation.scale") && !msg.contains('\n'), "{msg}");
        let meminfo = "MemTotal:       24683536 kB\nMemFree:         1000 kB\nMemAvailable:   23814024 kB\n";
        assert_eq!(parse_mem_available(meminfo), Some(23814024 * 1024));
        assert_eq!(parse_mem_available("MemTotal: 5 kB\n"), None);
        // This machine's own figure, where there is one, is positive.
        if let Some(a) = available_memory() {
            assert!(a > 0);
        }
    }

    /// A fluid block or domain that is not a whole number of spacings was cut or grown
    /// silently.
    #[test]
    fn issue_geometry_warnings_name_cut_blocks_and_grown_domains() {
        let mut s = Scene::load("breaking_dam", &[]).unwrap();
        s.simulation.spacing = 0.025;
        s.domain.min = [0.0; 3];
        s.domain.max = [2.0, 1.0, 1.0];
        s.fluids = vec![FluidBlock { min: [0.0; 3], max: [1.0, 0.6, 0.6], velocity: [0.0; 3] }];
        s.obstacles.clear();
        s.validate().unwrap();
        assert!(s.geometry_warnings().is_empty(), "{:?}", s.geometry_warnings());
        s.fluids[0].max[0] = 1.228;
        s.domain.max[2] = 1.01;
        s.validate().unwrap();
        let w = s.geometry_warnings();
        assert_eq!(w.len(), 2, "{w:?}");
        assert_eq!(
            w[0],
            "fluid block 0: 1.228 x 0.6 x 0.6 m is built as 1.225 x 0.6 x 0.6 m (49 x 24 x 24 spacings), \
             0.24 % less water: make its size a multiple of simulation.spacing = 0.025 m"
        );
        assert_eq!(s.build().fluid_x.len(), 49 * 24 * 24);
        assert!(
            w[1].starts_with("domain: 2 x 1 x 1.01 m is built as 2 x 1 x 1.025 m (80 x 40 x 41 spacings), 1.49 % more volume"),
            "{}",
            w[1]
        );
        let b = s.build();
        assert!((b.domain_max.z - 1.025).abs() < 1e-5);
    }

    #[test]
    fn geometry_errors() {
        let base = Scene::load("breaking_dam", &[]).unwrap();
        let mut s = base.clone();
        s.fluids.clear();
        assert!(s.validate().unwrap_err().to_string().contains("no fluid"));
        let mut s = base.clone();
        s.fluids[0].max[0] = 1e3;
        assert!(s.validate().unwrap_err().to_string().contains("outside the domain"));
        let mut s = base.clone();
        s.obstacles.push(Obstacle { min: s.fluids[0].min, max: s.fluids[0].max, friction: 0.0 });
        assert!(s.validate().unwrap_err().to_string().contains("overlaps obstacle"));
        let mut s = base;
        s.fluids.push(s.fluids[0].clone());
        assert!(s.validate().unwrap_err().to_string().contains("overlap"));
    }

    #[test]
    fn scale_grows_particle_count_as_its_cube() {
        let o = |v: &str| vec![("simulation.scale".to_string(), v.to_string())];
        let n1 = Scene::load("breaking_dam", &o("1")).unwrap().build().fluid_x.len() as f64;
        let n2 = Scene::load("breaking_dam", &o("2")).unwrap().build().fluid_x.len() as f64;
        assert!((n2 / n1 - 8.0).abs() < 0.8, "{n1} -> {n2}");
    }
}
