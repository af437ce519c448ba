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

/// What does not move: the grid and the boundary particles, key-sorted once.
#[derive(Clone, Debug)]
pub struct World {
    pub grid: GridGeometry,
    pub boundary: Boundary,
    /// The box of [`crate::StepStats::escaped`].
    pub box_min: Vec3,
    pub box_max: Vec3,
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
        let boundary = Boundary::new(exec, scene, &grid, setup.boundary_x);
        let (box_min, box_max) = scene.domain_box();
        let clock = Clock { dt_next: params.dt, solver_target: ETA_SAFETY * scene.solver.eta, ..Default::default() };
        Ok(Self { world: World { grid, boundary, box_min, box_max }, params, fluid_x: setup.fluid_x, fluid_v: setup.fluid_v, clock })
    }
}
