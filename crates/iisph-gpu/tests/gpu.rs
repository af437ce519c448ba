//! The GPU building blocks against their CPU twins, on whatever adapter is present
//! (lavapipe in CI). Without an adapter the GPU tests skip with a message, unless
//! IISPH_REQUIRE_GPU is set (CI sets it), in which case they fail.

use glam::Vec3;
use iisph_core::exec::Exec;
use iisph_core::grid::{CellRanges, NeighbourList, INVALID_KEY};
use iisph_core::kernel::CubicSpline;
use iisph_core::passes::{self, Neighbourhood, Params};
use iisph_core::Scene;
use iisph_gpu::{spread_table, CellRangesGpu, GpuContext, GpuParams, Pass, RadixSort};

fn context() -> Option<GpuContext> {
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

/// Every WGSL file in shaders/ parses and validates with naga, no GPU needed.
#[test]
fn every_wgsl_file_validates() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../shaders");
    let mut count = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) != Some("wgsl") {
            continue;
        }
        let mut text = std::fs::read_to_string(&path).unwrap();
        if path.file_name().and_then(|n| n.to_str()) == Some("common.wgsl") {
            // Each pass declares the `params` binding the shared functions read.
            text += "\n@group(0) @binding(0) var<uniform> params: Params;\n";
        } else if text.starts_with(iisph_gpu::REQUIRES_COMMON) {
            text = std::fs::read_to_string(format!("{dir}/common.wgsl")).unwrap() + "\n" + &text;
        }
        let module = naga::front::wgsl::parse_str(&text)
            .unwrap_or_else(|e| panic!("{}: {}", path.display(), e.emit_to_string(&text)));
        naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::all())
            .validate(&module)
            .unwrap_or_else(|e| panic!("{}: {e:?}", path.display()));
        count += 1;
    }
    assert!(count >= iisph_gpu::SHADERS.len(), "found {count} WGSL files");
}

/// Keys from a deterministic generator: few distinct values (many ties, to test
/// stability), some INVALID_KEY.
fn keys(n: usize, distinct: u32) -> Vec<u32> {
    let mut state = 0x9e37_79b9_u32;
    (0..n)
        .map(|_| {
            state ^= state << 13;
            state ^= state >> 17;
            state ^= state << 5;
            if state % 97 == 0 {
                INVALID_KEY
            } else {
                state % distinct
            }
        })
        .collect()
}

fn cpu_sort(keys: &[u32]) -> (Vec<u32>, Vec<u32>) {
    let mut pairs: Vec<u64> = keys.iter().enumerate().map(|(i, &k)| (k as u64) << 32 | i as u64).collect();
    pairs.sort_unstable();
    (pairs.iter().map(|p| (p >> 32) as u32).collect(), pairs.iter().map(|&p| p as u32).collect())
}

/// The GPU sort equals the CPU's (key, index) sort exactly, at sizes around the block
/// size, with ties, and with the dispatch laid out in 2D (the per-axis workgroup limit
/// lowered to 7, so that 2D layout is exercised at sizes lavapipe sorts quickly; the
/// real 65 535 limit needs 16.8 M keys, which is run on real GPUs instead).
#[test]
fn radix_sort_equals_cpu_sort() {
    let Some(ctx) = context() else { return };
    for (n, distinct, max_x) in [
        (1usize, 4u32, 65_535u32),
        (255, 1 << 20, 65_535),
        (256, 3, 65_535),
        (257, 1 << 27, 65_535),
        (4097, 1000, 7),
        (100_003, 1 << 30, 65_535),
        (300_000, 50_000, 7),
    ] {
        let k = keys(n, distinct);
        let v: Vec<u32> = (0..n as u32).collect();
        let sorter = RadixSort::new(&ctx, n as u32, max_x).unwrap();
        let (gk, gv) = sorter.sort(&ctx, &k, &v).unwrap();
        let (ck, cv) = cpu_sort(&k);
        assert_eq!(gk, ck, "keys differ at n = {n}");
        assert_eq!(gv, cv, "values (order of ties) differ at n = {n}");
    }
}

/// Cell ranges built on the GPU from the GPU-sorted keys of a real scene (breaking_dam)
/// equal iisph-core's CellRanges exactly.
#[test]
fn cell_ranges_equal_cpu() {
    let Some(ctx) = context() else { return };
    let scene = Scene::load("breaking_dam", &[("simulation.scale".into(), "0.7".into())]).unwrap();
    let grid = scene.grid_geometry().unwrap();
    let setup = scene.build();
    // Move a few particles out of the grid, as escaped ones are.
    let mut x = setup.fluid_x;
    for i in (0..x.len()).step_by(101) {
        x[i].y = -10.0;
    }
    let k: Vec<u32> = x.iter().map(|&p| grid.key_of(p)).collect();
    let v: Vec<u32> = (0..k.len() as u32).collect();
    let sorter = RadixSort::new(&ctx, k.len() as u32, 65_535).unwrap();
    let ranges = CellRangesGpu::new(&ctx, &sorter.keys, k.len() as u32, grid.key_count as u32, 65_535);
    ctx.queue.write_buffer(&sorter.keys, 0, bytemuck::cast_slice(&k));
    ctx.queue.write_buffer(&sorter.values, 0, bytemuck::cast_slice(&v));
    let mut encoder = ctx.device.create_command_encoder(&Default::default());
    sorter.encode(&mut encoder);
    ranges.encode(&mut encoder);
    ctx.queue.submit([encoder.finish()]);
    let (start, end) = ranges.read(&ctx).unwrap();
    let (sorted, _) = cpu_sort(&k);
    let mut cpu = CellRanges::new(grid.key_count);
    cpu.build(sorted.into_iter());
    assert_eq!(start, cpu.start);
    assert_eq!(end, cpu.end);
}

/// GpuParams has exactly the size and field offsets naga computes for `Params` in
/// shaders/common.wgsl.
#[test]
fn gpu_params_match_the_wgsl_layout() {
    let common = iisph_gpu::shader_source("common.wgsl");
    // A use of `params` makes the struct part of a complete module.
    let text = format!("{common}\n@group(0) @binding(0) var<uniform> params: Params;\n");
    let module = naga::front::wgsl::parse_str(&text).unwrap();
    let mut layouter = naga::proc::Layouter::default();
    layouter.update(module.to_ctx()).unwrap();
    let (handle, ty) = module.types.iter().find(|(_, t)| t.name.as_deref() == Some("Params")).unwrap();
    let naga::TypeInner::Struct { members, span } = &ty.inner else { panic!("Params is not a struct") };
    assert_eq!(*span as usize, std::mem::size_of::<GpuParams>(), "size");
    assert_eq!(layouter[handle].size as usize, std::mem::size_of::<GpuParams>());
    let rust: Vec<(&str, usize)> = vec![
        ("origin", std::mem::offset_of!(GpuParams, origin)),
        ("inv_cell", std::mem::offset_of!(GpuParams, inv_cell)),
        ("dims", std::mem::offset_of!(GpuParams, dims)),
        ("n_fluid", std::mem::offset_of!(GpuParams, n_fluid)),
        ("h", std::mem::offset_of!(GpuParams, h)),
        ("h2", std::mem::offset_of!(GpuParams, h2)),
        ("sigma", std::mem::offset_of!(GpuParams, sigma)),
        ("grad_sigma", std::mem::offset_of!(GpuParams, grad_sigma)),
        ("mass", std::mem::offset_of!(GpuParams, mass)),
        ("rest_density", std::mem::offset_of!(GpuParams, rest_density)),
        ("dt", std::mem::offset_of!(GpuParams, dt)),
        ("n_boundary", std::mem::offset_of!(GpuParams, n_boundary)),
        ("groups_x", std::mem::offset_of!(GpuParams, groups_x)),
        ("_pad0", std::mem::offset_of!(GpuParams, _pad0)),
        ("_pad1", std::mem::offset_of!(GpuParams, _pad1)),
        ("_pad2", std::mem::offset_of!(GpuParams, _pad2)),
    ];
    assert_eq!(members.len(), rust.len(), "field count");
    for (m, (name, offset)) in members.iter().zip(rust) {
        assert_eq!(m.name.as_deref(), Some(name), "field order");
        assert_eq!(m.offset as usize, offset, "offset of {name}");
    }
}

/// `compute_density` on the GPU equals the CPU pass on the same sorted, jittered
/// breaking_dam state with its boundary: relative difference under 1e-5 per particle.
/// Both sum the same neighbours in the same order in f32; what remains is the GPU
/// compiler's freedom to fuse multiply-adds and its sqrt, a few ulp per term.
#[test]
fn compute_density_matches_cpu() {
    let Some(ctx) = context() else { return };
    let scene = Scene::load("breaking_dam", &[("simulation.scale".into(), "0.55".into())]).unwrap();
    let grid = scene.grid_geometry().unwrap();
    let kernel = CubicSpline::new(scene.support_radius());
    let setup = scene.build();
    let s = scene.simulation.spacing;
    // Jitter the lattice so that distances are not all alike.
    let mut x: Vec<Vec3> = setup
        .fluid_x
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let f = |a: f32| ((i as f32 * a).fract() - 0.5) * 0.4 * s;
            *p + Vec3::new(f(0.618_034), f(0.414_214), f(0.732_051))
        })
        .collect();
    x.sort_by_cached_key(|&p| grid.key_of(p));
    let mut bx = setup.boundary_x;
    bx.sort_by_cached_key(|&p| grid.key_of(p));
    let mut fluid_ranges = CellRanges::new(grid.key_count);
    fluid_ranges.build(x.iter().map(|&p| grid.key_of(p)));
    let mut boundary_ranges = CellRanges::new(grid.key_count);
    boundary_ranges.build(bx.iter().map(|&p| grid.key_of(p)));
    let rho0 = scene.simulation.rest_density;
    let mut psi = vec![0.0f32; bx.len()];
    let cal = passes::wall_calibration(&kernel, s, scene.domain.wall_layers);
    passes::compute_boundary_volume(Exec::Seq, &grid, &boundary_ranges, &kernel, rho0, cal, &bx, &mut psi);
    let (mut fl, mut bl) = (NeighbourList::default(), NeighbourList::default());
    fl.build(Exec::Seq, &grid, &fluid_ranges, &x, &x, kernel.h2());
    bl.build(Exec::Seq, &grid, &boundary_ranges, &bx, &x, kernel.h2());
    let nb = Neighbourhood { fluid: &fl, boundary: &bl, boundary_x: &bx, boundary_psi: &psi };
    let k = Params {
        kernel,
        mass: scene.particle_mass(),
        rest_density: rho0,
        dt: scene.simulation.time_step,
        gravity: Vec3::ZERO,
        viscosity: 0.0,
        omega: 0.5,
        tait_stiffness: 0.0,
        tait_exponent: 7.0,
    };
    let mut cpu = vec![0.0f32; x.len()];
    passes::compute_density(Exec::Seq, &k, &nb, &x, &mut cpu);

    let mut params = GpuParams::new(&grid, &kernel, k.mass, rho0, k.dt);
    params.n_fluid = x.len() as u32;
    params.n_boundary = bx.len() as u32;
    params.groups_x = 7; // a 2D dispatch
    let u = |words: &[u8]| ctx.storage_buffer("test", words, wgpu::BufferUsages::empty());
    let params_buf = {
        use wgpu::util::DeviceExt;
        ctx.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("params"),
            contents: bytemuck::bytes_of(&params),
            usage: wgpu::BufferUsages::UNIFORM,
        })
    };
    let x4: Vec<[f32; 4]> = x.iter().map(|p| [p.x, p.y, p.z, 0.0]).collect();
    let b4: Vec<[f32; 4]> = bx.iter().zip(&psi).map(|(p, &w)| [p.x, p.y, p.z, w]).collect();
    let spread = u(bytemuck::cast_slice(&spread_table(&grid)));
    let xb = u(bytemuck::cast_slice(&x4));
    let (fs, fe) = (u(bytemuck::cast_slice(&fluid_ranges.start)), u(bytemuck::cast_slice(&fluid_ranges.end)));
    let bb = u(bytemuck::cast_slice(&b4));
    let (bs, be) = (u(bytemuck::cast_slice(&boundary_ranges.start)), u(bytemuck::cast_slice(&boundary_ranges.end)));
    let rho = u(&vec![0u8; x.len() * 4]);
    let pass = Pass::new(&ctx, "compute_density", &params, &[&params_buf, &spread, &xb, &fs, &fe, &bb, &bs, &be, &rho]);
    let mut encoder = ctx.device.create_command_encoder(&Default::default());
    pass.encode(&mut encoder);
    ctx.queue.submit([encoder.finish()]);
    let gpu: Vec<f32> = bytemuck::cast_slice(&ctx.read_buffer(&rho, x.len() as u64 * 4).unwrap()).to_vec();
    let worst = cpu.iter().zip(&gpu).map(|(c, g)| ((c - g) / c).abs()).fold(0.0f32, f32::max);
    eprintln!("compute_density: {} particles, worst relative GPU-CPU difference {worst:e}", x.len());
    assert!(worst < 1e-5, "GPU density differs from the CPU's by {worst} (relative)");
}
