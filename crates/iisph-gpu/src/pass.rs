//! One solver pass on the GPU: a WGSL entry point (on shaders/common.wgsl) bound to the
//! caller's buffers, dispatched over the fluid particles.

use crate::{pass_module, GpuContext, GpuParams};

/// A compute pass over `n_fluid` particles, 256 per workgroup, laid out in 2D under
/// `params.groups_x`.
pub struct Pass {
    name: &'static str,
    pipeline: wgpu::ComputePipeline,
    group: wgpu::BindGroup,
    groups: (u32, u32),
}

impl Pass {
    /// The entry point named like the file (`compute_density` in compute_density.wgsl),
    /// with `buffers` bound at 0, 1, 2, ... in order.
    pub fn new(ctx: &GpuContext, name: &'static str, params: &GpuParams, buffers: &[&wgpu::Buffer]) -> Self {
        let module = pass_module(ctx, &format!("{name}.wgsl"));
        let pipeline = ctx.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(name),
            layout: None,
            module: &module,
            entry_point: Some(name),
            compilation_options: Default::default(),
            cache: None,
        });
        let entries: Vec<wgpu::BindGroupEntry> = buffers
            .iter()
            .enumerate()
            .map(|(i, buf)| wgpu::BindGroupEntry { binding: i as u32, resource: buf.as_entire_binding() })
            .collect();
        let group = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(name),
            layout: &pipeline.get_bind_group_layout(0),
            entries: &entries,
        });
        let blocks = params.n_fluid.div_ceil(256).max(1);
        let x = params.groups_x.max(1);
        Self { name, pipeline, group, groups: (x.min(blocks), blocks.div_ceil(x)) }
    }

    /// Records the pass, in a debug group and compute pass named after it.
    pub fn encode(&self, encoder: &mut wgpu::CommandEncoder) {
        encoder.push_debug_group(self.name);
        {
            let mut cp = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some(self.name), timestamp_writes: None });
            cp.set_pipeline(&self.pipeline);
            cp.set_bind_group(0, &self.group, &[]);
            cp.dispatch_workgroups(self.groups.0, self.groups.1, 1);
        }
        encoder.pop_debug_group();
    }
}
