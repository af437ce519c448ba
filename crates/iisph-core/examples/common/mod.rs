//! What the examples share: `KEY=VALUE` scene overrides from the command line, and a
//! scene's fluid positions key-sorted with their cell ranges and the scene's boundary.
// Each example compiles this module on its own and calls part of it.
#![allow(dead_code)]

use glam::Vec3;
use iisph_core::grid::{CellRanges, GridGeometry};
use iisph_core::passes::Boundary;
use iisph_core::{Exec, Scene, Simulation};

/// The `KEY=VALUE` arguments among `args`, as `Scene::load` takes them.
pub fn overrides(args: &[String]) -> Vec<(String, String)> {
    args.iter().filter_map(|kv| kv.split_once('=').map(|(k, v)| (k.to_string(), v.to_string()))).collect()
}

/// A set of fluid positions in a scene's tank as the solver holds them: the points inside
/// the grid, key-sorted, their cell ranges, and the scene's boundary.
pub struct Tank {
    pub grid: GridGeometry,
    pub x: Vec<Vec3>,
    pub ranges: CellRanges,
    pub boundary: Boundary,
}

impl Tank {
    /// `positions` (in any order) in `scene`'s tank.
    pub fn new(scene: &Scene, positions: impl IntoIterator<Item = Vec3>) -> Result<Self, iisph_core::Error> {
        let grid = scene.grid_geometry()?;
        let mut x: Vec<Vec3> = positions.into_iter().filter(|&p| grid.contains(p)).collect();
        let ranges = CellRanges::sort(&grid, &mut x);
        let boundary = Boundary::new(Exec::Rayon, scene, &grid, scene.build().boundary_x);
        Ok(Self { grid, x, ranges, boundary })
    }

    /// The fluid of `scene` after `steps` rayon steps from its initial state.
    pub fn after_steps(scene: &Scene, steps: u64) -> Self {
        let mut sim = Simulation::new(scene.clone(), Exec::Rayon).expect("a simulation");
        for _ in 0..steps {
            sim.step().expect("a step");
        }
        Self::new(scene, sim.positions()).expect("a grid")
    }
}
