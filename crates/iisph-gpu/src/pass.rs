//! One solver pass on the GPU: a WGSL entry point (on shaders/common.wgsl) bound to the
//! caller's buffers, dispatched over the fluid particles.

use crate::{pass_module, GpuContext, GpuParams, Timer};

/// How a pass uses a binding.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Access {
    Uniform,
    Read,
    ReadWrite,
}

/// A compute pass over `n_fluid` particles, 256 per workgroup, laid out in 2D under
/// `params.groups_x`.
pub struct Pass {
    pub(crate) name: &'static str,
    pipeline: wgpu::ComputePipeline,
    group: wgpu::BindGroup,
    groups: (u32, u32),
}

impl Pass {
    /// The entry point named like the file (`compute_density` in compute_density.wgsl),
    /// with `bindings` bound at 0, 1, 2, ... in order. The layout is explicit, so a pass
    /// may leave a shared binding (shaders/common.wgsl) unused.
    pub fn new(ctx: &GpuContext, name: &'static str, params: &GpuParams, bindings: &[(&wgpu::Buffer, Access)]) -> Self {
        Self::entry(ctx, name, name, params, bindings)
    }

    /// Entry point `name` of shaders/`file`.wgsl.
    pub fn entry(ctx: &GpuContext, file: &str, name: &'static str, params: &GpuParams, bindings: &[(&wgpu::Buffer, Access)]) -> Self {
        let module = pass_module(ctx, &format!("{file}.wgsl"));
        let layout_entries: Vec<wgpu::BindGroupLayoutEntry> = bindings
            .iter()
            .enumerate()
            .map(|(i, (_, access))| wgpu::BindGroupLayoutEntry {
                binding: i as u32,
                visibility: wgpu::ShaderStages::COMPUTE,
                ty: wgpu::BindingType::Buffer {
                    ty: match access {
                        Access::Uniform => wgpu::BufferBindingType::Uniform,
                        Access::Read => wgpu::BufferBindingType::Storage { read_only: true },
                        Access::ReadWrite => wgpu::BufferBindingType::Storage { read_only: false },
                    },
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            })
            .collect();
        let group_layout =
            ctx.device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor { label: Some(name), entries: &layout_entries });
        let layout = ctx.device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some(name),
            bind_group_layouts: &[Some(&group_layout)],
            immediate_size: 0,
        });
        let pipeline = ctx.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(name),
            layout: Some(&layout),
            module: &module,
            entry_point: Some(name),
            compilation_options: Default::default(),
            cache: None,
        });
        let entries: Vec<wgpu::BindGroupEntry> = bindings
            .iter()
            .enumerate()
            .map(|(i, (buf, _))| wgpu::BindGroupEntry { binding: i as u32, resource: buf.as_entire_binding() })
            .collect();
        let group =
            ctx.device.create_bind_group(&wgpu::BindGroupDescriptor { label: Some(name), layout: &group_layout, entries: &entries });
        let blocks = params.n_fluid.div_ceil(256).max(1);
        let x = params.groups_x.max(1);
        Self { name, pipeline, group, groups: (x.min(blocks), blocks.div_ceil(x)) }
    }

    /// Dispatches one workgroup (for the single-workgroup reductions).
    pub fn single(mut self) -> Self {
        self.groups = (1, 1);
        self
    }

    /// Records the pass into an open compute pass.
    pub fn dispatch(&self, cp: &mut wgpu::ComputePass<'_>) {
        cp.set_pipeline(&self.pipeline);
        cp.set_bind_group(0, &self.group, &[]);
        cp.dispatch_workgroups(self.groups.0, self.groups.1, 1);
    }

    /// Records the pass with its workgroup counts read from `args` (x, y, z) on the GPU.
    pub fn dispatch_indirect(&self, cp: &mut wgpu::ComputePass<'_>, args: &wgpu::Buffer) {
        cp.set_pipeline(&self.pipeline);
        cp.set_bind_group(0, &self.group, &[]);
        cp.dispatch_workgroups_indirect(args, 0);
    }

    /// Records the pass, in a debug group and compute pass named after it (timed when a
    /// timer is given).
    pub fn encode(&self, encoder: &mut wgpu::CommandEncoder, timer: Option<&Timer>) {
        encoder.push_debug_group(self.name);
        {
            let timestamp_writes = timer.and_then(|t| t.writes(self.name));
            let mut cp = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some(self.name), timestamp_writes });
            self.dispatch(&mut cp);
        }
        encoder.pop_debug_group();
    }
}
