//! `iisph view` on a machine without a display.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Without DISPLAY or WAYLAND_DISPLAY, `iisph view` printed winit's error, which starts
/// with a path inside the cargo registry of the machine that built the binary. It must
/// print one plain line, say what to do, and exit non-zero, at once.
#[test]
fn issue_view_without_display_says_so_in_one_line() {
    let mut child = Command::new(env!("CARGO_BIN_EXE_iisph"))
        .args(["view", "breaking_dam", "--set", "simulation.scale=0.55"])
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .env_remove("WAYLAND_SOCKET")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the binary runs");
    let started = Instant::now();
    while child.try_wait().expect("wait").is_none() {
        if started.elapsed() > Duration::from_secs(60) {
            child.kill().expect("kill");
            panic!("iisph view without a display did not return within 60 s");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let o = child.wait_with_output().expect("output");
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    // Scene warnings, if any, are lines of their own; the failure is one line.
    let lines: Vec<&str> = stderr.lines().filter(|l| !l.starts_with("warning")).collect();
    assert_eq!(lines.len(), 1, "{stderr}");
    assert!(lines[0].starts_with("error: iisph view: no display found (set DISPLAY or WAYLAND_DISPLAY"), "{stderr}");
    assert!(lines[0].contains("iisph run --png-every"), "{stderr}");
    assert!(!stderr.contains(".cargo/registry") && !stderr.contains("os error at"), "{stderr}");
}
