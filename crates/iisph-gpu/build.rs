//! Bundles every WGSL file of shaders/ into the crate (`wgsl::SHADERS`), so that a new
//! shader needs no Rust edit: the pass table names it and the composer finds it.

use std::fmt::Write;

fn main() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shaders");
    println!("cargo:rerun-if-changed={}", dir.display());
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .expect("shaders/ at the workspace root")
        .map(|e| e.expect("a readable shaders/ entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "wgsl"))
        .collect();
    files.sort();
    let mut out = String::from("&[\n");
    for path in &files {
        let name = path.file_name().unwrap().to_str().expect("a UTF-8 shader name");
        let abs = path.canonicalize().expect("a shader path");
        writeln!(out, "    ({name:?}, include_str!({:?})),", abs.display().to_string()).unwrap();
        println!("cargo:rerun-if-changed={}", path.display());
    }
    out.push_str("]\n");
    let target = std::path::Path::new(&std::env::var("OUT_DIR").unwrap()).join("shaders.rs");
    std::fs::write(target, out).expect("OUT_DIR is writable");
}
