//! Coarse validation that fails if the physics regresses (the full study is
//! `iisph validate`, reported in VALIDATION.md).

use iisph_core::validation::{dam_break_run, front_error, interpolate, parse_xy, FRONT_TABLES, RESIDUAL_HEIGHT};
use iisph_core::Exec;

/// The dam break in 2D at a/20 (800 particles) against Martin & Moyce's tables: at T = 1, 2
/// and 3 the simulated front is ahead of the experiment (as inviscid models are: the
/// experiment's gate opening and floor friction slow its front) by no more than 0.4 a,
/// four particle spacings, and the residual column height is within 0.05 of the initial
/// height until tau = 2.3. The RMS front error over the tables stays under 0.3 a.
#[test]
fn dam_break_front_follows_martin_and_moyce() {
    let run = dam_break_run("dam_break_mm_2d", 0.02, 3.4, Exec::Rayon, &[]).unwrap();
    let data = parse_xy(FRONT_TABLES);
    for t in [1.0, 2.0, 3.0] {
        let (sim, exp) = (interpolate(&run.front, t).unwrap(), interpolate(&data, t).unwrap());
        eprintln!("T = {t}: Z simulated {sim:.3}, measured {exp:.3} ({:+.3} a)", sim - exp);
        assert!(sim >= exp - 0.1 && sim <= exp + 0.4, "T = {t}: front Z {sim:.3} vs measured {exp:.3}");
    }
    let heights = parse_xy(RESIDUAL_HEIGHT);
    for &(tau, h) in heights.iter().filter(|p| p.0 <= 2.3) {
        let sim = interpolate(&run.height, tau).unwrap();
        assert!((sim - h).abs() < 0.05, "tau = {tau}: residual height {sim:.3} vs measured {h:.3}");
    }
    let (rms, max, n) = front_error(&run);
    eprintln!("front error over {n} points: RMS {rms:.3} a, largest {max:.3} a");
    assert!(n == 15 && rms < 0.3, "front RMS error {rms} a");
}
