//! `compute_density` on the GPU (shaders/compute_density.wgsl).

use crate::{pass_module, GpuContext, GpuParams};

/// The density pass over buffers the caller owns.
pub struct DensityPass {
    pipeline: wgpu::ComputePipeline,
    group: wgpu::BindGroup,
    groups: (u32, u32),
}

/// The buffers `compute_density` reads and writes, in binding order after the params.
pub struct DensityBuffers<'a> {
    pub params: &'a wgpu::Buffer,
    pub spread: &'a wgpu::Buffer,
    pub x: &'a wgpu::Buffer,
    pub fluid_start: &'a wgpu::Buffer,
    pub fluid_end: &'a wgpu::Buffer,
    pub boundary: &'a wgpu::Buffer,
    pub boundary_start: &'a wgpu::Buffer,
    pub boundary_end: &'a wgpu::Buffer,
    pub rho: &'a wgpu::Buffer,
}

impl DensityPass {
    pub fn new(ctx: &GpuContext, params: &GpuParams, b: &DensityBuffers) -> Self {
        let module = pass_module(ctx, "compute_density.wgsl");
        let pipeline = ctx.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("compute_density"),
            layout: None,
            module: &module,
            entry_point: Some("compute_density"),
            compilation_options: Default::default(),
            cache: None,
        });
        let buffers =
            [b.params, b.spread, b.x, b.fluid_start, b.fluid_end, b.boundary, b.boundary_start, b.boundary_end, b.rho];
        let entries: Vec<wgpu::BindGroupEntry> = buffers
            .iter()
            .enumerate()
            .map(|(i, buf)| wgpu::BindGroupEntry { binding: i as u32, resource: buf.as_entire_binding() })
            .collect();
        let group = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("compute_density"),
            layout: &pipeline.get_bind_group_layout(0),
            entries: &entries,
        });
        let blocks = params.n_fluid.div_ceil(256).max(1);
        let groups = (params.groups_x, blocks.div_ceil(params.groups_x.max(1)));
        Self { pipeline, group, groups }
    }

    pub fn encode(&self, encoder: &mut wgpu::CommandEncoder) {
        let mut cp = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("compute_density"), timestamp_writes: None });
        cp.set_pipeline(&self.pipeline);
        cp.set_bind_group(0, &self.group, &[]);
        cp.dispatch_workgroups(self.groups.0, self.groups.1, 1);
    }
}
