//! The measured compression of any set of fluid positions in a scene's tank, computed as
//! the solver measures its own (`StepStats::avg_density_error`, `max_density_error`): the
//! density sum with the scene's kernel, particle mass and Akinci boundary, over the
//! particles inside the grid. For comparing another solver's output with ours on equal
//! terms (benches/splishsplash.py).
//!
//! `cargo run --release -p iisph-core --example compression -- SCENE POSITIONS.f32 [KEY=VALUE...]`
//! where the file holds little-endian f32 triples x y z (numpy's `tofile`). Prints
//! `particles,in_grid,mean_compression,max_compression` (fractions, not per cent).

mod common;

use common::Tank;
use iisph_core::grid::NeighbourList;
use iisph_core::passes::{compute_density, Neighbourhood, Params};
use iisph_core::{Exec, Scene};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 2 {
        eprintln!("usage: compression SCENE POSITIONS.f32 [KEY=VALUE...]");
        std::process::exit(2);
    }
    let overrides = common::overrides(&args[2..]);
    let fail = |what: String| -> ! {
        eprintln!("compression: {what}");
        std::process::exit(2)
    };
    let scene = Scene::load(&args[0], &overrides).unwrap_or_else(|e| fail(e.to_string()));
    let bytes = std::fs::read(&args[1]).unwrap_or_else(|e| fail(format!("{}: {e}", args[1])));
    if !bytes.len().is_multiple_of(12) {
        fail(format!("{}: {} bytes is not a whole number of f32 triples", args[1], bytes.len()));
    }
    let f = |c: &[u8]| f32::from_le_bytes(c.try_into().unwrap());
    let all: Vec<glam::Vec3> = bytes.chunks_exact(12).map(|c| glam::Vec3::new(f(&c[0..4]), f(&c[4..8]), f(&c[8..12]))).collect();
    let Tank { grid, x, ranges, boundary } = Tank::new(&scene, all.iter().copied()).unwrap_or_else(|e| fail(e.to_string()));
    let params = Params::from_scene(&scene);
    let h2 = params.kernel.h2();
    let (mut fluid, mut solid) = (NeighbourList::default(), NeighbourList::default());
    fluid.build(Exec::Rayon, &grid, &ranges, &x, &x, h2, &params.kernel);
    solid.build(Exec::Rayon, &grid, &boundary.ranges, &boundary.x, &x, h2, &params.kernel);
    let nb = Neighbourhood {
        fluid: &fluid,
        boundary: &solid,
        boundary_x: &boundary.x,
        boundary_psi: &boundary.psi,
        boundary_friction: &boundary.friction,
        boundary_p: &[],
        boundary_v: &[],
    };
    let mut rho = vec![0.0; x.len()];
    let err = compute_density(Exec::Rayon, &params, &nb, &x, &mut rho);
    println!("particles,in_grid,mean_compression,max_compression");
    println!("{},{},{:.6e},{:.6e}", all.len(), x.len(), err.mean(), err.max);
}
