//! What every backend builds from a scene before its first step, built once here: the
//! grid, the boundary (key-sorted, with its volumes) and the box of the escaped count
//! ([`World`]), and the solver's constants, the initial fluid and the clock ([`Start`]).
//! The CPU solver keeps the world; the GPU solver uploads it.

use crate::grid::GridGeometry;
use crate::passes::{Boundary, Params};
use crate::scene::Scene;
use crate::timestep::{Clock, ETA_SAFETY};
use crate::{Error, Exec};
use glam::Vec3;

/// The grid and the boundary particles (the still ones key-sorted once, the moving ones
/// placed each step).
#[derive(Clone, Debug)]
pub struct World {
    pub grid: GridGeometry,
    pub boundary: Boundary,
    /// The box of [`crate::StepStats::escaped`].
    pub box_min: Vec3,
    pub box_max: Vec3,
    /// The walls' cores ([`crate::StepStats::breached`]).
    pub breach: crate::scene::BreachZone,
}

/// A scene's world, its solver constants, its fluid in scene order and the clock before
/// the first step.
pub struct Start {
    pub world: World,
    /// `Params::from_scene` (the step loop then sets `dt` and `relax`).
    pub params: Params,
    pub fluid_x: Vec<Vec3>,
    pub fluid_v: Vec<Vec3>,
    /// Step 0 at time 0, wanting `simulation.time_step`, the pressure loop's target
    /// `ETA_SAFETY * eta`.
    pub clock: Clock,
}

impl Start {
    /// Validates `scene` and builds its start: the particles (`Scene::build`), the grid
    /// and the boundary's sort and volumes on `exec`.
    pub fn new(scene: &Scene, exec: Exec) -> Result<Self, Error> {
        scene.validate()?;
        let setup = scene.build();
        let grid = scene.grid_geometry()?;
        let params = Params::from_scene(scene);
        let boundary = Boundary::of_setup(exec, scene, &grid, &setup);
        check_moving_start(scene, &grid, &boundary, &setup.fluid_x)?;
        let (box_min, box_max) = scene.domain_box();
        let clock = Clock { dt_next: params.dt, solver_target: ETA_SAFETY * scene.solver.eta, ..Default::default() };
        let breach = scene.breach_zone();
        Ok(Self {
            world: World { grid, boundary, box_min, box_max, breach },
            params,
            fluid_x: setup.fluid_x,
            fluid_v: setup.fluid_v,
            clock,
        })
    }
}

/// Refuses a moving obstacle whose path does not start where it was built and so puts it
/// onto the water at time 0 (a sine's phase, a first key frame's offset): the first step
/// could not push that water out. Names the obstacle and how many particles it covers.
fn check_moving_start(scene: &Scene, grid: &crate::grid::GridGeometry, b: &Boundary, fluid: &[Vec3]) -> Result<(), Error> {
    let Some(mv) = &b.moving else { return Ok(()) };
    let (s, start) = (scene.simulation.spacing, mv.start);
    let reach = 0.5 * s;
    let mut ranges = crate::grid::CellRanges::new(grid.key_count);
    ranges.build(crate::Exec::Seq, mv.keys.len(), |i| mv.keys[i]);
    let mut covered = 0usize;
    for &p in fluid {
        let mut hit = false;
        grid.for_each_neighbour(&ranges, &b.x[start..], p, reach * reach, |_, _| hit = true);
        covered += hit as usize;
    }
    if covered == 0 {
        return Ok(());
    }
    let k = (0..scene.obstacles.len())
        .find(|&k| scene.path_of(k).is_some_and(|p| p.pose(0.0).offset != Vec3::ZERO || p.pose(0.0).rotation != glam::Quat::IDENTITY));
    let body = (0..scene.obstacles.len()).find(|&k| scene.obstacles[k].body.as_ref().is_some_and(|b| b.angle != 0.0));
    if let (None, Some(k)) = (k, body) {
        return Err(Error::Scene(format!(
            "obstacle {k}, a body turned by its angle, starts within half a spacing of {covered} fluid particles: start it \
             clear of the water"
        )));
    }
    let which = k.map_or("a moving obstacle".to_string(), |k| format!("obstacle {k}"));
    Err(Error::Scene(format!(
        "{which} starts, at t = 0, within half a spacing of {covered} fluid particles: its motion must start where the obstacle \
         is built (a sine's phase 0, a first key frame's offset and angle 0)"
    )))
}
