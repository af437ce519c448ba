//! The GPU building blocks against their CPU twins, on whatever adapter is present
//! (lavapipe in CI). Without an adapter the GPU tests skip with a message, unless
//! IISPH_REQUIRE_GPU is set (CI sets it), in which case they fail.

use glam::Vec3;
use iisph_core::exec::Exec;
use iisph_core::grid::{CellRanges, NeighbourList, INVALID_KEY};
use iisph_core::passes::{self, Boundary, Neighbourhood, Params};
use iisph_core::Scene;
use iisph_gpu::{spread_table, Access, CellRangesGpu, GpuContext, GpuParams, Pass, RadixSort, SolveStats};
use std::mem::offset_of;

mod common;
use common::{check_layout, context};

/// Every WGSL file in shaders/ parses and validates with naga, no GPU needed: each as the
/// crate composes it, and neighbours.wgsl (whose callbacks each walking pass defines)
/// within the passes that require it.
#[test]
fn every_wgsl_file_validates() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../shaders");
    let requires_walk = |(_, text): &&(&str, &str)| text.starts_with("// requires: neighbours.wgsl");
    assert!(iisph_gpu::SHADERS.iter().filter(requires_walk).count() >= 6, "the walking passes require neighbours.wgsl");
    let mut count = 1;
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) != Some("wgsl") {
            continue;
        }
        // As the crate composes it: the prelude and the files it requires first.
        let name = path.file_name().unwrap().to_str().unwrap();
        if name == "neighbours.wgsl" {
            continue;
        }
        let text = iisph_gpu::shader_source(name);
        assert!(text.ends_with(&(std::fs::read_to_string(&path).unwrap() + "\n")), "{name} is not the file in shaders/");
        let module = naga::front::wgsl::parse_str(&text).unwrap_or_else(|e| panic!("{}: {}", path.display(), e.emit_to_string(&text)));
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
            if state.is_multiple_of(97) {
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
/// hold the particles iisph-core's CellRanges hold, cell by cell.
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
    sorter.encode(&mut encoder, None);
    ranges.encode(&mut encoder, None);
    ctx.queue.submit([encoder.finish()]);
    let (start, end) = ranges.read(&ctx).unwrap();
    let (sorted, _) = cpu_sort(&k);
    let mut cpu = CellRanges::new(grid.key_count);
    cpu.build(iisph_core::Exec::Seq, sorted.len(), |i| sorted[i]);
    // The same particles in every cell; the GPU marks an empty cell 0..0.
    for k in 0..grid.key_count {
        let (gpu, cpu) = (start[k] as usize..end[k] as usize, cpu.cell(k));
        assert_eq!(gpu, if cpu.is_empty() { 0..0 } else { cpu }, "cell {k}");
    }
}

/// Every struct with a WGSL twin (`iisph_gpu::layout`) has exactly the size, fields and
/// offsets naga computes for its twin, its field list generated from its declaration; and
/// the prelude's STAT_* words are SolveStats' fields.
#[test]
fn layout_structs_match_their_wgsl_twins() {
    use iisph_gpu::layout::{GpuParams, RangeParams, ScanParams, SolveStats, SortParams, SplatParams};
    use std::mem::size_of;
    check_layout("common.wgsl", "Params", size_of::<GpuParams>(), GpuParams::FIELDS);
    check_layout("solve.wgsl", "SolveStats", size_of::<SolveStats>(), SolveStats::FIELDS);
    check_layout("radix_sort.wgsl", "SortParams", size_of::<SortParams>(), SortParams::FIELDS);
    check_layout("prefix_scan.wgsl", "ScanParams", size_of::<ScanParams>(), ScanParams::FIELDS);
    check_layout("cell_ranges.wgsl", "RangeParams", size_of::<RangeParams>(), RangeParams::FIELDS);
    check_layout("water_splat.wgsl", "SplatParams", size_of::<SplatParams>(), SplatParams::FIELDS);
    assert_eq!(GpuParams::FIELDS.len(), 32, "the generated list holds every field");
    // The atomic words the particle passes update (the prelude's STAT_*) are these fields.
    let prelude = iisph_gpu::wgsl::prelude();
    assert!(prelude.contains(&format!("const STAT_MAX_SPEED: u32 = {}u;", offset_of!(SolveStats, max_speed) / 4)), "{prelude}");
    assert!(prelude.contains(&format!("const STAT_OUTSIDE: u32 = {}u;", offset_of!(SolveStats, outside) / 4)), "{prelude}");
    assert!(prelude.contains(&format!("const STAT_BREACHED: u32 = {}u;", offset_of!(SolveStats, breached) / 4)), "{prelude}");
}

/// The layout check fails where the two sides disagree: a field missing, two fields
/// swapped, a wrong size.
#[test]
fn a_layout_that_disagrees_with_its_twin_is_caught() {
    use iisph_gpu::layout::GpuParams;
    let fields = GpuParams::FIELDS;
    let size = std::mem::size_of::<GpuParams>();
    let fails = |size: usize, list: Vec<(&'static str, usize)>| {
        std::panic::catch_unwind(|| check_layout("common.wgsl", "Params", size, &list)).is_err()
    };
    assert!(!fails(size, fields.to_vec()), "the true list passes");
    assert!(fails(size, fields[..fields.len() - 1].to_vec()), "a missing field");
    let mut swapped = fields.to_vec();
    swapped.swap(4, 5);
    assert!(fails(size, swapped), "two fields swapped");
    assert!(fails(size + 16, fields.to_vec()), "a wrong size");
}

/// A jittered, moving `breaking_dam` state with its boundary, its CPU neighbourhood and
/// the GPU buffers of the shared bindings (shaders/common.wgsl).
struct Case {
    ctx: GpuContext,
    params: GpuParams,
    k: Params,
    x: Vec<Vec3>,
    bx: Vec<Vec3>,
    psi: Vec<f32>,
    friction: Vec<f32>,
    fl: NeighbourList,
    bl: NeighbourList,
    shared: Vec<wgpu::Buffer>,
}

impl Case {
    fn new(ctx: GpuContext) -> Self {
        let o = [("simulation.scale".into(), "0.55".into()), ("domain.friction".into(), "0.01".into())];
        let scene = Scene::load("breaking_dam", &o).unwrap();
        let grid = scene.grid_geometry().unwrap();
        let kernel = scene.kernel();
        let setup = scene.build();
        let s = scene.simulation.spacing;
        let mut x: Vec<Vec3> = setup
            .fluid_x
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let f = |a: f32| ((i as f32 * a).fract() - 0.5) * 0.4 * s;
                *p + Vec3::new(f(0.618_034), f(0.414_214), f(0.732_051))
            })
            .collect();
        let fluid_ranges = CellRanges::sort(&grid, &mut x);
        let Boundary { x: bx, psi, friction, ranges: boundary_ranges, .. } = Boundary::new(Exec::Seq, &scene, &grid, setup.boundary_x);
        let rho0 = scene.simulation.rest_density;
        let (mut fl, mut bl) = (NeighbourList::default(), NeighbourList::default());
        fl.build(Exec::Seq, &grid, &fluid_ranges, &x, &x, kernel.h2(), &kernel);
        bl.build(Exec::Seq, &grid, &boundary_ranges, &bx, &x, kernel.h2(), &kernel);
        let k = Params {
            viscosity: 0.01,
            omega: 0.5,
            // Not the default 0.5, so that compute_aii's warm start must read the uniform.
            warm_start: 0.3,
            tait_stiffness: rho0 * scene.speed_of_sound().powi(2) / 7.0,
            tait_exponent: 7.0,
            ..Params::from_scene(&scene)
        };
        // groups_x = 7: a 2D dispatch.
        let params = GpuParams::new(&k, &grid, &scene, x.len(), bx.len(), 7);
        let b4: Vec<[f32; 4]> = bx.iter().zip(&psi).map(|(p, &w)| [p.x, p.y, p.z, w]).collect();
        let (fluid_ranges, boundary_ranges) = (fluid_ranges.start_end(), boundary_ranges.start_end());
        let shared = vec![
            buffer(&ctx, bytemuck::bytes_of(&params)),
            buffer(&ctx, bytemuck::cast_slice(&spread_table(&grid))),
            buffer(&ctx, bytemuck::cast_slice(&vec4(&x))),
            buffer(&ctx, bytemuck::cast_slice(&fluid_ranges.0)),
            buffer(&ctx, bytemuck::cast_slice(&fluid_ranges.1)),
            buffer(&ctx, bytemuck::cast_slice(&b4)),
            buffer(&ctx, bytemuck::cast_slice(&boundary_ranges.0)),
            buffer(&ctx, bytemuck::cast_slice(&boundary_ranges.1)),
            // Nothing moves: the `moving` header's count is 0.
            buffer(&ctx, bytemuck::cast_slice(&[0u32; iisph_gpu::MOVING_HEADER as usize])),
        ];
        Case { ctx, params, k, x, bx, psi, friction, fl, bl, shared }
    }

    fn nb(&self) -> Neighbourhood<'_> {
        Neighbourhood {
            fluid: &self.fl,
            boundary: &self.bl,
            boundary_x: &self.bx,
            boundary_psi: &self.psi,
            boundary_friction: &self.friction,
            boundary_p: &[],
            boundary_v: &[],
        }
    }

    /// Runs pass `name` with the shared bindings its pass-table row has plus `own`, bound
    /// by name in the row's order with the row's access (every own binding of the row
    /// given once), and reads back the `outputs` named as f32 arrays.
    fn run(&self, name: &'static str, own: &[(&str, &wgpu::Buffer)], outputs: &[&str]) -> Vec<Vec<f32>> {
        let row = iisph_gpu::PASSES.iter().find(|p| p.entry == name).unwrap();
        let mut given: Vec<&str> = own.iter().map(|(n, _)| *n).collect();
        let mut declared: Vec<&str> = row.own.iter().map(|b| b.name).collect();
        given.sort();
        declared.sort();
        assert_eq!(given, declared, "{name}: the test binds other arrays than its row declares");
        let by_name = |n: &str| own.iter().find(|(m, _)| *m == n).unwrap().1;
        let shared = if row.kind == iisph_gpu::Kind::Walks { self.shared.len() } else { 2 };
        let mut bindings: Vec<(&wgpu::Buffer, Access)> = self.shared[..shared].iter().map(|b| (b, Access::Read)).collect();
        bindings.extend(row.own.iter().map(|b| (by_name(b.name), b.access)));
        let pass = Pass::new(&self.ctx, name, &self.params, &bindings);
        let mut encoder = self.ctx.device.create_command_encoder(&Default::default());
        pass.encode(&mut encoder, None);
        self.ctx.queue.submit([encoder.finish()]);
        outputs
            .iter()
            .map(|&o| {
                let b = by_name(o);
                bytemuck::cast_slice(&self.ctx.read_buffer(b, b.size()).unwrap()).to_vec()
            })
            .collect()
    }
}

fn vec4(v: &[Vec3]) -> Vec<[f32; 4]> {
    v.iter().map(|p| [p.x, p.y, p.z, 0.0]).collect()
}

fn buffer(ctx: &GpuContext, bytes: &[u8]) -> wgpu::Buffer {
    ctx.storage_buffer("test", bytes, wgpu::BufferUsages::empty())
}

fn zeros(ctx: &GpuContext, floats: usize) -> wgpu::Buffer {
    buffer(ctx, &vec![0u8; floats * 4])
}

/// Largest |gpu - cpu| over the largest |cpu|: the difference relative to the array's
/// scale (per-element relative errors blow up where values cross zero).
fn scaled_difference(gpu: &[f32], cpu: &[f32]) -> f32 {
    assert_eq!(gpu.len(), cpu.len());
    let scale = cpu.iter().fold(0.0f32, |m, v| m.max(v.abs())).max(f32::MIN_POSITIVE);
    gpu.iter().zip(cpu).fold(0.0f32, |m, (g, c)| m.max((g - c).abs())) / scale
}

/// A packed vec3 array's words (iisph-gpu `Elem::Vec3`: v, v_new, d_ii, x_new, t).
fn packed(v: &[Vec3]) -> Vec<f32> {
    v.iter().flat_map(|p| [p.x, p.y, p.z]).collect()
}

/// Tolerance on each pass's output, relative to the output's scale: both paths sum the
/// same neighbours in the same order in f32, so what remains is the GPU compiler's
/// freedom to fuse multiply-adds and its sqrt and division (a few ulp per term) over
/// about 60 terms with cancellation. 1e-5 is about 100 ulp of the largest value.
const PASS_TOLERANCE: f32 = 1e-5;

/// The new positions against the CPU's: the displacement `x' - x` to [`PASS_TOLERANCE`] of
/// its scale, plus the rounding of `x + dt v'` itself, which is half an ulp of `x'` on either
/// side and which a fused multiply-add (the GPU may fuse, the CPU does not) rounds once
/// instead of twice: one ulp of `x'` on the H200 (1.0126e-5 of the displacement's scale
/// there, against 4.3e-7 on every other pass), so one ulp is allowed and no more.
fn check_moved(name: &str, gpu: &[f32], cpu: &[f32], x0: &[f32]) {
    let scale = cpu.iter().zip(x0).fold(0.0f32, |m, (c, o)| m.max((c - o).abs()));
    let mut worst = 0.0f32;
    for (i, ((g, c), o)) in gpu.iter().zip(cpu).zip(x0).enumerate() {
        let ulp = f32::from_bits(c.abs().to_bits() + 1) - c.abs();
        let excess = ((g - c).abs() - ulp).max(0.0) / scale;
        assert!(
            excess < PASS_TOLERANCE,
            "{name}: word {i} is {g}, the CPU's {c} (from {o}): {excess} of the displacement's scale past one ulp"
        );
        worst = worst.max((g - c).abs() / scale);
    }
    eprintln!("{name}: GPU-CPU difference {worst:e} of the displacement's scale (one ulp of x allowed on top)");
}

/// Every ported IISPH pass equals its CPU twin on the same input, each run in isolation
/// from the CPU's inputs.
#[test]
fn every_pass_matches_cpu() {
    let Some(ctx) = context() else { return };
    let c = Case::new(ctx);
    let (k, nb, x, n) = (&c.k, c.nb(), &c.x, c.x.len());
    let ctx = &c.ctx;
    let check = |name: &str, gpu: &[f32], cpu: &[f32]| {
        let d = scaled_difference(gpu, cpu);
        eprintln!("{name}: {n} particles, GPU-CPU difference {d:e} of the scale");
        assert!(d < PASS_TOLERANCE, "{name}: GPU differs from the CPU by {d} of the scale");
    };

    // compute_density, and its per-workgroup partials (sum and max of the compression,
    // active count) against the CPU's reduction.
    let v: Vec<Vec3> = x.iter().map(|p| Vec3::new((3.0 * p.y).sin(), (2.0 * p.z).cos(), (4.0 * p.x).sin()) * 0.8).collect();
    let mut rho = vec![0.0f32; n];
    let err = passes::compute_density(Exec::Seq, k, &nb, x, &mut rho);
    let vb = buffer(ctx, bytemuck::cast_slice(&packed(&v)));
    let out = c.run(
        "compute_density",
        &[("rho", &zeros(ctx, n)), ("density_partials", &zeros(ctx, 4 * n.div_ceil(256)))],
        &["rho", "density_partials"],
    );
    check("compute_density", &out[0], &rho);
    let parts: Vec<&[f32]> = out[1].chunks(4).collect();
    let sum: f64 = parts.iter().map(|q| q[0] as f64).sum();
    let worst = parts.iter().map(|q| q[1]).fold(0.0f32, f32::max);
    let count: f32 = parts.iter().map(|q| q[2]).sum();
    eprintln!("density partials: sum {sum:e} (CPU {:e}), max {worst} (CPU {}), count {count}", err.sum, err.max);
    assert!(err.sum > 0.0 && ((sum - err.sum) / err.sum).abs() < 1e-3, "compression sums differ");
    assert!((worst - err.max).abs() <= 1e-3 * err.max && count == n as f32);
    // The solve stats' words the particle passes write with atomics (STAT_*).
    let events = || zeros(ctx, std::mem::size_of::<SolveStats>() / 4);
    let (speed_word, flags_word) = (offset_of!(SolveStats, max_speed) / 4, offset_of!(SolveStats, flags) / 4);

    // predict_advection, with a swirling velocity field.
    let (mut v_adv, mut d_ii) = (vec![Vec3::ZERO; n], vec![Vec3::ZERO; n]);
    passes::predict_advection(Exec::Seq, k, &nb, x, &v, &rho, &mut v_adv, &mut d_ii);
    let rb = buffer(ctx, bytemuck::cast_slice(&rho));
    assert!(k.wall_friction, "the case's walls have friction, so that the GPU's term is checked");
    let (mut slip, mut unused) = (vec![Vec3::ZERO; n], vec![Vec3::ZERO; n]);
    passes::predict_advection(Exec::Seq, &Params { wall_friction: false, ..*k }, &nb, x, &v, &rho, &mut slip, &mut unused);
    let weight = scaled_difference(&packed(&v_adv), &packed(&slip));
    assert!(weight > 100.0 * PASS_TOLERANCE, "friction changes v_adv by {weight} of the scale: too little to check");
    let out = c.run(
        "predict_advection",
        &[
            ("v", &vb),
            ("rho", &rb),
            ("v_new", &zeros(ctx, 3 * n)),
            ("d_ii", &zeros(ctx, 3 * n)),
            ("stats", &events()),
            ("boundary_friction", &buffer(ctx, bytemuck::cast_slice(&c.friction))),
            ("boundary_v", &zeros(ctx, 4)),
        ],
        &["v_new", "d_ii", "stats"],
    );
    assert_eq!(out[2][flags_word].to_bits(), 0, "no failure flagged");
    check("predict_advection v_adv", &out[0], &packed(&v_adv));
    check("predict_advection d_ii", &out[1], &packed(&d_ii));

    // compute_aii, with the warm start of a positive pressure field (scaled so that the
    // warm-started field, which the later passes take, is about half of it whatever
    // warm_start is: the field the tolerance was set on).
    let p: Vec<f32> =
        x.iter().map(|q| (1000.0 * 9.81 * (3.0 - q.y).max(0.0) + 50.0 * (7.0 * q.x).sin().abs()) * 0.5 / k.warm_start).collect();
    let (mut rho_adv, mut a_ii) = (vec![0.0f32; n], vec![0.0f32; n]);
    passes::compute_aii(Exec::Seq, k, &nb, x, &v_adv, &rho, &d_ii, &mut rho_adv, &mut a_ii);
    let (vab, dib) = (buffer(ctx, bytemuck::cast_slice(&packed(&v_adv))), buffer(ctx, bytemuck::cast_slice(&packed(&d_ii))));
    let pb = buffer(ctx, bytemuck::cast_slice(&p));
    let out = c.run(
        "compute_aii",
        &[
            ("v_new", &vab),
            ("rho", &rb),
            ("d_ii", &dib),
            ("rho_adv", &zeros(ctx, n)),
            ("a_ii", &zeros(ctx, n)),
            ("p", &pb),
            ("boundary_v", &zeros(ctx, 4)),
        ],
        &["rho_adv", "a_ii", "p"],
    );
    check("compute_aii rho_adv", &out[0], &rho_adv);
    check("compute_aii a_ii", &out[1], &a_ii);
    let warm: Vec<f32> = p.iter().map(|v| k.warm_start * v).collect();
    check("compute_aii warm start", &out[2], &warm);

    // compute_sum_dij_pj
    let mut s = vec![Vec3::ZERO; n];
    let p_rho2 = |p: &[f32]| {
        let mut out = vec![0.0f32; n];
        passes::pressure_over_density2(Exec::Seq, &rho, p, &mut out);
        out
    };
    passes::compute_sum_dij_pj(Exec::Seq, k, &nb, x, &p_rho2(&warm), &d_ii, &warm, &mut s);
    let wb = buffer(ctx, bytemuck::cast_slice(&warm));
    // A mirrored boundary: no pressures of its own (extrapolated_boundary_gpu_run_tracks_the_cpu_run has them).
    let no_pb = zeros(ctx, c.bx.len());
    let out =
        c.run("compute_sum_dij_pj", &[("rho", &rb), ("d_ii", &dib), ("p", &wb), ("t", &zeros(ctx, 3 * n)), ("boundary_p", &no_pb)], &["t"]);
    check("compute_sum_dij_pj", &out[0], &packed(&s));

    // compute_pressure: the new pressures and the residual's sum.
    let mut p_next = vec![0.0f32; n];
    let residual = passes::compute_pressure(Exec::Seq, k, &nb, x, &rho, &rho_adv, &d_ii, &a_ii, &s, &warm, &mut p_next);
    let (rab, aib, sb) = (
        buffer(ctx, bytemuck::cast_slice(&rho_adv)),
        buffer(ctx, bytemuck::cast_slice(&a_ii)),
        buffer(ctx, bytemuck::cast_slice(&packed(&s))),
    );
    let out = c.run(
        "compute_pressure",
        &[
            ("rho", &rb),
            ("rho_adv", &rab),
            ("d_ii", &dib),
            ("a_ii", &aib),
            ("t", &sb),
            ("p", &wb),
            ("p_next", &zeros(ctx, n)),
            ("residual_partials", &zeros(ctx, n)),
        ],
        &["p_next", "residual_partials"],
    );
    check("compute_pressure p", &out[0], &p_next);
    let gpu_residual: f64 = out[1].iter().map(|&r| r as f64).sum();
    let rel = ((gpu_residual - residual.sum) / residual.sum.max(1e-30)).abs();
    eprintln!("compute_pressure residual: CPU {:e}, GPU {gpu_residual:e}", residual.sum);
    assert!(residual.sum > 0.0 && rel < 1e-4, "residual sums differ by {rel} (relative)");

    // integrate
    let (mut x_new, mut v_new) = (vec![Vec3::ZERO; n], vec![Vec3::ZERO; n]);
    let motion = passes::integrate(Exec::Seq, k, &nb, x, &v_adv, &p_rho2(&p_next), &mut x_new, &mut v_new);
    let pnb = buffer(ctx, bytemuck::cast_slice(&p_next));
    // v_new comes in holding v_adv (the GPU keeps v_adv there).
    let out = c.run(
        "integrate",
        &[
            ("rho", &rb),
            ("p", &pnb),
            ("x_new", &zeros(ctx, 3 * n)),
            ("v_new", &buffer(ctx, bytemuck::cast_slice(&packed(&v_adv)))),
            ("stats", &events()),
            ("boundary_p", &no_pb),
        ],
        &["x_new", "v_new", "stats"],
    );
    check("integrate v", &out[1], &packed(&v_new));
    // Its largest speed is the CPU's, and nothing is flagged.
    let (speed, flags) = (out[2][speed_word], out[2][flags_word].to_bits());
    eprintln!("integrate: largest speed {speed} (CPU {}), flags {flags}", motion.max_speed);
    assert!((speed - motion.max_speed).abs() <= 1e-5 * motion.max_speed && flags == 0);
    check_moved("integrate x", &out[0], &packed(&x_new), &packed(x));

    // WCSPH: compute_pressure_tait on a compressed density, then the GPU's
    // integrate_wcsph (predict_advection's v_adv, then integrate) against the CPU's.
    let rho_c: Vec<f32> = rho.iter().zip(x).map(|(r, q)| r * (1.0 + 0.004 * (5.0 * q.x).sin().abs())).collect();
    let mut p_tait = vec![0.0f32; n];
    passes::compute_pressure_tait(Exec::Seq, k, &rho_c, &mut p_tait);
    let rcb = buffer(ctx, bytemuck::cast_slice(&rho_c));
    let out = c.run("compute_pressure_tait", &[("rho", &rcb), ("p", &zeros(ctx, n))], &["p"]);
    assert!(p_tait.iter().filter(|&&q| q > 0.0).count() > n / 2, "the test state is compressed");
    check("compute_pressure_tait", &out[0], &p_tait);
    let (mut x_w, mut v_w) = (vec![Vec3::ZERO; n], vec![Vec3::ZERO; n]);
    passes::integrate_wcsph(Exec::Seq, k, &nb, x, &v, &rho, &p_rho2(&p_tait), &mut x_w, &mut v_w);
    let ptb = buffer(ctx, bytemuck::cast_slice(&p_tait));
    let out = c.run(
        "integrate",
        &[
            ("rho", &rb),
            ("p", &ptb),
            ("x_new", &zeros(ctx, 3 * n)),
            ("v_new", &buffer(ctx, bytemuck::cast_slice(&packed(&v_adv)))),
            ("stats", &events()),
            ("boundary_p", &no_pb),
        ],
        &["x_new", "v_new"],
    );
    check("integrate_wcsph v", &out[1], &packed(&v_w));
    check_moved("integrate_wcsph x", &out[0], &packed(&x_w), &packed(x));
}

/// A whole `breaking_dam` run (about 3 700 particles, 100 steps at the thesis's 3.5 ms)
/// on the GPU stays close to the CPU run and holds eta. The GPU's reductions sum in f32
/// and it walks cells instead of lists, so the two runs differ by rounding from the first
/// step on, and a collapsing dam amplifies rounding; the bounds below are on that
/// divergence (mean and worst particle distance, in spacings) and on the iterations.
#[test]
fn breaking_dam_gpu_run_tracks_the_cpu_run() {
    let Some(ctx) = context() else { return };
    gpu_run_tracks_the_cpu_run(ctx, Scene::load("breaking_dam", &[("simulation.scale".into(), "0.55".into())]).unwrap());
}

/// The same bounds in 2D: 100 steps of the Martin & Moyce column in the plane at twice
/// its resolution (3 200 particles), where the GPU walks the 9 cells of the plane.
#[test]
fn planar_gpu_run_tracks_the_cpu_run() {
    let Some(ctx) = context() else { return };
    let o = [("simulation.spacing".into(), "0.01".into()), ("simulation.time_step".into(), "0.0005".into())];
    gpu_run_tracks_the_cpu_run(ctx, Scene::load("dam_break_mm_2d", &o).unwrap());
}

fn gpu_run_tracks_the_cpu_run(ctx: GpuContext, scene: Scene) {
    let (eta, s) = (scene.solver.eta, scene.simulation.spacing);
    let mut gpu = iisph_gpu::GpuSimulation::new(ctx, scene.clone()).unwrap();
    let mut cpu = iisph_core::Simulation::new(scene, Exec::Rayon).unwrap();
    let (mut it_gpu, mut it_cpu, mut worst) = (0u32, 0u32, 0.0f32);
    for step in 1..=100 {
        let g = gpu.step().unwrap();
        let c = cpu.step().unwrap();
        assert_eq!(g.escaped, 0, "step {step}");
        worst = worst.max(g.avg_density_error);
        it_gpu += g.iterations;
        it_cpu += c.iterations;
    }
    // Per-pass GPU times, where the adapter writes timestamps: every pass of the step is
    // there, each took time, and together they fit in the step's wall-clock time.
    let times = gpu.pass_ms();
    if !times.is_empty() {
        let names: Vec<&str> = times.iter().map(|(n, _)| *n).collect();
        for pass in ["predict_advection", "compute_aii", "pressure_solve", "integrate", "radix_sort", "compute_density"] {
            assert!(names.contains(&pass), "no time for {pass}: {names:?}");
        }
        let total: f64 = times.iter().map(|(_, ms)| ms).sum();
        eprintln!("GPU pass times of the last step (ms): {times:?}, total {total:.3}, wall {:.3}", gpu.last_physics_ms());
        assert!(times.iter().all(|(_, ms)| *ms > 0.0), "{times:?}");
        assert!(total <= gpu.last_physics_ms(), "passes {total} ms > the step's wall time");
    } else {
        eprintln!("this adapter has no timestamp queries");
    }
    let (xg, _) = gpu.state().unwrap();
    let xc = cpu.positions();
    let d: Vec<f32> = xg.iter().zip(&xc).map(|(a, b)| (*a - *b).length() / s).collect();
    let mean = d.iter().sum::<f32>() / d.len() as f32;
    let max = d.iter().cloned().fold(0.0, f32::max);
    eprintln!(
        "GPU vs CPU after 100 steps: mean distance {mean:.2e} spacings, worst {max:.2e}; iterations {it_gpu} vs {it_cpu}; worst GPU compression {worst:.5}"
    );
    assert!(worst <= eta, "the GPU run's measured compression reached {worst} > eta");
    assert!(mean < 0.01 && max < 0.2, "GPU and CPU runs diverge: mean {mean}, worst {max} spacings");
    let ratio = it_gpu as f32 / it_cpu as f32;
    assert!((ratio - 1.0).abs() < 0.1, "iterations: GPU {it_gpu}, CPU {it_cpu}");
}

/// WCSPH on the GPU (dt = 0.2 ms, where it is stable) follows the CPU run for 300 steps
/// (0.06 s) within the same bound as the IISPH run, and compresses as much.
#[test]
fn wcsph_gpu_run_tracks_the_cpu_run() {
    let Some(ctx) = context() else { return };
    let o = |k: &str, v: &str| (k.to_string(), v.to_string());
    let scene =
        Scene::load("breaking_dam", &[o("simulation.scale", "0.55"), o("solver.method", "wcsph"), o("simulation.time_step", "0.0002")])
            .unwrap();
    let s = scene.simulation.spacing;
    let mut gpu = iisph_gpu::GpuSimulation::new(ctx, scene.clone()).unwrap();
    let mut cpu = iisph_core::Simulation::new(scene, Exec::Rayon).unwrap();
    for step in 1..=300 {
        let (g, c) = (gpu.step().unwrap(), cpu.step().unwrap());
        assert_eq!((g.escaped, g.iterations), (0, 0), "step {step}");
        assert!(
            (g.avg_density_error - c.avg_density_error).abs() < 1e-4 + 0.05 * c.avg_density_error,
            "step {step}: compression GPU {} CPU {}",
            g.avg_density_error,
            c.avg_density_error
        );
    }
    let (xg, _) = gpu.state().unwrap();
    let xc = cpu.positions();
    let d: Vec<f32> = xg.iter().zip(&xc).map(|(a, b)| (*a - *b).length() / s).collect();
    let (mean, max) = (d.iter().sum::<f32>() / d.len() as f32, d.iter().cloned().fold(0.0, f32::max));
    eprintln!("WCSPH GPU vs CPU after 300 steps: mean {mean:e}, worst {max:e} spacings");
    assert!(mean < 0.01 && max < 0.2, "GPU and CPU WCSPH runs diverge: mean {mean}, worst {max} spacings");
}

/// The GPU-CPU difference is rounding, not a bug: after 200 steps of breaking_dam the GPU
/// run is no farther from the CPU run (rms over particles) than CPU runs whose initial
/// positions were moved by one unit in the last place are (the largest of four such runs,
/// within a factor of 1.5). One perturbed run is not enough: the difference grows
/// chaotically once a step's mean error lands on the other side of the stopping threshold
/// (an iteration more or fewer), and whether that happens within 200 steps is luck. The
/// GPU run took a different iteration count from the CPU in 3 of 200 steps (first at step
/// 147, where it was 1.21e-3 spacings from the CPU run and a 1-ulp run 1.15e-3) and ended
/// 4.9e-2 spacings away; the four 1-ulp runs flipped 0, 3, 3 and 0 times and ended 2.2e-2,
/// 5.0e-2, 4.9e-2 and 1.7e-2 away (lavapipe, measured).
#[test]
fn gpu_cpu_divergence_is_bounded_by_rounding_sensitivity() {
    let Some(ctx) = context() else { return };
    let scene = Scene::load("breaking_dam", &[("simulation.scale".into(), "0.55".into())]).unwrap();
    assert_within_rounding(ctx, scene, 200);
}

/// The same with a moving obstacle, whose particles the GPU searches apart from the still
/// boundary (a binary search over their keys, `walk_moving`) and whose velocity its
/// compute_aii and predict_advection read: a piston pushing into a 2D tank, its face with
/// friction, 100 steps. Its particles are where the CPU run has them, to the bit (both
/// place them with the same code on the host), and the densest particle of any step is as
/// dense as the CPU's within 10 %.
#[test]
fn moving_obstacle_gpu_run_is_within_rounding_of_the_cpu_run() {
    let Some(ctx) = context() else { return };
    let (gpu, cpu, [densest_gpu, densest_cpu]) = assert_within_rounding(ctx, piston_tank(), 100);
    eprintln!("densest particle: GPU {:.3} %, CPU {:.3} % over rho0", 100.0 * densest_gpu, 100.0 * densest_cpu);
    // Without the piston's velocity in the GPU's source term its densest particle reached
    // 5.0 % against the CPU's 1.6 % (measured on lavapipe); the rms bound above passed then.
    assert!(densest_gpu <= 1.1 * densest_cpu, "the GPU compresses the water at the piston more: {densest_gpu} vs {densest_cpu}");
    let m = cpu.scene().build().moving_x.len();
    let bits = |x: &[Vec3]| {
        let mut b: Vec<[u32; 3]> = x[x.len() - m..].iter().map(|p| p.to_array().map(f32::to_bits)).collect();
        b.sort();
        b
    };
    let boundary = gpu.read_boundary().unwrap();
    assert_eq!(bits(&boundary), bits(cpu.boundary().0), "the GPU's piston is not where the CPU's is");
}

/// The piston tank as the wave flume runs it: the still walls extrapolated and sampled twice
/// a spacing (`domain.wall_sampling = 2`), the moving piston mirrored (its samples keep
/// p_b = 0, on the GPU as in sim.rs's find_walls): within rounding of the CPU run over 100
/// steps, and every moving sample's p_b 0 on the GPU.
#[test]
fn a_piston_on_fine_extrapolated_walls_gpu_run_is_within_rounding_of_the_cpu_run() {
    let Some(ctx) = context() else { return };
    let o = [("solver.boundary_pressure".to_string(), "extrapolated".to_string()), ("domain.wall_sampling".to_string(), "2".to_string())];
    let scene = Scene::from_toml("piston_tank", &piston_tank().to_toml(), &o).unwrap();
    let m = scene.build().moving_x.len();
    let (gpu, _, _) = assert_within_rounding(ctx, scene, 100);
    let p_b = gpu.boundary_pressures().unwrap();
    assert!(p_b[..p_b.len() - m].iter().any(|p| *p > 0.0), "no still sample has a pressure of its own");
    assert!(p_b[p_b.len() - m..].iter().all(|p| *p == 0.0), "a moving sample has an extrapolated pressure");
}

/// A 2D tank 1 m wide and 0.6 m tall at 0.02 m, water up to `water` m, a 2 ms step for
/// `frames` frames, and `rest` (obstacles, emitters, drains) appended.
fn tank_2d(name: &str, water: f32, frames: u32, rest: &str) -> Scene {
    let text = format!(
        "[simulation]\ndimensions = 2\nspacing = 0.02\ntime_step = 0.002\nframes = {frames}\n\n\
         [domain]\nmin = [0.0, 0.0]\nmax = [1.0, 0.6]\n\n[[fluid]]\nmin = [0.0, 0.0]\nmax = [1.0, {water}]\n\n{rest}"
    );
    Scene::from_toml(name, &text, &[]).unwrap()
}

/// A rigid body on the GPU (`moving_forces`, read back each step, the body advanced on the
/// host): a box of half water's density with friction dropped onto a 2D tank, 100 steps.
/// The fluid is within rounding of the CPU run (as above); the body's position and spin
/// differ from the CPU's by at most 1.5 times as much as those of the CPU runs started 1 ulp
/// off do, the body having sunk into the water.
#[test]
fn a_floating_body_gpu_run_is_within_rounding_of_the_cpu_run() {
    let Some(ctx) = context() else { return };
    let rest = "[[obstacle]]\nmin = [0.4, 0.3]\nmax = [0.6, 0.4]\nfriction = 0.01\n\
                [obstacle.body]\ndensity = 500\nangle = 0.0\nangular_velocity = 20.0\n";
    let scene = tank_2d("floating_box", 0.3, 10, rest);
    let (gpu, cpu, _, perturbed) = within_rounding(ctx, scene, 100);
    let (g, c) = (gpu.bodies()[0], cpu.bodies()[0]);
    let off = |b: &iisph_core::bodies::BodyState| ((b.centre - c.centre).length(), (b.omega - c.omega).length());
    let (dx, dw) = off(&g);
    let ulp: Vec<(f32, f32)> = perturbed.iter().map(|s| off(&s.bodies()[0])).collect();
    let (ux, uw) = ulp.iter().fold((0.0f32, 0.0f32), |(a, b), &(x, w)| (a.max(x), b.max(w)));
    eprintln!("body: GPU - CPU {dx:.3e} m, {dw:.3e} rad/s; 1-ulp CPU runs {ulp:?}");
    assert!(c.centre.y < 0.345, "the CPU's body did not sink in: {}", c.centre.y);
    assert!(dx <= 1.5 * ux && dw <= 1.5 * uw, "GPU body {dx:e} m, {dw:e} rad/s off the CPU's, 1-ulp runs {ux:e}, {uw:e}");
}

/// Water in and out on the GPU: a 2D jet into a tank with a drain on the floor, 150 steps
/// (about 30 layers emitted, 0.3 s). The fluid is within rounding of the CPU run, the same
/// particles are born (the count is the clock's), and the drained counts agree within 10 %
/// of the CPU's (a particle near the drain's face goes in a step earlier or later).
#[test]
fn an_emitter_and_a_drain_gpu_run_is_within_rounding_of_the_cpu_run() {
    let Some(ctx) = context() else { return };
    let rest = r#"
[[emitter]]
centre = [0.3, 0.3]
direction = [1.0, -1.0]
speed = 2.0
width = 0.06

[[drain]]
min = [0.7, 0.0]
max = [1.0, 0.04]
"#;
    let scene = tank_2d("jet_and_drain", 0.1, 150, rest);
    let (gpu, cpu, _, _) = within_rounding(ctx, scene, 150);
    let (g, c) = (gpu.last_stats(), cpu.last_stats());
    eprintln!("born GPU {} CPU {}; drained GPU {} CPU {}", gpu.born_count(), cpu.born_count(), g.drained, c.drained);
    assert_eq!(gpu.born_count(), cpu.born_count());
    assert!(gpu.born_count() > cpu.flow().initial as usize + 50, "the emitter ran");
    assert!(c.drained > 20, "the CPU run drained {}", c.drained);
    assert!((g.drained as f64 - c.drained as f64).abs() <= 0.1 * c.drained as f64, "drained GPU {} CPU {}", g.drained, c.drained);
}

/// A step the GPU retakes puts the moving obstacle back where the kept state had it: the
/// piston tank at 0.02 m on a 9 ms step to 0.1 s (some of whose steps are retaken), the piston's particles
/// where its path puts them at the simulation's time after every step (as sets, to the bit).
#[test]
fn a_retaken_step_puts_the_moving_obstacle_back_on_the_gpu() {
    let Some(ctx) = context() else { return };
    // At 0.02 m and 9 ms, as tests/motion.rs retakes it on the CPU (a tenth of the
    // particles; at 10 ms the run is refused at step 2, 0.204 % against 2 eta = 0.2 %).
    let o = [("simulation.spacing".to_string(), "0.02".to_string()), ("simulation.time_step".to_string(), "0.009".to_string())];
    let scene = Scene::from_toml("piston_tank", &piston_tank().to_toml(), &o).unwrap();
    let built = scene.build().moving_x;
    let path = scene.path_of(0).unwrap();
    let mut gpu = iisph_gpu::GpuSimulation::new(ctx, scene).unwrap();
    let bits = |x: &[Vec3]| {
        let mut b: Vec<[u32; 3]> = x.iter().map(|p| p.to_array().map(f32::to_bits)).collect();
        b.sort();
        b
    };
    let mut retaken = 0;
    while gpu.time() < 0.1 - 1e-9 {
        retaken += gpu.step_until(0.1).unwrap().rejected;
        let pose = path.pose(gpu.time());
        let want: Vec<Vec3> = built.iter().map(|&p| pose.apply(p)).collect();
        let now = gpu.read_boundary().unwrap();
        assert_eq!(bits(&now[now.len() - built.len()..]), bits(&want), "the piston is not at its pose of t = {}", gpu.time());
    }
    assert!(retaken > 0, "no step was retaken: the rewind was not tried");
}

/// `steps` steps of `scene` on the GPU and the CPU (rayon) and four CPU runs from initial
/// positions moved by one unit in the last place: the GPU run's rms distance from the CPU
/// run is at most 1.5 times the largest of the four's (see the test above). Returns the
/// GPU and CPU runs and the largest particle compression each measured over the steps
/// ([`within_rounding`] returns the four perturbed runs too).
fn assert_within_rounding(ctx: GpuContext, scene: Scene, steps: u32) -> (iisph_gpu::GpuSimulation, iisph_core::Simulation, [f32; 2]) {
    let (gpu, cpu, densest, _) = within_rounding(ctx, scene, steps);
    (gpu, cpu, densest)
}

type Runs = (iisph_gpu::GpuSimulation, iisph_core::Simulation, [f32; 2], Vec<iisph_core::Simulation>);

fn within_rounding(ctx: GpuContext, scene: Scene, steps: u32) -> Runs {
    let s = scene.simulation.spacing;
    let mut gpu = iisph_gpu::GpuSimulation::new(ctx, scene.clone()).unwrap();
    let mut cpu = iisph_core::Simulation::new(scene.clone(), Exec::Rayon).unwrap();
    let nudges: [fn(Vec3) -> Vec3; 4] = [
        |p| Vec3::new(p.x.next_up(), p.y.next_up(), p.z.next_up()),
        |p| Vec3::new(p.x.next_down(), p.y.next_down(), p.z.next_down()),
        |p| Vec3::new(p.x.next_up(), p.y, p.z),
        |p| Vec3::new(p.x, p.y.next_down(), p.z),
    ];
    let mut perturbed: Vec<iisph_core::Simulation> = nudges
        .iter()
        .map(|nudge| {
            let mut sim = iisph_core::Simulation::new(scene.clone(), Exec::Rayon).unwrap();
            let x: Vec<Vec3> = sim.positions().into_iter().map(nudge).collect();
            let v = sim.velocities();
            sim.set_state(&x, &v).unwrap();
            sim
        })
        .collect();
    let (mut flips_gpu, mut flips_cpu, mut densest) = (0, vec![0; perturbed.len()], [0.0f32; 2]);
    for _ in 0..steps {
        let (g, c) = (gpu.step().unwrap(), cpu.step().unwrap());
        flips_gpu += (g.iterations != c.iterations) as u32;
        densest = [densest[0].max(g.max_density_error), densest[1].max(c.max_density_error)];
        for (sim, flips) in perturbed.iter_mut().zip(&mut flips_cpu) {
            *flips += (sim.step().unwrap().iterations != c.iterations) as u32;
        }
    }
    let rms = |a: &[Vec3], b: &[Vec3]| {
        (a.iter().zip(b).map(|(p, q)| ((*p - *q).length() / s).powi(2) as f64).sum::<f64>() / a.len() as f64).sqrt()
    };
    let xc = cpu.positions();
    let g = rms(&gpu.state().unwrap().0, &xc);
    let u: Vec<f64> = perturbed.iter().map(|sim| rms(&sim.positions(), &xc)).collect();
    let worst = u.iter().cloned().fold(0.0, f64::max);
    eprintln!(
        "{}: after {steps} steps: GPU - CPU {g:.3e} spacings rms ({flips_gpu} iteration flips); 1-ulp CPU runs {u:?} ({flips_cpu:?} flips)",
        scene.name
    );
    assert!(u.iter().all(|&d| d > 0.0), "the perturbed runs should differ");
    assert!(g <= 1.5 * worst, "GPU - CPU {g:e} exceeds the rounding sensitivity {worst:e} by more than 1.5x");
    (gpu, cpu, densest, perturbed)
}

/// The memory estimate said before allocating bounds what the simulation then allocates,
/// from above and within 10 % (plus its 1 MiB allowance for small buffers).
#[test]
fn memory_estimate_bounds_the_allocation() {
    for scale in ["0.55", "1"] {
        let Some(ctx) = context() else { return };
        let scene = Scene::load("breaking_dam", &[("simulation.scale".into(), scale.into())]).unwrap();
        let keys = scene.grid_geometry().unwrap().key_count as u64;
        let estimate = iisph_gpu::estimated_memory(&scene, keys);
        let sim = iisph_gpu::GpuSimulation::new(ctx, scene).unwrap();
        let actual = sim.memory_bytes();
        let per_fluid = iisph_gpu::bytes_per_fluid_particle();
        eprintln!("scale {scale}: estimate {estimate} B, allocated {actual} B ({per_fluid:.1} B per fluid particle declared)");
        // The declared per-particle arrays are part of what is allocated, not more.
        assert!(actual as f64 >= per_fluid * sim.fluid_count() as f64, "{actual} B < {per_fluid} B x {}", sim.fluid_count());
        assert!(estimate >= actual, "estimate {estimate} < allocated {actual}");
        assert!((estimate - (1 << 20)) as f64 <= 1.1 * actual as f64, "estimate {estimate} far above allocated {actual}");
    }
}

/// One process makes and drops many devices, each running a few steps of a small scene
/// (a sweep or a Python session that makes a simulation per run): the 60th still works and
/// steps as the first did. On the H200 the 46th or so failed to load the driver while each
/// context made an instance of its own.
#[test]
fn many_contexts_in_one_process() {
    let Some(_) = context() else { return };
    let scene = Scene::load("hydrostatic_2d", &[("simulation.scale".into(), "0.3".into())]).unwrap();
    let mut first = None;
    for i in 0..60 {
        let ctx = iisph_gpu::GpuContext::new().unwrap_or_else(|e| panic!("context {i}: {e}"));
        let mut sim = iisph_gpu::GpuSimulation::new(ctx, scene.clone()).unwrap_or_else(|e| panic!("context {i}: {e}"));
        for _ in 0..3 {
            sim.step().unwrap_or_else(|e| panic!("context {i}: {e}"));
        }
        let x = sim.state().unwrap().0;
        match &first {
            None => first = Some(x),
            Some(f) => assert_eq!(f, &x, "context {i} stepped differently from the first"),
        }
    }
}

/// A scene larger than the adapter's memory is refused before anything is built or
/// allocated, with the numbers. Only checked where the adapter's memory is below what
/// the particle limit can ask for (lavapipe: 2 GiB).
#[test]
fn scene_too_large_for_gpu_memory_is_refused_before_allocating() {
    let Some(ctx) = context() else { return };
    let Some(total) = ctx.device_memory() else {
        eprintln!("the adapter reports no memory size: nothing to check");
        return;
    };
    // The smallest power-of-two scale whose estimate exceeds 90 % of the memory.
    let mut scale = 1.0f32;
    let scene = loop {
        // Loading validates, so a scale past the particle or grid limits is an Err here.
        let scene = Scene::load("breaking_dam", &[("simulation.scale".into(), scale.to_string())]);
        let Some(scene) = scene.ok().filter(|s| s.validate().is_ok() && s.grid_geometry().is_ok()) else {
            eprintln!("{} MiB is more than the particle and grid limits can ask for: nothing to check", total >> 20);
            return;
        };
        let keys = scene.grid_geometry().unwrap().key_count as u64;
        if iisph_gpu::estimated_memory(&scene, keys) > total / 10 * 9 {
            break scene;
        }
        scale *= 1.25;
    };
    let started = std::time::Instant::now();
    let Err(e) = iisph_gpu::GpuSimulation::new(ctx, scene) else { panic!("a scene past the GPU's memory was accepted") };
    let msg = e.to_string();
    eprintln!("{msg} ({:.2} s)", started.elapsed().as_secs_f64());
    assert!(msg.contains("MiB of GPU memory") && msg.contains("fluid") && msg.contains(&format!("{} MiB", total >> 20)), "{msg}");
}

/// The GPU advances simulated time as the CPU does: after 20 fixed steps the clocks are
/// equal, after 20 adaptive steps (up to 8 ms, so that the CFL bound and the iteration
/// feedback act) they agree to the GPU-CPU rounding of the speeds the steps come from,
/// and a step shortened to a set end lands on it exactly on both.
#[test]
fn gpu_time_advances_as_the_cpu_time() {
    for adaptive in [false, true] {
        let Some(ctx) = context() else { return };
        let mut scene = Scene::load("breaking_dam", &[("simulation.scale".into(), "0.55".into())]).unwrap();
        scene.simulation.adaptive_time_step = adaptive;
        scene.simulation.time_step = if adaptive { 0.008 } else { 0.0035 };
        let mut gpu = iisph_gpu::GpuSimulation::new(ctx, scene.clone()).unwrap();
        let mut cpu = iisph_core::Simulation::new(scene, Exec::Rayon).unwrap();
        let mut dts = Vec::new();
        for _ in 0..20 {
            let (g, c) = (gpu.step().unwrap(), cpu.step().unwrap());
            dts.push((g.dt, c.dt));
        }
        eprintln!("adaptive {adaptive}: GPU {} s, CPU {} s; steps {dts:?}", gpu.time(), cpu.time());
        assert!(gpu.time() > 0.0);
        if adaptive {
            assert!(dts.iter().any(|&(_, c)| c != 0.008), "the adaptive step never acted");
            assert!((gpu.time() - cpu.time()).abs() <= 1e-3 * cpu.time());
        } else {
            assert_eq!(gpu.time(), cpu.time());
        }
        let end = cpu.time().max(gpu.time()) + 0.0021;
        while cpu.time() < end {
            cpu.step_until(end).unwrap();
        }
        while gpu.time() < end {
            gpu.step_until(end).unwrap();
        }
        assert_eq!((gpu.time(), cpu.time()), (end, end));
    }
}

/// Band et al. 2018's solved boundary is not ported to the GPU: a scene asking for it is
/// CPU-only (`auto` takes rayon for it) and refused on the GPU as bad input, with one line
/// saying where it runs. The mirrored and extrapolated ones run there.
#[test]
fn a_solved_boundary_is_refused_on_the_gpu() {
    let model = |m: &str| Scene::load("hydrostatic_2d", &[("solver.boundary_pressure".into(), m.into())]).unwrap();
    for m in ["mirrored", "extrapolated"] {
        assert_eq!(iisph_gpu::cpu_only(&model(m)), None, "{m}");
    }
    assert!(iisph_gpu::cpu_only(&model("solved")).is_some_and(|why| why.contains("solved")));
    let Some(ctx) = context() else { return };
    let scene = Scene::load("hydrostatic_2d", &[("solver.boundary_pressure".into(), "solved".into())]).unwrap();
    let e = iisph_gpu::GpuSimulation::new(ctx, scene).err().expect("refused");
    assert!(matches!(e, iisph_gpu::Error::Input(_)), "{e:?}");
    let line = e.to_string();
    assert!(line.contains("runs on the CPU solvers") && line.lines().count() == 1, "{line}");
}

/// The extrapolated boundary (Adami et al. 2012) on the GPU. Three steps of the 2D tank:
/// every boundary sample's pressure and every fluid pressure equal the CPU's up to the
/// rounding of a different summation order (a GPU that left p_b at 0, or integrated
/// without it, would be off by the whole wall pressure). Then a breaking_dam run tracks
/// the CPU run within the mirrored boundary's bounds.
#[test]
fn extrapolated_boundary_gpu_run_tracks_the_cpu_run() {
    let Some(ctx) = context() else { return };
    let extrapolated = ("solver.boundary_pressure".to_string(), "extrapolated".to_string());
    let scene = Scene::load("hydrostatic_2d", std::slice::from_ref(&extrapolated)).unwrap();
    let mut gpu = iisph_gpu::GpuSimulation::new(ctx, scene.clone()).unwrap();
    let mut cpu = iisph_core::Simulation::new(scene, Exec::Rayon).unwrap();
    for _ in 0..3 {
        gpu.step().unwrap();
        cpu.step().unwrap();
    }
    let (pg, pc) = (gpu.boundary_pressures().unwrap(), cpu.boundary_pressures().to_vec());
    let wet = pc.iter().filter(|&&p| p > 0.0).count();
    assert!(wet > 40, "{wet} boundary samples with a pressure");
    let d = scaled_difference(&pg, &pc);
    let fluid = scaled_difference(&gpu.fields().unwrap().p, &cpu.pressures());
    eprintln!("extrapolated tank, 3 steps: GPU-CPU difference of p_b {d:e}, of the fluid's p {fluid:e} of the scale ({wet} wet samples)");
    assert!(d < 1e-3 && fluid < 1e-3, "p_b {d}, p {fluid}");
    let Some(ctx) = context() else { return };
    let o = [("simulation.scale".to_string(), "0.55".to_string()), extrapolated];
    gpu_run_tracks_the_cpu_run(ctx, Scene::load("breaking_dam", &o).unwrap());
}

/// Resident memory of this process in KiB (Linux), or None.
fn rss_kib() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    s.lines().find(|l| l.starts_with("VmRSS:"))?.split_whitespace().nth(1)?.parse().ok()
}

/// A run's memory stays flat from step to step. Lavapipe inlines uniform-buffer contents
/// into its compiled shaders, so while the per-step parameters (dt, the solver's target)
/// were a uniform buffer every pass was compiled again each step: 8-15 MB more resident
/// memory a step on `hydrostatic_2d` (876 MB after 40 steps), and 3-4 times the step
/// time. They are a storage buffer now. Measured where /proc/self/status is readable.
#[test]
fn resident_memory_stays_flat_over_steps() {
    let Some(ctx) = context() else { return };
    let scene = Scene::load("hydrostatic_2d", &[]).unwrap();
    let mut sim = iisph_gpu::GpuSimulation::new(ctx, scene).unwrap();
    for _ in 0..10 {
        sim.step().unwrap();
    }
    let Some(before) = rss_kib() else {
        eprintln!("no /proc/self/status: nothing to check");
        return;
    };
    for _ in 0..30 {
        sim.step().unwrap();
    }
    let growth_mib = rss_kib().unwrap().saturating_sub(before) as f64 / 1024.0;
    eprintln!("resident memory grew {growth_mib:.1} MiB over 30 steps (from {} MiB)", before / 1024);
    assert!(growth_mib < 30.0, "resident memory grew {growth_mib:.1} MiB over 30 GPU steps");
}

/// A 2D tank 1 m wide with 0.3 m of water beside a piston that pushes 0.1 m in 0.5 s
/// (`0.05 (1 - cos(pi t / 0.5))`, in 5 linear pieces), its face with friction, at 0.01 m.
fn piston_tank() -> Scene {
    let text = r#"
[simulation]
dimensions = 2
spacing = 0.01
time_step = 0.002
frames = 10

[domain]
min = [0.0, 0.0]
max = [1.0, 0.6]

[[fluid]]
min = [0.1, 0.0]
max = [1.0, 0.3]

[[obstacle]]
min = [0.04, 0.0]
max = [0.1, 0.55]
friction = 0.01
[obstacle.motion]
type = "keyframes"
times = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5]
offsets = [[0.0, 0.0], [0.0048, 0.0], [0.0345, 0.0], [0.0655, 0.0], [0.0952, 0.0], [0.1, 0.0]]
"#;
    Scene::from_toml("piston_tank", text, &[]).unwrap()
}
