//! Hardware-independent counts of the GPU's 27-cell neighbour walk, which every walking
//! pass repeats: candidates visited (every particle of the 27 cells) against neighbours
//! found (|r| < h), fluid and boundary, per fluid particle, on a scene's initial lattice
//! and after `steps` rayon steps (the same positions the GPU would walk, to rounding).
//!
//! `cargo run --release -p iisph-core --example walk_counts -- [scene] [steps] [KEY=VALUE...]`

mod common;

use common::Tank;
use iisph_core::grid::CellRanges;
use iisph_core::Scene;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let name = args.first().map(String::as_str).unwrap_or("breaking_dam");
    let steps: u64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(0);
    let scene = Scene::load(name, &common::overrides(&args[args.len().min(2)..])).expect("a scene");
    let Tank { grid, x, ranges, boundary } = Tank::after_steps(&scene, steps);
    let h2 = scene.support_radius().powi(2);
    let count = |set: &[glam::Vec3], r: &CellRanges, p| {
        let (mut candidates, mut found) = (0u64, 0u64);
        grid.for_each_neighbour(r, set, p, f32::INFINITY, |j, _| {
            candidates += 1;
            found += ((p - set[j]).length_squared() < h2) as u64;
        });
        (candidates, found)
    };
    let (mut fc, mut ff, mut bc, mut bf) = (0u64, 0u64, 0u64, 0u64);
    for &p in &x {
        let (c, f) = count(&x, &ranges, p);
        let (c2, f2) = count(&boundary.x, &boundary.ranges, p);
        (fc, ff, bc, bf) = (fc + c, ff + f, bc + c2, bf + f2);
    }
    let n = x.len() as f64;
    println!("scene,steps,fluid,fluid_candidates,fluid_neighbours,boundary_candidates,boundary_neighbours,candidates_per_neighbour");
    println!(
        "{name},{steps},{},{:.1},{:.1},{:.1},{:.1},{:.2}",
        x.len(),
        fc as f64 / n,
        ff as f64 / n,
        bc as f64 / n,
        bf as f64 / n,
        (fc + bc) as f64 / (ff + bf) as f64
    );
}
