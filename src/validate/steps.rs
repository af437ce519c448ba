//! `steps`: every bundled scene on fixed and adaptive steps to an end time off the step
//! grid.

use super::*;

/// The stability sweep of the time stepping: every bundled scene (`--quick`: at scale
/// 0.4, the 2D and the tank as they are) on fixed and adaptive steps, on rayon, to
/// 0.8137 s (off every scene's step grid, past every first impact). A run holds when it
/// ends without error at exactly that time with the measured mean compression at most
/// 2 eta at every step (IISPH). The CSV lists per run the steps, retakes, the worst
/// compression, and the largest speed in units of sqrt(2 g H). The verdict: every run holds.
pub(super) fn steps(out: &Path, quick: bool) -> Result<Verdict, CliError> {
    let until = 0.8137;
    let mut csv =
        String::from("scene,adaptive,status,steps,retaken,worst_avg_density_error_over_eta,max_speed_over_sqrt_2gH,wall_s,error\n");
    let (mut held, mut runs, mut worst_line) = (0, 0, String::new());
    for (name, _) in iisph_core::scene::BUNDLED {
        for adaptive in [false, true] {
            let mut o = vec![("simulation.adaptive_time_step", adaptive.to_string()), ("simulation.end_time", until.to_string())];
            if quick && !name.ends_with("_2d") && *name != "hydrostatic" {
                o.push(("simulation.scale", "0.4".into()));
            }
            let scene = load(name, &o)?;
            let (eta, g) = (scene.solver.eta, Vec3::from(scene.simulation.gravity).length());
            let free_fall = (2.0 * g * scene.domain_height()).sqrt();
            let started = Instant::now();
            let (mut sim, _) = Solver::new(Backend::Rayon, scene)?;
            let (mut worst, mut fastest, mut retaken, mut error) = (0.0f32, 0.0f32, 0u64, String::new());
            while sim.time() < until {
                match sim.step_until(until) {
                    Ok(st) => {
                        worst = worst.max(st.avg_density_error);
                        fastest = fastest.max(st.max_speed);
                        retaken += st.rejected as u64;
                    }
                    Err(e) => {
                        error = e.to_string();
                        break;
                    }
                }
            }
            let ok = error.is_empty() && sim.time() == until && worst <= 2.0 * eta;
            runs += 1;
            held += ok as u32;
            if !ok && worst_line.is_empty() {
                worst_line = format!("{name} adaptive={adaptive}: {}", if error.is_empty() { "compression".into() } else { error.clone() });
            }
            let _ = writeln!(
                csv,
                "{name},{adaptive},{},{},{retaken},{:.3},{:.3},{:.1},{}",
                if ok { "held" } else { "failed" },
                sim.steps(),
                worst / eta,
                fastest / free_fall,
                started.elapsed().as_secs_f64(),
                error.replace(',', ";")
            );
        }
    }
    write_file(&out.join("steps.csv"), &csv)?;
    let line = format!(
        "{held} of {runs} runs (every bundled scene, fixed and adaptive, to {until} s) held{}",
        if worst_line.is_empty() { String::new() } else { format!("; first failure: {worst_line}") }
    );
    Ok(Verdict { case: "steps", pass: held == runs, line })
}
