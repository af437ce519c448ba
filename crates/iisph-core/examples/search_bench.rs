//! The neighbour lists alone: `NeighbourList::build` of the fluid and the boundary lists on
//! a scene's state after `steps` rayon steps, against the reference build (one 27-cell
//! walk per particle, `GridGeometry::for_each_neighbour`, what `build` replaced),
//! interleaved, best of `reps`. Checks that both give the same lists, bit for bit.
//!
//! `cargo run --release -p iisph-core --example search_bench -- [scene] [steps] [reps] [seq|rayon] [KEY=VALUE...]`

mod common;

use common::Tank;
use iisph_core::grid::{CellRanges, GridGeometry, NeighbourList};
use iisph_core::kernel::CubicSpline;
use iisph_core::{Exec, Scene};
use std::time::Instant;

/// The reference: one walk per query particle, in order, into one list of rows.
struct Reference {
    start: Vec<u32>,
    index: Vec<u32>,
    coef: Vec<f32>,
}

fn reference(grid: &GridGeometry, ranges: &CellRanges, set: &[glam::Vec3], query: &[glam::Vec3], h2: f32, k: &CubicSpline) -> Reference {
    let mut l = Reference { start: vec![0], index: Vec::new(), coef: Vec::new() };
    for &p in query {
        grid.for_each_neighbour(ranges, set, p, h2, |j, r| {
            l.index.push(j as u32);
            l.coef.push(k.grad_coef(r));
        });
        l.start.push(l.index.len() as u32);
    }
    l
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let name = args.first().map(String::as_str).unwrap_or("breaking_dam");
    let steps: u64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(0);
    let reps: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(5);
    let exec = if args.get(3).map(String::as_str) == Some("seq") { Exec::Seq } else { Exec::Rayon };
    let scene = Scene::load(name, &common::overrides(&args[args.len().min(4)..])).expect("a scene");
    let Tank { grid, x, ranges, boundary } = Tank::after_steps(&scene, steps);
    let kernel = scene.kernel();
    let h2 = kernel.h2();
    let (mut best_ref, mut best_build) = (f64::INFINITY, f64::INFINITY);
    let (mut fluid, mut solid) = (NeighbourList::default(), NeighbourList::default());
    for _ in 0..reps {
        let t = Instant::now();
        let rf = reference(&grid, &ranges, &x, &x, h2, &kernel);
        let rb = reference(&grid, &boundary.ranges, &boundary.x, &x, h2, &kernel);
        best_ref = best_ref.min(t.elapsed().as_secs_f64() * 1e3);
        let t = Instant::now();
        fluid.build(exec, &grid, &ranges, &x, &x, h2, &kernel);
        solid.build(exec, &grid, &boundary.ranges, &boundary.x, &x, h2, &kernel);
        best_build = best_build.min(t.elapsed().as_secs_f64() * 1e3);
        for (a, b) in [(&rf, &fluid), (&rb, &solid)] {
            for i in 0..x.len() {
                let range = a.start[i] as usize..a.start[i + 1] as usize;
                let (index, coef) = b.row(i);
                assert_eq!(&a.index[range.clone()], index, "the lists differ");
                assert!(a.coef[range].iter().zip(coef).all(|(p, q)| p.to_bits() == q.to_bits()), "the coefficients differ");
            }
        }
    }
    let pairs = (fluid.pairs() + solid.pairs()) as f64 / x.len() as f64;
    println!("scene,steps,fluid,exec,threads,pairs_per_particle,reference_seq_ms,build_ms,list_bytes_per_particle");
    println!(
        "{name},{steps},{},{exec:?},{},{pairs:.1},{best_ref:.2},{best_build:.2},{:.1}",
        x.len(),
        if exec == Exec::Seq { 1 } else { rayon::current_num_threads() },
        (fluid.memory_bytes() + solid.memory_bytes()) as f64 / x.len() as f64
    );
}
