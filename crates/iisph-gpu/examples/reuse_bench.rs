//! Times simulations made one after another in one process:
//! `reuse_bench SCENE STEPS ROUNDS MODE [KEY=VALUE...]`, MODE `same` (each on the one
//! context, the last dropped first: the viewer's reset), `fresh` (a new context each) or
//! `keep` (the one context, every earlier simulation kept alive). Prints one CSV row per
//! round: mean step ms after the first step, and the GPU time of predict_advection and
//! radix_sort in the last step. WARM=1 starts each from a 0.1 s rayon warm-up through
//! `set_state` (as `iisph bench` does). Between rounds, PAUSE=S sleeps S seconds and
//! BUSY=S keeps every core busy S seconds, the device held and idle either way.
//! MODE `one` steps the one simulation on through every round.
use iisph_core::Scene;
use iisph_gpu::{GpuContext, GpuSimulation};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let name = args.get(1).cloned().unwrap_or_else(|| "breaking_dam".into());
    let steps: u32 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(10);
    let rounds: u32 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(3);
    let mode = args.get(4).cloned().unwrap_or_else(|| "same".into());
    let overrides: Vec<(String, String)> = args.iter().skip(5).map(|a| iisph_core::scene::parse_override(a).expect("KEY=VALUE")).collect();
    let scene = Scene::load(&name, &overrides).expect("scene");
    let warm = std::env::var_os("WARM").map(|_| {
        let mut cpu = iisph_core::Simulation::new(scene.clone(), iisph_core::Exec::Rayon).expect("cpu");
        while cpu.time() < 0.1 - 1e-9 {
            cpu.step().expect("cpu step");
        }
        (cpu.positions(), cpu.velocities())
    });
    let mut ctx = Some(GpuContext::new().expect("context"));
    let mut kept = Vec::new();
    println!("mode,round,fluid_particles,mean_step_ms,predict_advection_ms,radix_sort_ms");
    let secs = |key: &str| std::env::var(key).ok().and_then(|s| s.parse::<f64>().ok()).unwrap_or(0.0);
    let mut one: Option<GpuSimulation> = None;
    for round in 0..rounds {
        if round > 0 {
            std::thread::sleep(std::time::Duration::from_secs_f64(secs("PAUSE")));
            let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
            std::thread::scope(|s| {
                for _ in 0..cores {
                    s.spawn(|| {
                        let (busy, mut x) = (std::time::Instant::now(), 1.0f64);
                        while busy.elapsed().as_secs_f64() < secs("BUSY") {
                            x = std::hint::black_box(x.sqrt() + 1.0);
                        }
                    });
                }
            });
        }
        if let Some(sim) = one.as_mut() {
            let mut ms = 0.0;
            for _ in 0..steps {
                ms += sim.step().expect("step").physics_ms;
            }
            let pass = |name: &str| sim.pass_ms().iter().find(|(n, _)| *n == name).map_or(f64::NAN, |p| p.1);
            println!(
                "{mode},{round},{},{:.3},{:.4},{:.4}",
                sim.fluid_count(),
                ms / steps as f64,
                pass("predict_advection"),
                pass("radix_sort")
            );
            continue;
        }
        let c = match mode.as_str() {
            "fresh" => GpuContext::new().expect("context"),
            "keep" => ctx.as_ref().unwrap().clone(),
            _ => ctx.take().unwrap(),
        };
        let mut sim = GpuSimulation::new(c, scene.clone()).expect("set-up");
        if let Some((x, v)) = &warm {
            sim.set_state(x, v).expect("set_state");
        }
        let mut ms = 0.0;
        for k in 0..steps {
            let s = sim.step().expect("step");
            if k > 0 {
                ms += s.physics_ms;
            }
        }
        let pass = |name: &str| sim.pass_ms().iter().find(|(n, _)| *n == name).map_or(f64::NAN, |p| p.1);
        println!(
            "{mode},{round},{},{:.3},{:.4},{:.4}",
            sim.fluid_count(),
            ms / (steps - 1).max(1) as f64,
            pass("predict_advection"),
            pass("radix_sort")
        );
        match mode.as_str() {
            "keep" => kept.push(sim),
            "one" => one = Some(sim),
            "same" => ctx = Some(sim.context_owned()),
            _ => {}
        }
    }
}
