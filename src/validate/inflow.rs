//! `inflow`: emitters and drains (`[[emitter]]`, `[[drain]]`). A 2D line jet's and a 3D
//! disc jet's mass flux against rho0 A v, and a tank fed by a jet and drained over a weir:
//! its level holds and what drains is what is emitted (`validation/inflow/`).

use super::*;

/// At the scenes' spacings (`--quick`) or half of them: the jets' mass flux under the
/// nozzle (2D over 0.3-0.8 s, 3D over 0.3-0.7 s) within 2 % of rho0 A v, and over 2-5 s of
/// the weir tank the mean level of its two halves within half a spacing and the drained
/// particles within 5 % of the emitted.
pub(super) fn inflow(out: &Path, quick: bool) -> Result<Verdict, CliError> {
    let scene = |text: &str, name: &str| -> Result<Scene, CliError> {
        let mut s = Scene::from_toml(name, text, &[])?;
        if !quick {
            let fine = [("simulation.spacing".to_string(), format!("{}", 0.5 * s.simulation.spacing))];
            s = Scene::from_toml(name, text, &fine)?;
        }
        Ok(s)
    };
    let jet = scene(v::JET_2D, "jet_2d")?;
    let s2 = jet.simulation.spacing;
    let flux_2d = v::mass_flux(jet, 0.48, 0.3, 0.8, Exec::Rayon)?;
    let disc = scene(v::DISC_3D, "disc_3d")?;
    let s3 = disc.simulation.spacing;
    let flux_3d = v::mass_flux(disc, 0.45, 0.3, 0.7, Exec::Rayon)?;
    let weir = scene(v::WEIR_2D, "weir_2d")?;
    let run = v::weir_run(weir, 2.0, 5.0, Exec::Rayon)?;
    let (want_2d, want_3d) = (100.0, 1000.0 * std::f64::consts::PI * 0.01);
    let off = |got: f64, want: f64| got / want - 1.0;
    let flux_ok = off(flux_2d, want_2d).abs() < 0.02 && off(flux_3d, want_3d).abs() < 0.02;
    let level_ok = (run.mean_first - run.mean_second).abs() < 0.5 * s2 as f64;
    let balance = run.drained as f64 / run.emitted.max(1) as f64 - 1.0;
    let balance_ok = balance.abs() < 0.05;
    let mut csv = String::from("t_s,level_m\n");
    for (t, l) in &run.levels {
        let _ = writeln!(csv, "{t:.3},{l:.5}");
    }
    write_file(&out.join("inflow_weir.csv"), &csv)?;
    let flux_csv = format!(
        "case,spacing_m,measured_kg_per_s,rho0_a_v_kg_per_s\njet_2d,{s2},{flux_2d:.4},{want_2d:.4}\ndisc_3d,{s3},{flux_3d:.4},{want_3d:.4}\n"
    );
    write_file(&out.join("inflow_flux.csv"), &flux_csv)?;
    let c = Chart {
        title: "A tank fed by a jet and drained over a weir",
        x_label: "t (s)",
        y_label: "level (mm)",
        log_x: false,
        log_y: false,
        hline: Some((200.0, "the weir's crest")),
    };
    let levels = run.levels.iter().map(|&(t, l)| (t, 1e3 * l)).collect();
    chart::save(&out.join("inflow.png"), &c, &[Series::line("level at x = 0.6 m", levels)])?;
    let line = format!(
        "jets' mass flux {:+.2} % (2D line, {flux_2d:.2} of {want_2d:.2} kg/s/m) and {:+.2} % (3D disc, {flux_3d:.2} of {want_3d:.2} kg/s) of rho0 A v (within 2 %: {}); weir tank level {:.4} then {:.4} m (within half a spacing: {}), {} drained of {} emitted over 2-5 s ({:+.1} %, within 5 %: {})",
        100.0 * off(flux_2d, want_2d),
        100.0 * off(flux_3d, want_3d),
        if flux_ok { "yes" } else { "no" },
        run.mean_first,
        run.mean_second,
        if level_ok { "yes" } else { "no" },
        run.drained,
        run.emitted,
        100.0 * balance,
        if balance_ok { "yes" } else { "no" }
    );
    Ok(Verdict { case: "inflow", pass: flux_ok && level_ok && balance_ok, line })
}
