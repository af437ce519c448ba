//! The scene file's schema: every section and key, with its default (scenes/README.md
//! documents them for users).

use glam::Vec3;
use serde::{Deserialize, Serialize};

/// The scenes bundled into the library, by name, with their TOML text.
pub const BUNDLED: &[(&str, &str)] = &[
    ("breaking_dam", include_str!("../../../../scenes/breaking_dam.toml")),
    ("simple", include_str!("../../../../scenes/simple.toml")),
    ("two_blocks", include_str!("../../../../scenes/two_blocks.toml")),
    ("gallery", include_str!("../../../../scenes/gallery.toml")),
    ("hydrostatic", include_str!("../../../../scenes/hydrostatic.toml")),
    ("dam_break_mm", include_str!("../../../../scenes/dam_break_mm.toml")),
    ("dam_break_mm_2d", include_str!("../../../../scenes/dam_break_mm_2d.toml")),
    ("hydrostatic_2d", include_str!("../../../../scenes/hydrostatic_2d.toml")),
    ("dam_break_pressure_2d", include_str!("../../../../scenes/dam_break_pressure_2d.toml")),
    ("wave_flume_2d", include_str!("../../../../scenes/wave_flume_2d.toml")),
    ("crate_dam_break_2d", include_str!("../../../../scenes/crate_dam_break_2d.toml")),
    ("fountain_2d", include_str!("../../../../scenes/fountain_2d.toml")),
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
    /// Fluid sources (`[[emitter]]`, see `flow.rs`).
    #[serde(default, rename = "emitter", skip_serializing_if = "Vec::is_empty")]
    pub emitters: Vec<super::EmitterSpec>,
    /// Boxes where the fluid leaves (`[[drain]]`).
    #[serde(default, rename = "drain", skip_serializing_if = "Vec::is_empty")]
    pub drains: Vec<super::DrainSpec>,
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
    /// `sqrt(2 |g| H)` plus the largest initial or emitter speed, `H` the domain's extent along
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
    /// IISPH: the fraction of each particle's last pressure the next step's solve starts
    /// from (Ihmsen et al. 2014 and SPlisHSPlasH: 0.5; 0: from zero, 1: all of it).
    #[serde(default = "default_warm_start")]
    pub warm_start: f32,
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
            warm_start: default_warm_start(),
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
    /// Boundary particles per fluid spacing, along and across every wall and box obstacle
    /// (1 to 4; default 1): the walls' lattice is the water's refined `wall_sampling`
    /// times (`scene::WallLattice`), its first layer half a spacing past the face and
    /// `(wall_layers - 1) wall_sampling + 1` layers `spacing / wall_sampling` apart, as
    /// deep as before. A finer wall is smoother to the fluid sliding along it, which damps
    /// waves less with the extrapolated boundary (VALIDATION.md section 6b).
    #[serde(default = "one")]
    pub wall_sampling: u32,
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

/// `[[obstacle]]`: a box, or the sphere, cylinder or mesh inscribed in it, whose surface is
/// lined with `wall_layers` of boundary particles (`scene/shape.rs`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Obstacle {
    pub min: [f32; 3],
    pub max: [f32; 3],
    /// Wall friction of the obstacle's faces, as `domain.friction`.
    #[serde(default)]
    pub friction: f32,
    /// `"box"` (default), `"sphere"` (its box a cube; in 2D a disc, its box a square),
    /// `"cylinder"` (3D; its box square across `axis`), `"mesh"` (3D; the file `mesh`) or
    /// `"polygon"` (2D; its `corners`).
    #[serde(default, skip_serializing_if = "Shape::is_box")]
    pub shape: Shape,
    /// A cylinder's axis: `"x"`, `"y"` (default) or `"z"`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub axis: Option<String>,
    /// A mesh obstacle's file, OBJ or STL (`shape = "mesh"`; relative to the scene file):
    /// a closed triangle mesh, scaled to fill the box along each axis.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mesh: Option<String>,
    /// A polygon's corners, `[[x, y], ...]` (`shape = "polygon"`, 2D), in any units: their
    /// bounding box is mapped onto the obstacle's box.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub corners: Option<Vec<[f32; 3]>>,
    /// A prescribed motion (`[obstacle.motion]`, `scene/motion.rs`); none: the obstacle
    /// stays where it is.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub motion: Option<super::Motion>,
    /// A rigid body (`[obstacle.body]`, `scene/body.rs`): the obstacle moves by the forces
    /// of the water, its weight and its contacts.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub body: Option<super::BodySpec>,
}

impl Obstacle {
    /// Whether it moves: on a path or as a body.
    pub fn moves(&self) -> bool {
        self.motion.is_some() || self.body.is_some()
    }
}

/// The shape of an `[[obstacle]]`, inscribed in its box.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Shape {
    /// The box itself, lined on the fluid's lattice.
    #[default]
    Box,
    /// The sphere inscribed in the box (2D: the disc).
    Sphere,
    /// The cylinder along `axis` inscribed in the box.
    Cylinder,
    /// The closed triangle mesh of `mesh`, scaled to fill the box (3D).
    Mesh,
    /// The simple polygon of `corners`, scaled to fill the box (2D).
    Polygon,
}

impl Shape {
    pub fn is_box(&self) -> bool {
        *self == Shape::Box
    }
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
    /// The fluid's kinetic energy, J (2D: per metre of depth).
    Kinetic,
}

impl ProbeKind {
    pub fn name(self) -> &'static str {
        match self {
            ProbeKind::Level => "level",
            ProbeKind::Pressure => "pressure",
            ProbeKind::Front => "front",
            ProbeKind::Force => "force",
            ProbeKind::Kinetic => "kinetic",
        }
    }

    /// Whether the probe sums the fluid's forces on boundary particles (pressure, force).
    pub fn reads_boundary(self) -> bool {
        matches!(self, ProbeKind::Pressure | ProbeKind::Force)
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
    /// `force`: only the target's boundary particles inside the box `[min, max]` (m,
    /// scaled with the geometry; z ignored in 2D): the load on part of a wall, e.g. the
    /// half of the floor beside one wall. Both or neither.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min: Option<[f32; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max: Option<[f32; 3]>,
    /// Seconds between samples (default: every frame); samples fall on frame ends.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub interval: Option<f64>,
    /// `pressure` and `force`: whether a sample is the mean over the steps since the
    /// probe's previous sample, weighted by each step's length (the impulse over the
    /// interval, as a sensor with a finite response reads it), rather than the value at
    /// the sample's step alone. Default: true for `force`, false for `pressure` (whose
    /// impact peaks the validation reads raw). [`ProbeSpec::averages`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub average: Option<bool>,
}

impl ProbeSpec {
    /// Whether the probe's samples are means over its interval (`average`, by default
    /// for force probes only).
    pub fn averages(&self) -> bool {
        self.average.unwrap_or(self.kind == ProbeKind::Force)
    }

    /// A force probe's region `[min, max]` (unscaled), if it has one: every point when not.
    pub fn region_holds(&self, x: glam::Vec3, scale: f32, planar: bool) -> bool {
        match (self.min, self.max) {
            (Some(lo), Some(hi)) => (0..if planar { 2 } else { 3 }).all(|k| x[k] >= lo[k] * scale && x[k] <= hi[k] * scale),
            _ => true,
        }
    }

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
    pub(super) tangents: [Vec3; 2],
    pub(super) half: f32,
    pub(super) depth: f32,
    pub(super) spacing: f32,
    /// The boundary particles' spacing along the face: `spacing / domain.wall_sampling`.
    pub(super) pitch: f32,
    pub(super) planar: bool,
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

    /// How far boundary particle `x` lies behind the face, m.
    pub fn behind(&self, x: Vec3) -> f32 {
        -(x - self.origin).dot(self.normal)
    }

    /// The boundary's pitch along and across the face: `spacing / domain.wall_sampling`.
    pub fn pitch(&self) -> f32 {
        self.pitch
    }

    /// The face one particle of the first layer stands for: a pitch (2D, per metre of
    /// depth) or a pitch squared. On walls sampled `wall_sampling` times a spacing the
    /// pitch is that much finer, and so is what each particle stands for.
    pub fn face_per_particle(&self) -> f32 {
        if self.planar {
            self.pitch
        } else {
            self.pitch * self.pitch
        }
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
fn default_warm_start() -> f32 {
    0.5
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
