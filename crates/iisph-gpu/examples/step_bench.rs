//! Times GpuSimulation steps on a bundled scene: `step_bench [SCENE] [STEPS] [KEY=VALUE...]`.
//! Prints CSV: adapter, scene, fluid_particles, steps, loop_chunk (env LOOP_CHUNK), mean_step_ms, mean_iterations,
//! worst_avg_density_error, gpu_memory_bytes, mean_render_ms and mean_water_render_ms
//! (10 frames of 1920x1080 in each style, spheres and water, interleaved, drawn from the
//! solver's buffers after the steps; each is the wall time of one submitted frame up to
//! the GPU's end of it), and the GPU time of each pass in the last step (timestamp queries);
//! on stderr, one more frame of each style timed pass by pass.
use iisph_core::Scene;
use iisph_gpu::{GpuContext, GpuSimulation, Particles, RenderSettings, Renderer, Style};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let name = args.get(1).cloned().unwrap_or_else(|| "breaking_dam".into());
    let steps: u32 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(20);
    let overrides: Vec<(String, String)> = args.iter().skip(3).map(|a| iisph_core::scene::parse_override(a).expect("KEY=VALUE")).collect();
    let scene = Scene::load(&name, &overrides).unwrap_or_else(|e| {
        eprintln!("error: {e}");
        std::process::exit(2)
    });
    let ctx = GpuContext::new().unwrap_or_else(|e| {
        eprintln!("error: {e}");
        std::process::exit(4)
    });
    let mut sim = GpuSimulation::new(ctx, scene).expect("set-up");
    // LOOP_CHUNK=k records k pressure iterations per look at the residual (1: the
    // thesis's read-back every iteration); LOOP_CHUNK=profile times each loop pass on its
    // own (see LoopChunk::Profile); unset: adaptive.
    let chunk_env = std::env::var("LOOP_CHUNK").ok();
    let profile = chunk_env.as_deref() == Some("profile");
    let chunk = chunk_env.as_deref().and_then(|k| k.parse().ok());
    if let Some(k) = chunk {
        sim.set_loop_chunk(iisph_gpu::LoopChunk::Fixed(k));
    }
    if profile {
        sim.set_loop_chunk(iisph_gpu::LoopChunk::Profile);
    }
    let (mut ms, mut it, mut worst) = (0.0, 0u32, 0.0f32);
    for k in 0..steps {
        let s = sim.step().expect("step");
        if k > 0 {
            ms += s.physics_ms;
        }
        it += s.iterations;
        worst = worst.max(s.avg_density_error);
        if k < 3 {
            eprintln!("step {k}: {:.2} ms, {} iterations", s.physics_ms, s.iterations);
        }
    }
    let scene = sim.scene().clone();
    let mut renderers = [Style::Spheres, Style::Water].map(|style| {
        let settings = RenderSettings { width: 1920, height: 1080, style, ..Default::default() };
        let mut r = Renderer::new(sim.context(), settings).expect("renderer");
        r.render(sim.context(), &scene, Particles::Gpu(&sim)).expect("render");
        r
    });
    let mut style_ms = [0.0f64; 2];
    for _ in 0..10 {
        for (r, ms) in renderers.iter_mut().zip(&mut style_ms) {
            *ms += r.render(sim.context(), &scene, Particles::Gpu(&sim)).expect("render") / 10.0;
        }
    }
    let [render_ms, water_ms] = style_ms;
    // One more frame of each style with timestamps around its passes (GPU ms per pass).
    for (r, style) in renderers.iter_mut().zip(["spheres", "water"]) {
        if r.profile(sim.context()) {
            r.render(sim.context(), &scene, Particles::Gpu(&sim)).expect("render");
            let passes: Vec<String> = r.pass_ms().iter().map(|(n, ms, f)| format!("{n}={ms:.3} ms/{:.2}M", *f as f64 * 1e-6)).collect();
            let span = r.frame_span_ms().unwrap_or(f64::NAN);
            eprintln!("render passes ({style}, GPU time / fragment-shader invocations): {} span={span:.3} ms", passes.join(" "));
        }
    }
    let passes: Vec<String> = sim.pass_ms().iter().map(|(n, ms)| format!("{n}={ms:.4}")).collect();
    println!("adapter,scene,fluid_particles,steps,loop_chunk,mean_step_ms,mean_iterations,worst_avg_density_error,gpu_memory_bytes,mean_render_ms,mean_water_render_ms,last_step_pass_ms");
    println!(
        "{},{name},{},{steps},{},{:.3},{:.2},{:.5},{},{render_ms:.3},{water_ms:.3},{}",
        sim.adapter_name(),
        sim.fluid_count(),
        if profile { "profile".into() } else { chunk.map(|k: u32| k.to_string()).unwrap_or_else(|| "adaptive".into()) },
        ms / (steps.max(2) - 1) as f64,
        it as f64 / steps as f64,
        worst,
        sim.memory_bytes(),
        passes.join(" ")
    );
    if profile {
        // The least traffic of each loop pass per fluid particle and call: every array it
        // touches read or written once (neighbour reads served from cache), see
        // BENCHMARKS.md. Achieved = those bytes over the pass's GPU time.
        let iterations = sim.last_stats().iterations.max(1) as f64;
        let n = sim.fluid_count() as f64;
        eprintln!("pass,bytes_per_particle,ms_per_iteration,achieved_gb_s");
        for (name, bytes) in LOOP_BYTES {
            if let Some((_, ms)) = sim.pass_ms().iter().find(|(p, _)| *p == name) {
                let per = ms / iterations;
                println!("roofline,{name},{bytes:.3},{per:.4},{:.1}", bytes * n / (per * 1e-3) / 1e9);
            }
        }
    }
}

/// Bytes per particle per call (shaders/compute_sum_dij_pj.wgsl, compute_pressure.wgsl,
/// solve.wgsl): `compute_sum_dij_pj` reads x, d_ii (16 each), rho, p (4 each) and writes t
/// (16): 56; `compute_pressure` reads x, t, d_ii (16 each), p, rho, rho_adv, a_ii (4 each),
/// writes p_next (4) and one partial sum per 256-particle workgroup (4 / 256): 68.016;
/// `accept_pressure` reads p_next and writes p (4 + 4): 8; `reduce_residual` reads the
/// partials (4 / 256): 0.016. Boundary particles, cell ranges and the stats are not counted.
const LOOP_BYTES: [(&str, f64); 4] =
    [("compute_sum_dij_pj", 56.0), ("compute_pressure", 64.0 + 4.0 + PARTIAL), ("accept_pressure", 8.0), ("reduce_residual", PARTIAL)];

/// One f32 partial per workgroup of 256 particles, per particle.
const PARTIAL: f64 = 4.0 / 256.0;
