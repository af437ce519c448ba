//! `gpu_cpu`: the GPU against the CPU (renders and particle divergence) next to a
//! one-ulp perturbation of the CPU run.

use super::*;

/// Per-frame divergence of two position sets in scene order: (rms, max) in spacings.
fn divergence(a: &[Vec3], b: &[Vec3], spacing: f32) -> (f64, f64) {
    let d: Vec<f64> = a.iter().zip(b).map(|(p, q)| ((*p - *q).length() / spacing) as f64).collect();
    ((d.iter().map(|e| e * e).sum::<f64>() / d.len() as f64).sqrt(), d.iter().cloned().fold(0.0, f64::max))
}

pub(super) fn gpu_cpu(out: &Path, quick: bool) -> Result<Verdict, CliError> {
    // A frame is 1/30 s (10 steps of 3.5 ms), as the thesis's image test ran at 30 FPS; at
    // one step per frame the block of `simple` is still in free fall at frame 150. The
    // thesis's 43 000 particles (scale 1.2) would take about half an hour on lavapipe:
    // the full run uses scale 0.8 (13 000).
    let scale = if quick { "0.5" } else { "0.8" };
    let scene = load("simple", &[("simulation.scale", scale.into()), ("simulation.steps_per_frame", "10".into())])?;
    let spacing = scene.simulation.spacing;
    let ctx = match GpuContext::new() {
        Ok(c) => c,
        Err(e) => return Ok(Verdict { case: "gpu_cpu", pass: false, line: format!("not run: {e}") }),
    };
    let adapter = ctx.adapter_name();
    let mut gpu = GpuSimulation::new(ctx, scene.clone()).map_err(iisph_solver::SolverError::from)?;
    let mut cpu = Simulation::new(scene.clone(), Exec::Rayon)?;
    let mut ulps = ulp_runs(&scene)?;
    let settings = RenderSettings { width: 640, height: 360, ..Default::default() };
    let mut renderer = Renderer::new(gpu.context(), settings).map_err(iisph_solver::SolverError::from)?;
    let spf = scene.simulation.steps_per_frame;
    let mut csv = String::from("frame,gpu_cpu_rms,gpu_cpu_max,ulp_rms,ulp_max\n");
    let mut psnr = String::from("frame,psnr_gpu_cpu_db,psnr_ulp_db,thesis_psnr_db\n");
    let (mut g_rms, mut u_rms, mut g_max, mut u_max) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut psnr_line = Vec::new();
    for frame in 1..=150u32 {
        for _ in 0..spf {
            gpu.step().map_err(iisph_solver::SolverError::from)?;
            cpu.step()?;
            for u in &mut ulps {
                u.step()?;
            }
        }
        let (xg, _) = gpu.state().map_err(iisph_solver::SolverError::from)?;
        let xc = cpu.positions();
        let (gr, gm) = divergence(&xg, &xc, spacing);
        let (ur, um) =
            ulps.iter().map(|u| divergence(&u.positions(), &xc, spacing)).fold((0.0f64, 0.0f64), |a, b| (a.0.max(b.0), a.1.max(b.1)));
        let _ = writeln!(csv, "{frame},{gr:.4e},{gm:.4e},{ur:.4e},{um:.4e}");
        g_rms.push((frame as f64, gr));
        u_rms.push((frame as f64, ur));
        g_max.push((frame as f64, gm));
        u_max.push((frame as f64, um));
        if [50, 100, 150].contains(&frame) {
            let (pg, pu) = compare_renders(out, frame, &mut renderer, &gpu, &cpu, &ulps[0])?;
            let thesis = match frame {
                50 => "",
                100 => "35.2",
                _ => "20.5",
            };
            let _ = writeln!(psnr, "{frame},{pg:.2},{pu:.2},{thesis}");
            psnr_line.push(format!("frame {frame}: GPU {pg:.1} dB, 1-ulp CPU {pu:.1} dB"));
        }
    }
    write_file(&out.join("gpu_cpu_divergence.csv"), &csv)?;
    write_file(&out.join("gpu_cpu_psnr.csv"), &psnr)?;
    let c = Chart {
        title: "Position difference from the CPU run (simple)",
        x_label: "frame",
        y_label: "spacings",
        log_x: false,
        log_y: true,
        hline: None,
    };
    chart::save(
        &out.join("gpu_cpu_divergence.png"),
        &c,
        &[
            Series::line("GPU - CPU, rms", g_rms.clone()),
            Series::line("GPU - CPU, largest", g_max),
            Series::line("CPU 1 ulp - CPU, rms (larger of 2)", u_rms.clone()),
            Series::line("CPU 1 ulp - CPU, largest (of 2)", u_max),
        ],
    )?;
    let (gl, ul) = (g_rms.last().map(|p| p.1).unwrap_or(f64::NAN), u_rms.last().map(|p| p.1).unwrap_or(f64::NAN));
    Ok(Verdict {
        case: "gpu_cpu",
        // Explained when the GPU gap is within the CPU's own rounding sensitivity (x1.5).
        pass: gl <= 1.5 * ul,
        line: format!("{adapter}: frame 150 rms difference GPU {gl:.3e} vs 1-ulp CPU {ul:.3e} spacings; {}", psnr_line.join(", ")),
    })
}

/// Two CPU runs of `scene` whose initial positions differ from the scene's by one ulp (up,
/// down): how far rounding alone takes a run (one is not enough: see
/// crates/iisph-gpu/tests/gpu.rs).
fn ulp_runs(scene: &Scene) -> Result<Vec<Simulation>, CliError> {
    let mut ulps = Vec::new();
    for up in [true, false] {
        let mut sim = Simulation::new(scene.clone(), Exec::Rayon)?;
        let nudge = |c: f32| if up { c.next_up() } else { c.next_down() };
        let x0: Vec<Vec3> = sim.positions().iter().map(|p| Vec3::new(nudge(p.x), nudge(p.y), nudge(p.z))).collect();
        let v0 = sim.velocities();
        sim.set_state(&x0, &v0)?;
        ulps.push(sim);
    }
    Ok(ulps)
}

/// Frame `frame` of the GPU run (saved as gpu_cpu_frameN_gpu.png), of the CPU run and of
/// the 1-ulp run, rendered alike: the PSNR of the GPU's and of the 1-ulp run's image
/// against the CPU's, dB.
fn compare_renders(
    out: &Path,
    frame: u32,
    renderer: &mut Renderer,
    gpu: &GpuSimulation,
    cpu: &Simulation,
    ulp: &Simulation,
) -> Result<(f64, f64), CliError> {
    let e = iisph_solver::SolverError::from;
    let mut render = |s: &Simulation| -> Result<Vec<u8>, CliError> {
        let (x, vel, p) = (s.positions(), s.velocities(), s.pressures());
        renderer.render(gpu.context(), s.scene(), Particles::Cpu { x: &x, v: &vel, p: &p, boundary: &[] }).map_err(e)?;
        Ok(renderer.read_image(gpu.context()).map_err(e)?.into_raw())
    };
    let img_c = render(cpu)?;
    let img_u = render(ulp)?;
    renderer.render(gpu.context(), gpu.scene(), Particles::Gpu(gpu)).map_err(e)?;
    let img_g = renderer.read_image(gpu.context()).map_err(e)?;
    img_g.save(out.join(format!("gpu_cpu_frame{frame}_gpu.png"))).map_err(|err| crate::chart_io(out, err))?;
    Ok((v::psnr(img_g.as_raw(), &img_c), v::psnr(&img_u, &img_c)))
}
