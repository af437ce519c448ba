//! The pass table (crates/iisph-gpu/src/passes.rs) against the shaders, reflected by
//! naga; no GPU needed. A row that disagrees with its WGSL fails here, not as a wgpu
//! validation error at run time (or, for a wrong access or type, silently).

use iisph_gpu::{Access, Elem, PassDecl, ARRAYS, PASSES};
use naga::{AddressSpace, ScalarKind, StorageAccess, TypeInner};

/// Does a WGSL type hold the declared array's elements?
fn fits(elem: Elem, module: &naga::Module, ty: naga::Handle<naga::Type>) -> bool {
    let t = &module.types[ty];
    let scalar = |inner: &TypeInner, kind: ScalarKind| matches!(inner, TypeInner::Scalar(s) if s.kind == kind && s.width == 4);
    let atomic = |inner: &TypeInner| matches!(inner, TypeInner::Atomic(s) if s.kind == ScalarKind::Uint);
    match (&t.inner, elem) {
        (TypeInner::Struct { .. }, Elem::Params) => t.name.as_deref() == Some("Params"),
        (TypeInner::Struct { .. }, Elem::Stats) => t.name.as_deref() == Some("SolveStats"),
        (TypeInner::Array { base, .. }, _) => {
            let b = &module.types[*base].inner;
            match elem {
                Elem::Vec4 => {
                    matches!(b, TypeInner::Vector { size: naga::VectorSize::Quad, scalar } if scalar.kind == ScalarKind::Float && scalar.width == 4)
                }
                Elem::F32 | Elem::Vec3 => scalar(b, ScalarKind::Float),
                Elem::U32 => scalar(b, ScalarKind::Uint) || atomic(b),
                // The particle passes update the stats' words with atomics.
                Elem::Stats => atomic(b),
                Elem::Params => false,
            }
        }
        _ => false,
    }
}

/// What is wrong with `rows` against their shaders, one line each (empty: nothing).
fn problems(rows: &[PassDecl]) -> Vec<String> {
    let mut out = Vec::new();
    for row in rows {
        let text = iisph_gpu::shader_source(row.file);
        let module = naga::front::wgsl::parse_str(&text).unwrap_or_else(|e| panic!("{}: {}", row.file, e.emit_to_string(&text)));
        let info = naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::all())
            .validate(&module)
            .unwrap_or_else(|e| panic!("{}: {e:?}", row.file));
        let at = |what: &str| format!("{} ({}): {what}", row.entry, row.file);
        let Some(ep) = module.entry_points.iter().position(|e| e.name == row.entry) else {
            out.push(at("no such entry point"));
            continue;
        };
        let used = info.get_entry_point(ep);
        let declared: Vec<_> = row.bindings().collect();
        for (number, b) in declared.iter().enumerate() {
            let Some((_, g)) = module
                .global_variables
                .iter()
                .find(|(_, g)| g.binding.as_ref().is_some_and(|r| r.group == 0 && r.binding == number as u32))
            else {
                out.push(at(&format!("binding {number} `{}` is not in the shader", b.name)));
                continue;
            };
            let name = g.name.as_deref().unwrap_or("?");
            if name != b.name {
                out.push(at(&format!("binding {number} is `{name}` in the shader, `{}` in the table", b.name)));
            }
            let access = match g.space {
                AddressSpace::Uniform => Some(Access::Uniform),
                AddressSpace::Storage { access } if access.contains(StorageAccess::STORE) => Some(Access::ReadWrite),
                AddressSpace::Storage { .. } => Some(Access::Read),
                _ => None,
            };
            if access != Some(b.access) {
                out.push(at(&format!("binding {number} `{name}` is {access:?} in the shader, {:?} in the table", b.access)));
            }
            match ARRAYS.iter().find(|a| a.name == b.name) {
                Some(a) if fits(a.elem, &module, g.ty) => {}
                Some(a) => out.push(at(&format!("binding {number} `{name}`: the shader's type does not hold {:?} elements", a.elem))),
                None => out.push(at(&format!("binding {number} `{}` is no declared array", b.name))),
            }
        }
        // Nothing the entry point uses may be left out of its row.
        for (h, g) in module.global_variables.iter() {
            if let Some(r) = &g.binding {
                if !used[h].is_empty() && r.binding as usize >= declared.len() {
                    out.push(at(&format!(
                        "uses binding {} `{}`, which the table does not declare",
                        r.binding,
                        g.name.as_deref().unwrap_or("?")
                    )));
                }
            }
        }
    }
    out
}

#[test]
fn every_pass_table_row_matches_its_shader() {
    let found = problems(PASSES);
    assert!(found.is_empty(), "the pass table and the shaders disagree:\n{}", found.join("\n"));
    eprintln!("{} passes, {} bindings checked", PASSES.len(), PASSES.iter().map(|p| p.bindings().count()).sum::<usize>());
}

/// The check can fail: a row with one binding's access changed, and one with two
/// bindings swapped, are each caught.
#[test]
fn a_row_that_disagrees_with_its_shader_is_caught() {
    let row = *PASSES.iter().find(|p| p.entry == "compute_aii").unwrap();
    let mut own = row.own.to_vec();
    own[0].access = Access::ReadWrite;
    let wrong_access = PassDecl { own: Box::leak(own.into_boxed_slice()), ..row };
    let found = problems(&[wrong_access]);
    eprintln!("{found:?}");
    assert!(found.iter().any(|p| p.contains("`v_new` is Some(Read) in the shader, ReadWrite in the table")), "{found:?}");
    let mut own = row.own.to_vec();
    own.swap(0, 2);
    let swapped = PassDecl { own: Box::leak(own.into_boxed_slice()), ..row };
    let found = problems(&[swapped]);
    eprintln!("{found:?}");
    assert!(found.iter().any(|p| p.contains("binding 8 is `v_new` in the shader, `d_ii` in the table")), "{found:?}");
}

/// The prelude hands WGSL the numbers Rust defines, to the bit: each constant, as naga
/// reads it, equals the Rust value.
#[test]
fn prelude_constants_are_the_rust_values() {
    let text = iisph_gpu::wgsl::prelude();
    let module = naga::front::wgsl::parse_str(&text).unwrap();
    let value = |name: &str| -> naga::Literal {
        let (_, c) = module.constants.iter().find(|(_, c)| c.name.as_deref() == Some(name)).unwrap_or_else(|| panic!("no {name}"));
        match module.global_expressions[c.init] {
            naga::Expression::Literal(l) => l,
            ref e => panic!("{name} is {e:?}"),
        }
    };
    let f32s = [
        ("COINCIDENT", iisph_core::kernel::COINCIDENT),
        ("VISCOSITY_SOFTENING", iisph_core::passes::VISCOSITY_SOFTENING),
        ("A_II_LIMIT", iisph_core::passes::A_II_LIMIT),
    ];
    for (name, rust) in f32s {
        assert_eq!(value(name), naga::Literal::F32(rust), "{name}");
        let naga::Literal::F32(v) = value(name) else { unreachable!() };
        assert_eq!(v.to_bits(), rust.to_bits(), "{name}");
    }
    let u32s = [
        ("WORKGROUP_SIZE", iisph_gpu::wgsl::WORKGROUP_SIZE),
        ("SORT_BLOCK", iisph_gpu::wgsl::SORT_BLOCK),
        ("INVALID_KEY", iisph_core::grid::INVALID_KEY),
        ("FLYING_KEY", iisph_core::sim::FLYING_KEY),
        ("LOST_KEY", iisph_core::sim::LOST_KEY),
        ("STAT_MAX_SPEED", (std::mem::offset_of!(iisph_gpu::SolveStats, max_speed) / 4) as u32),
        ("STAT_OUTSIDE", (std::mem::offset_of!(iisph_gpu::SolveStats, outside) / 4) as u32),
    ];
    for (name, rust) in u32s {
        assert_eq!(value(name), naga::Literal::U32(rust), "{name}");
    }
    eprintln!("{text}");
}
