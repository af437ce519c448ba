//! The GPU building blocks against their CPU twins, on whatever adapter is present
//! (lavapipe in CI). Without an adapter the GPU tests skip with a message, unless
//! IISPH_REQUIRE_GPU is set (CI sets it), in which case they fail.

use iisph_core::grid::{CellRanges, INVALID_KEY};
use iisph_core::Scene;
use iisph_gpu::{CellRangesGpu, GpuContext, RadixSort};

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
        let text = std::fs::read_to_string(&path).unwrap();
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
