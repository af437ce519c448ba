//! Splashes fly and fall back: a particle thrown up out of the grid moves ballistically and
//! rejoins the fluid, one thrown over a wall is lost below the floor, and no particle ever
//! rests above the walls, on seq, rayon and gpu alike.

use glam::Vec3;
use iisph_core::Scene;
use iisph_solver::{Backend, Solver, SolverError};

/// A 216-particle tank (hydrostatic at scale 0.3: fluid 0.3 m deep, walls 0.45 m, grid top
/// at 0.7 m) with two particles lifted out of the fluid into the air: one thrown straight
/// up at 4 m/s (its apex, 1.2 m, is above the grid), one thrown over the +x wall, both
/// more than h from everything.
fn scene() -> Scene {
    Scene::load("hydrostatic", &[("simulation.scale".into(), "0.3".into())]).unwrap()
}

const UP: usize = 0;
const OVER: usize = 1;
const STEPS: u64 = 330;

#[test]
fn splashes_fly_fall_back_and_the_lost_are_removed() {
    let scene = scene();
    let grid = scene.grid_geometry().unwrap();
    let grid_top = grid.origin.y + grid.dims[1] as f32 * grid.cell_size;
    let (box_min, box_max) = scene.domain_box();
    let (dt, g) = (scene.simulation.time_step, scene.simulation.gravity[1]);
    let (y0, v0) = (0.4f32, 4.0f32);
    assert!(y0 + v0 * v0 / (2.0 * -g) > grid_top + 0.2, "the throw leaves the grid");
    for backend in [Backend::Seq, Backend::Rayon, Backend::Gpu] {
        let mut sim = match Solver::new(backend, scene.clone()) {
            Ok((s, _)) => s,
            Err(SolverError::NoGpu(e)) if std::env::var_os("IISPH_REQUIRE_GPU").is_none() => {
                eprintln!("no GPU adapter here: {e}");
                continue;
            }
            Err(e) => panic!("{backend:?}: {e}"),
        };
        let iisph_core::io::Fields { mut x, mut v, .. } = sim.fields().unwrap();
        x[UP] = Vec3::new(0.1, y0, 0.15);
        v[UP] = Vec3::new(0.0, v0, 0.0);
        x[OVER] = Vec3::new(0.25, y0, 0.15);
        v[OVER] = Vec3::new(1.5, 2.0, 0.0);
        sim.set_state(&x, &v).unwrap();
        let (mut flew, mut escaped_seen, mut back_at) = (false, 0, None);
        for n in 1..=STEPS {
            let st = sim.step().unwrap();
            let iisph_core::io::Fields { x, v, rho, .. } = sim.fields().unwrap();
            escaped_seen = escaped_seen.max(st.escaped);
            // Until it comes down to the walls' height it meets nothing: symplectic
            // Euler's parabola, y_n = y0 + n dt v0 + g dt^2 n (n + 1) / 2.
            let (nf, dtf) = (n as f32, dt);
            let ballistic = y0 + nf * dtf * v0 + g * dtf * dtf * nf * (nf + 1.0) / 2.0;
            if back_at.is_none() {
                assert!((x[UP].y - ballistic).abs() < 1e-3, "{backend:?} step {n}: y = {} off the parabola {ballistic}", x[UP].y);
            }
            if x[UP].y > grid_top {
                flew = true;
                assert_eq!(rho[UP], 0.0, "{backend:?}: a flying particle has no density");
            }
            if flew && back_at.is_none() && x[UP].y < box_max.y {
                back_at = Some(n);
            }
            for (k, (p, u)) in x.iter().zip(&v).enumerate() {
                assert!(!(p.y > box_max.y && u.length() < 1e-4), "{backend:?} step {n}: particle {k} rests above the walls at {p}");
            }
        }
        let iisph_core::io::Fields { x, v, .. } = sim.fields().unwrap();
        let st = sim.last_stats();
        assert!(flew, "{backend:?}: the particle never left the grid");
        assert!(back_at.is_some(), "{backend:?}: the particle never came back below the wall tops");
        assert!(escaped_seen >= 2, "{backend:?}: both throws were counted outside the box ({escaped_seen})");
        let inside = |p: Vec3| p.cmpge(box_min).all() && p.cmple(box_max).all();
        assert!(inside(x[UP]), "{backend:?}: the particle thrown up is back in the box at {}", x[UP]);
        assert_eq!(st.lost, 1, "{backend:?}: the particle thrown over the wall is lost");
        assert!(
            x[OVER].y < grid.origin.y && x[OVER].x > box_max.x && v[OVER] == Vec3::ZERO,
            "{backend:?}: lost at {} with {}",
            x[OVER],
            v[OVER]
        );
        assert_eq!(st.escaped, 0, "{backend:?}: nothing is outside the box at the end but the lost");
        eprintln!(
            "{backend:?}: back below the wall tops at step {}, lost {}, state {}",
            back_at.unwrap(),
            st.lost,
            sim.state_hash().unwrap()
        );
    }
}
