//! The pass table (crates/iisph-gpu/src/passes.rs) against the shaders, reflected by
//! naga; no GPU needed. A row that disagrees with its WGSL fails here, not as a wgpu
//! validation error at run time (or, for a wrong access or type, silently).

use iisph_gpu::{alias_problems, size_problems, Access, Array, Counts, Elem, Len, PassDecl, PipelineDecl, ARRAYS, PASSES, PIPELINES};
use naga::{AddressSpace, ImageClass, ImageDimension, ScalarKind, ShaderStage, StorageAccess, StorageFormat, TypeInner};

/// Does a WGSL type hold the declared elements? Each element type has a WGSL type of its
/// own: `array<f32>` (F32), `array<Packed3>` (Vec3), `array<vec4<f32>>`, `array<u32>` or
/// `array<atomic<u32>>` (U32), and the uniform structs by name.
fn fits(elem: Elem, module: &naga::Module, ty: naga::Handle<naga::Type>) -> bool {
    let t = &module.types[ty];
    let scalar = |inner: &TypeInner, kind: ScalarKind| matches!(inner, TypeInner::Scalar(s) if s.kind == kind && s.width == 4);
    let atomic = |inner: &TypeInner| matches!(inner, TypeInner::Atomic(s) if s.kind == ScalarKind::Uint);
    let named = |name: &str| t.name.as_deref() == Some(name) && matches!(t.inner, TypeInner::Struct { .. });
    match (&t.inner, elem) {
        (TypeInner::Struct { .. }, Elem::Params) => named("Params"),
        (TypeInner::Struct { .. }, Elem::Stats) => named("SolveStats"),
        (TypeInner::Struct { .. }, Elem::SortParams) => named("SortParams"),
        (TypeInner::Struct { .. }, Elem::ScanParams) => named("ScanParams"),
        (TypeInner::Struct { .. }, Elem::RangeParams) => named("RangeParams"),
        (TypeInner::Struct { .. }, Elem::Camera) => named("Camera"),
        (TypeInner::Struct { .. }, Elem::SplatParams) => named("SplatParams"),
        (TypeInner::Struct { .. }, Elem::Water) => named("Water"),
        (TypeInner::Image { dim: ImageDimension::D2, arrayed: false, class }, elem) => matches!(
            (class, elem),
            (ImageClass::Depth { multi: false }, Elem::DepthTexture)
                | (ImageClass::Sampled { kind: ScalarKind::Float, multi: false }, Elem::Texture)
                | (ImageClass::Storage { format: StorageFormat::Rgba8Unorm, .. }, Elem::StorageTexture)
        ),
        (TypeInner::Array { base, .. }, _) => {
            let bt = &module.types[*base];
            let b = &bt.inner;
            match elem {
                Elem::Vec4 => {
                    matches!(b, TypeInner::Vector { size: naga::VectorSize::Quad, scalar } if scalar.kind == ScalarKind::Float && scalar.width == 4)
                }
                Elem::Vec3 => bt.name.as_deref() == Some("Packed3") && matches!(b, TypeInner::Struct { span: 12, .. }),
                Elem::F32 => scalar(b, ScalarKind::Float),
                Elem::U32 => scalar(b, ScalarKind::Uint) || atomic(b),
                // The particle passes update the stats' words with atomics.
                Elem::Stats => atomic(b),
                _ => false,
            }
        }
        _ => false,
    }
}

/// A row of either table as the check sees it: each binding's name, access and element
/// type (None: the name is no declared array).
struct Row {
    entry: &'static str,
    file: &'static str,
    bindings: Vec<(&'static str, Access, Option<Elem>)>,
}

/// The solver's rows, their element types from the array declaration `arrays`.
fn solver_rows(rows: &[PassDecl], arrays: &[Array]) -> Vec<Row> {
    let elem = |name: &str| arrays.iter().find(|a| a.name == name).map(|a| a.elem);
    rows.iter()
        .map(|r| Row { entry: r.entry, file: r.file, bindings: r.bindings().map(|b| (b.name, b.access, elem(b.name))).collect() })
        .collect()
}

fn pipeline_rows(rows: &[PipelineDecl]) -> Vec<Row> {
    rows.iter()
        .map(|r| Row { entry: r.entry, file: r.file, bindings: r.slots.iter().map(|s| (s.name, s.access, Some(s.elem))).collect() })
        .collect()
}

fn parse(file: &str) -> (naga::Module, naga::valid::ModuleInfo) {
    let text = iisph_gpu::shader_source(file);
    let module = naga::front::wgsl::parse_str(&text).unwrap_or_else(|e| panic!("{file}: {}", e.emit_to_string(&text)));
    let info = naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::all())
        .validate(&module)
        .unwrap_or_else(|e| panic!("{file}: {e:?}"));
    (module, info)
}

/// What is wrong with `rows` against their shaders, one line each (empty: nothing).
fn problems(rows: &[Row]) -> Vec<String> {
    let mut out = Vec::new();
    for row in rows {
        let (module, info) = parse(row.file);
        let at = |what: &str| format!("{} ({}): {what}", row.entry, row.file);
        let Some(ep) = module.entry_points.iter().position(|e| e.name == row.entry) else {
            out.push(at("no such entry point"));
            continue;
        };
        let used = info.get_entry_point(ep);
        for (number, &(bname, baccess, belem)) in row.bindings.iter().enumerate() {
            let Some((_, g)) = module
                .global_variables
                .iter()
                .find(|(_, g)| g.binding.as_ref().is_some_and(|r| r.group == 0 && r.binding == number as u32))
            else {
                out.push(at(&format!("binding {number} `{bname}` is not in the shader")));
                continue;
            };
            let name = g.name.as_deref().unwrap_or("?");
            if name != bname {
                out.push(at(&format!("binding {number} is `{name}` in the shader, `{bname}` in the table")));
            }
            let access = match g.space {
                AddressSpace::Uniform => Some(Access::Uniform),
                AddressSpace::Storage { access } if access.contains(StorageAccess::STORE) => Some(Access::ReadWrite),
                AddressSpace::Storage { .. } => Some(Access::Read),
                // Textures: read, or written where they are storage images that store.
                AddressSpace::Handle => match module.types[g.ty].inner {
                    TypeInner::Image { class: ImageClass::Storage { access, .. }, .. } if access.contains(StorageAccess::STORE) => {
                        Some(Access::ReadWrite)
                    }
                    TypeInner::Image { .. } => Some(Access::Read),
                    _ => None,
                },
                _ => None,
            };
            if access != Some(baccess) {
                out.push(at(&format!("binding {number} `{name}` is {access:?} in the shader, {baccess:?} in the table")));
            }
            match belem {
                Some(e) if fits(e, &module, g.ty) => {}
                Some(e) => out.push(at(&format!("binding {number} `{name}`: the shader's type does not hold {e:?} elements"))),
                None => out.push(at(&format!("binding {number} `{bname}` is no declared array"))),
            }
        }
        // Nothing the entry point uses may be left out of its row.
        for (h, g) in module.global_variables.iter() {
            if let Some(r) = &g.binding {
                if !used[h].is_empty() && r.binding as usize >= row.bindings.len() {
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
    let rows: Vec<Row> = solver_rows(PASSES, ARRAYS).into_iter().chain(pipeline_rows(PIPELINES)).collect();
    let found = problems(&rows);
    assert!(found.is_empty(), "the pass table and the shaders disagree:\n{}", found.join("\n"));
    eprintln!("{} rows, {} bindings checked", rows.len(), rows.iter().map(|r| r.bindings.len()).sum::<usize>());
}

/// Every `@compute` entry point of every shader has its row, in the solver's table or the
/// pipelines'; no row names an entry point twice.
#[test]
fn every_compute_entry_point_has_a_row() {
    let declared: Vec<&str> = PASSES.iter().map(|p| p.entry).chain(PIPELINES.iter().map(|p| p.entry)).collect();
    let mut found = Vec::new();
    // The included files (common, neighbours) and the render shaders have no `@compute`.
    for (file, _) in iisph_gpu::SHADERS.iter().filter(|(_, text)| text.contains("@compute")) {
        let (module, _) = parse(file);
        for ep in module.entry_points.iter().filter(|e| e.stage == ShaderStage::Compute) {
            found.push(ep.name.clone());
            assert!(declared.contains(&ep.name.as_str()), "{file}: `@compute fn {}` has no row in passes.rs", ep.name);
        }
    }
    for entry in &declared {
        assert_eq!(declared.iter().filter(|e| *e == entry).count(), 1, "`{entry}` has two rows");
    }
    assert_eq!(found.len(), declared.len(), "{found:?} against {declared:?}");
    eprintln!("{} compute entry points, each with its row", found.len());
}

/// The element check can fail: rho_adv retyped as Vec3 in the array declaration, and a
/// sort slot retyped as F32, are each caught.
#[test]
fn a_wrong_element_type_is_caught() {
    let arrays: Vec<Array> = ARRAYS.iter().map(|a| if a.name == "rho_adv" { Array { elem: Elem::Vec3, ..*a } } else { *a }).collect();
    let found = problems(&solver_rows(PASSES, &arrays));
    eprintln!("{found:?}");
    assert!(
        found.iter().any(|p| p.starts_with("compute_aii") && p.contains("`rho_adv`: the shader's type does not hold Vec3")),
        "{found:?}"
    );
    let v_as_f32: Vec<Array> = ARRAYS.iter().map(|a| if a.name == "v" { Array { elem: Elem::F32, ..*a } } else { *a }).collect();
    let found = problems(&solver_rows(PASSES, &v_as_f32));
    assert!(found.iter().any(|p| p.contains("`v`: the shader's type does not hold F32")), "{found:?}");
    let row = *PIPELINES.iter().find(|p| p.entry == "scatter").unwrap();
    let mut slots = row.slots.to_vec();
    slots[5].elem = Elem::F32;
    let wrong = PipelineDecl { slots: Box::leak(slots.into_boxed_slice()), ..row };
    let found = problems(&pipeline_rows(&[wrong]));
    assert!(found.iter().any(|p| p.contains("`counts`: the shader's type does not hold F32")), "{found:?}");
}

/// The length checks can fail: a buffer smaller than its slot needs, the wrong number of
/// buffers, and an alias grown past its owner (x_new as Vec4 in d_ii's Vec3 buffer).
#[test]
fn a_wrong_length_is_caught() {
    let row = PIPELINES.iter().find(|p| p.entry == "find_ranges").unwrap();
    assert!(size_problems(row, &[16, 400, 64, 64], &[1, 100, 16, 16]).is_empty());
    let short = size_problems(row, &[16, 396, 64, 64], &[1, 100, 16, 16]);
    assert!(short.iter().any(|p| p.contains("`sorted_keys` needs 100 U32 elements (400 bytes), the buffer has 396")), "{short:?}");
    assert!(!size_problems(row, &[16, 400, 64], &[1, 100, 16]).is_empty());
    for fluid in [1, 2, 255, 256, 257, 1000, 65_537, 1_000_000] {
        let counts = Counts { fluid, boundary: 10, moving: 0, body_forces: 0, own_boundary: 0, keys: 64, spread: 12 };
        let found = alias_problems(ARRAYS, &counts);
        assert!(found.is_empty(), "{fluid} particles: {found:?}");
    }
    let grown: Vec<Array> = ARRAYS.iter().map(|a| if a.name == "x_new" { Array { elem: Elem::Vec4, ..*a } } else { *a }).collect();
    let counts = Counts { fluid: 1000, boundary: 10, moving: 0, body_forces: 0, own_boundary: 0, keys: 64, spread: 12 };
    let found = alias_problems(&grown, &counts);
    assert!(found.iter().any(|p| p.contains("`x_new` (16000 bytes") && p.contains("`d_ii`'s buffer (12000 bytes)")), "{found:?}");
    let counts_in_t = ARRAYS.iter().find(|a| a.name == "sort_counts").unwrap();
    assert_eq!((counts_in_t.len, counts_in_t.alias_of), (Len::SortCounts, Some("t")));
}

/// The check can fail: a row with one binding's access changed, and one with two
/// bindings swapped, are each caught.
#[test]
fn a_row_that_disagrees_with_its_shader_is_caught() {
    let row = *PASSES.iter().find(|p| p.entry == "compute_aii").unwrap();
    let mut own = row.own.to_vec();
    own[0].access = Access::ReadWrite;
    let wrong_access = PassDecl { own: Box::leak(own.into_boxed_slice()), ..row };
    let found = problems(&solver_rows(&[wrong_access], ARRAYS));
    eprintln!("{found:?}");
    assert!(found.iter().any(|p| p.contains("`v_new` is Some(Read) in the shader, ReadWrite in the table")), "{found:?}");
    let mut own = row.own.to_vec();
    own.swap(0, 2);
    let swapped = PassDecl { own: Box::leak(own.into_boxed_slice()), ..row };
    let found = problems(&solver_rows(&[swapped], ARRAYS));
    eprintln!("{found:?}");
    assert!(found.iter().any(|p| p.contains("binding 9 is `v_new` in the shader, `d_ii` in the table")), "{found:?}");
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
        ("THICKNESS_UNITS", iisph_gpu::layout::THICKNESS_UNITS),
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
        ("MOVING_HEADER", iisph_gpu::MOVING_HEADER),
    ];
    for (name, rust) in u32s {
        assert_eq!(value(name), naga::Literal::U32(rust), "{name}");
    }
    eprintln!("{text}");
}
