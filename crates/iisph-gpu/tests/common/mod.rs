//! Shared by the GPU test files.
#![allow(dead_code)]

use iisph_gpu::GpuContext;

/// The adapter, or None (the test skips) when there is none and IISPH_REQUIRE_GPU is
/// unset; with it set (CI), a missing adapter fails the test.
pub fn context() -> Option<GpuContext> {
    match GpuContext::new() {
        Ok(ctx) => {
            eprintln!("adapter: {}", ctx.adapter_name());
            Some(ctx)
        }
        Err(e) if std::env::var_os("IISPH_REQUIRE_GPU").is_none() => {
            eprintln!("skipping GPU test: {e}");
            None
        }
        Err(e) => panic!("IISPH_REQUIRE_GPU is set but {e}"),
    }
}

/// Struct `name` of `shader` (naga's layout) has exactly the Rust twin's size and the
/// fields in `rust` order at the Rust offsets.
pub fn check_layout(shader: &str, name: &str, size: usize, rust: &[(&str, usize)]) {
    let text = iisph_gpu::shader_source(shader);
    let module = naga::front::wgsl::parse_str(&text).unwrap();
    let mut layouter = naga::proc::Layouter::default();
    layouter.update(module.to_ctx()).unwrap();
    let (handle, ty) = module.types.iter().find(|(_, t)| t.name.as_deref() == Some(name)).unwrap();
    let naga::TypeInner::Struct { members, span } = &ty.inner else { panic!("{name} is not a struct") };
    assert_eq!(*span as usize, size, "{name}: size");
    assert_eq!(layouter[handle].size as usize, size, "{name}: size");
    assert_eq!(members.len(), rust.len(), "{name}: field count");
    for (m, (field, offset)) in members.iter().zip(rust) {
        assert_eq!(m.name.as_deref(), Some(*field), "{name}: field order");
        assert_eq!(m.offset as usize, *offset, "{name}: offset of {field}");
    }
}
