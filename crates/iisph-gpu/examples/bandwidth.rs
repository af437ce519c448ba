//! The adapter's memory bandwidth, the roofline the solver's passes are measured against:
//! `bandwidth [MIB]` (default 1024, capped at the adapter's buffer limits).
//!
//! Two measurements over one buffer pair, each the best of 5 rounds of 20 repetitions in
//! one submission (wall clock around submit and wait, so a round's fixed cost is spread
//! over 20 copies): `copy_buffer_to_buffer`, and a compute shader that copies one vec4
//! per thread (what a pass that streams its arrays can reach). Bandwidth counts bytes read
//! plus bytes written. Prints CSV.
use std::time::Instant;

use iisph_gpu::GpuContext;

const SHADER: &str = r#"
@group(0) @binding(0) var<storage, read> src: array<vec4<f32>>;
@group(0) @binding(1) var<storage, read_write> dst: array<vec4<f32>>;
@compute @workgroup_size(256)
fn copy(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = gid.x + gid.y * groups.x * 256u;
    if (i < arrayLength(&src)) {
        dst[i] = src[i];
    }
}
"#;

fn best_of(ctx: &GpuContext, rounds: u32, mut record: impl FnMut(&mut wgpu::CommandEncoder)) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..rounds {
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        record(&mut encoder);
        let t = Instant::now();
        ctx.queue.submit([encoder.finish()]);
        ctx.device.poll(wgpu::PollType::wait_indefinitely()).expect("device wait");
        best = best.min(t.elapsed().as_secs_f64());
    }
    best
}

fn main() {
    let mib: u64 = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(1024);
    let ctx = GpuContext::new().unwrap_or_else(|e| {
        eprintln!("error: {e}");
        std::process::exit(4)
    });
    let limit = ctx.limits.max_buffer_size.min(ctx.limits.max_storage_buffer_binding_size);
    let bytes = (mib << 20).min(limit) / 16 * 16;
    let usage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST;
    let make =
        |label| ctx.device.create_buffer(&wgpu::BufferDescriptor { label: Some(label), size: bytes, usage, mapped_at_creation: false });
    let (src, dst) = (make("src"), make("dst"));
    const REPEATS: u32 = 20;

    let copy = best_of(&ctx, 5, |e| {
        for _ in 0..REPEATS {
            e.copy_buffer_to_buffer(&src, 0, &dst, 0, bytes);
        }
    });

    let module = ctx
        .device
        .create_shader_module(wgpu::ShaderModuleDescriptor { label: Some("copy"), source: wgpu::ShaderSource::Wgsl(SHADER.into()) });
    let pipeline = ctx.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some("copy"),
        layout: None,
        module: &module,
        entry_point: Some("copy"),
        compilation_options: Default::default(),
        cache: None,
    });
    let group = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("copy"),
        layout: &pipeline.get_bind_group_layout(0),
        entries: &[
            wgpu::BindGroupEntry { binding: 0, resource: src.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 1, resource: dst.as_entire_binding() },
        ],
    });
    let blocks = (bytes / 16).div_ceil(256) as u32;
    let max_x = ctx.limits.max_compute_workgroups_per_dimension;
    let (gx, gy) = (blocks.min(max_x), blocks.div_ceil(max_x));
    let kernel = best_of(&ctx, 5, |e| {
        let mut cp = e.begin_compute_pass(&Default::default());
        cp.set_pipeline(&pipeline);
        cp.set_bind_group(0, &group, &[]);
        for _ in 0..REPEATS {
            cp.dispatch_workgroups(gx, gy, 1);
        }
    });
    let gbs = |secs: f64| 2.0 * bytes as f64 * REPEATS as f64 / secs / 1e9;
    println!("adapter,buffer_bytes,copy_buffer_gb_s,copy_kernel_gb_s");
    println!("{},{bytes},{:.1},{:.1}", ctx.adapter_name(), gbs(copy), gbs(kernel));
}
