//! The scene parser and validator on arbitrary text: a scene is either refused with an
//! error or accepted, and an accepted scene's set-up (grid, particles) must succeed
//! without a panic. Set-ups larger than the fuzzer's memory are skipped by count.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let Ok(scene) = iisph_core::Scene::from_toml("fuzz", text, &[]) else { return };
    if scene.particle_estimate() > 200_000 {
        return;
    }
    let _ = scene.grid_geometry();
    let _ = scene.build();
});
