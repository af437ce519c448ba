//! One solver pass on the GPU: a WGSL entry point (composed by crate::wgsl) bound to
//! buffers, dispatched over the fluid particles; [`PassDecl`], a pass declared as data
//! (the rows of the step's pass table, crates/iisph-gpu/src/passes.rs); and
//! [`PipelineDecl`] / [`Pipeline`], the sort's, scan's and cell ranges' entry points
//! declared the same way, bound to their callers' buffers with every buffer's size
//! checked against its slot.

use crate::buffers::{Buffers, Elem};
use crate::layout::{GpuParams, WORKGROUP_SIZE};
use crate::wgsl::pass_module;
use crate::{GpuContext, Timer};

/// How a pass uses a binding.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Access {
    Uniform,
    Read,
    ReadWrite,
}

/// One declared binding: the array's name (a `Buffers` field, and the WGSL variable) and
/// how the pass uses it. Its binding number is its place in the pass's list.
#[derive(Clone, Copy)]
pub struct Binding {
    pub name: &'static str,
    pub access: Access,
    pub(crate) buffer: fn(&Buffers) -> &wgpu::Buffer,
}

/// Which shared bindings come first, and how the pass is dispatched.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// Walks neighbours (shaders/neighbours.wgsl): bindings 0 to 8 are [`NEIGHBOURS`],
    /// its own start at 9; one thread per fluid particle.
    Walks,
    /// One thread per fluid particle, no walk: bindings 0 and 1 are [`COMMON`], its own
    /// start at 2.
    Particles,
    /// One workgroup (the reductions and the loop control), on [`COMMON`].
    Single,
}

/// A pass as data: a row of the pass table.
#[derive(Clone, Copy)]
pub struct PassDecl {
    /// The WGSL entry point, and the pass's name in timings.
    pub entry: &'static str,
    /// Its file in shaders/.
    pub file: &'static str,
    pub kind: Kind,
    /// Its own bindings, after the shared ones.
    pub own: &'static [Binding],
}

impl PassDecl {
    /// Every binding of the pass in binding order: the shared ones, then its own.
    pub fn bindings(&self) -> impl Iterator<Item = &'static Binding> {
        let shared = if self.kind == Kind::Walks { NEIGHBOURS } else { COMMON };
        shared.iter().chain(self.own)
    }
}

/// `bind!(rho, Read)`: the binding of the `Buffers` field `rho`, named after it.
macro_rules! bind {
    ($name:ident, $access:ident) => {
        $crate::pass::Binding { name: stringify!($name), access: $crate::pass::Access::$access, buffer: |b| &b.$name }
    };
}
pub(crate) use bind;

/// Bindings 0 and 1 of every pass (shaders/common.wgsl).
pub const COMMON: &[Binding] = &[bind!(params, Read), bind!(spread, Read)];
/// Bindings 0 to 8 of every pass that walks neighbours (common.wgsl, neighbours.wgsl).
pub const NEIGHBOURS: &[Binding] = &[
    bind!(params, Read),
    bind!(spread, Read),
    bind!(x, Read),
    bind!(fluid_start, Read),
    bind!(fluid_end, Read),
    bind!(boundary, Read),
    bind!(boundary_start, Read),
    bind!(boundary_end, Read),
    bind!(moving, Read),
];

/// One binding of a [`PipelineDecl`]: its WGSL name, access and element type. Its binding
/// number is its place in the row.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Slot {
    pub name: &'static str,
    pub access: Access,
    pub elem: Elem,
}

/// An entry point of the sort, scan or cell ranges as data: a row of
/// [`crate::passes::PIPELINES`]. Unlike a [`PassDecl`] it names no solver array: the
/// caller binds its own buffers (ping-pong halves, scan levels), each checked against its
/// slot's size.
#[derive(Clone, Copy, Debug)]
pub struct PipelineDecl {
    pub entry: &'static str,
    pub file: &'static str,
    pub slots: &'static [Slot],
}

/// What is wrong with binding buffers of `sizes` bytes to `decl`'s slots, where slot k
/// must hold `elements[k]` elements: one line each (empty: nothing).
pub fn size_problems(decl: &PipelineDecl, sizes: &[u64], elements: &[u64]) -> Vec<String> {
    if sizes.len() != decl.slots.len() || elements.len() != decl.slots.len() {
        return vec![format!("{}: {} buffers for {} slots", decl.entry, sizes.len(), decl.slots.len())];
    }
    let mut out = Vec::new();
    for (k, slot) in decl.slots.iter().enumerate() {
        let need = elements[k].max(1) * slot.elem.bytes();
        if sizes[k] < need {
            out.push(format!(
                "{}: binding {k} `{}` needs {} {:?} elements ({need} bytes), the buffer has {} bytes",
                decl.entry, slot.name, elements[k], slot.elem, sizes[k]
            ));
        }
    }
    out
}

/// A [`PipelineDecl`] built: its pipeline and explicit bind-group layout.
pub struct Pipeline {
    pub decl: &'static PipelineDecl,
    pub pipeline: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
}

impl Pipeline {
    pub fn new(ctx: &GpuContext, decl: &'static PipelineDecl) -> Self {
        let types: Vec<wgpu::BindingType> = decl.slots.iter().map(|s| binding_type(s.access, Some(s.elem))).collect();
        let (layout, pipeline) = build(ctx, decl.file, decl.entry, &types);
        Self { decl, pipeline, layout }
    }

    /// A bind group of `buffers` in slot order, slot k holding `elements[k]` elements.
    /// A buffer too small for its slot is a bug of the caller's: it panics, naming it.
    pub fn bind(&self, ctx: &GpuContext, buffers: &[&wgpu::Buffer], elements: &[u64]) -> wgpu::BindGroup {
        let resources: Vec<wgpu::BindingResource> = buffers.iter().map(|b| b.as_entire_binding()).collect();
        self.bind_resources(ctx, &resources, elements)
    }

    /// As [`Pipeline::bind`], where some slots are textures (their element counts unused).
    pub fn bind_resources(&self, ctx: &GpuContext, resources: &[wgpu::BindingResource], elements: &[u64]) -> wgpu::BindGroup {
        let sizes: Vec<u64> = resources
            .iter()
            .map(|r| match r {
                wgpu::BindingResource::Buffer(b) => b.buffer.size(),
                _ => u64::MAX,
            })
            .collect();
        let problems = size_problems(self.decl, &sizes, elements);
        assert!(problems.is_empty(), "{}", problems.join("; "));
        let entries: Vec<wgpu::BindGroupEntry> =
            resources.iter().enumerate().map(|(i, r)| wgpu::BindGroupEntry { binding: i as u32, resource: r.clone() }).collect();
        ctx.device.create_bind_group(&wgpu::BindGroupDescriptor { label: Some(self.decl.entry), layout: &self.layout, entries: &entries })
    }
}

/// How a binding of `access` to elements `elem` is laid out: a uniform or storage buffer,
/// or one of the textures the renderer's passes read or write.
fn binding_type(access: Access, elem: Option<Elem>) -> wgpu::BindingType {
    let texture =
        |sample_type| wgpu::BindingType::Texture { sample_type, view_dimension: wgpu::TextureViewDimension::D2, multisampled: false };
    let buffer = |ty| wgpu::BindingType::Buffer { ty, has_dynamic_offset: false, min_binding_size: None };
    match (access, elem) {
        (_, Some(Elem::DepthTexture)) => texture(wgpu::TextureSampleType::Depth),
        (_, Some(Elem::Texture)) => texture(wgpu::TextureSampleType::Float { filterable: false }),
        (_, Some(Elem::StorageTexture)) => wgpu::BindingType::StorageTexture {
            access: wgpu::StorageTextureAccess::WriteOnly,
            format: wgpu::TextureFormat::Rgba8Unorm,
            view_dimension: wgpu::TextureViewDimension::D2,
        },
        (Access::Uniform, _) => buffer(wgpu::BufferBindingType::Uniform),
        (Access::Read, _) => buffer(wgpu::BufferBindingType::Storage { read_only: true }),
        (Access::ReadWrite, _) => buffer(wgpu::BufferBindingType::Storage { read_only: false }),
    }
}

/// The explicit layout (binding k: `types[k]`) and the pipeline of entry point `entry`
/// of shaders/`file`. Explicit, so a pass may leave a binding of its file unused.
fn build(ctx: &GpuContext, file: &str, entry: &str, types: &[wgpu::BindingType]) -> (wgpu::BindGroupLayout, wgpu::ComputePipeline) {
    let module = pass_module(ctx, file);
    let layout_entries: Vec<wgpu::BindGroupLayoutEntry> = types
        .iter()
        .enumerate()
        .map(|(i, ty)| wgpu::BindGroupLayoutEntry { binding: i as u32, visibility: wgpu::ShaderStages::COMPUTE, ty: *ty, count: None })
        .collect();
    let group_layout =
        ctx.device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor { label: Some(entry), entries: &layout_entries });
    let layout = ctx.device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(entry),
        bind_group_layouts: &[Some(&group_layout)],
        immediate_size: 0,
    });
    let pipeline = ctx.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(entry),
        layout: Some(&layout),
        module: &module,
        entry_point: Some(entry),
        compilation_options: Default::default(),
        cache: None,
    });
    (group_layout, pipeline)
}

/// A bind group of `buffers` at bindings 0, 1, 2, ...
fn bind_group(ctx: &GpuContext, label: &str, layout: &wgpu::BindGroupLayout, buffers: &[&wgpu::Buffer]) -> wgpu::BindGroup {
    let entries: Vec<wgpu::BindGroupEntry> =
        buffers.iter().enumerate().map(|(i, buf)| wgpu::BindGroupEntry { binding: i as u32, resource: buf.as_entire_binding() }).collect();
    ctx.device.create_bind_group(&wgpu::BindGroupDescriptor { label: Some(label), layout, entries: &entries })
}

/// A compute pass over `n_fluid` particles, WORKGROUP_SIZE per workgroup, laid out in 2D
/// under `params.groups_x`.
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
        Self::entry(ctx, &format!("{name}.wgsl"), name, params, bindings)
    }

    /// The pass a table row declares, bound to the arrays of `buffers`.
    pub(crate) fn declared(ctx: &GpuContext, params: &GpuParams, buffers: &Buffers, decl: &PassDecl) -> Self {
        let bindings: Vec<(&wgpu::Buffer, Access)> = decl.bindings().map(|b| ((b.buffer)(buffers), b.access)).collect();
        let pass = Self::entry(ctx, decl.file, decl.entry, params, &bindings);
        if decl.kind == Kind::Single {
            pass.single()
        } else {
            pass
        }
    }

    /// Entry point `name` of shaders/`file`.
    pub fn entry(ctx: &GpuContext, file: &str, name: &'static str, params: &GpuParams, bindings: &[(&wgpu::Buffer, Access)]) -> Self {
        let types: Vec<wgpu::BindingType> = bindings.iter().map(|(_, a)| binding_type(*a, None)).collect();
        let (group_layout, pipeline) = build(ctx, file, name, &types);
        let buffers: Vec<&wgpu::Buffer> = bindings.iter().map(|(b, _)| *b).collect();
        let group = bind_group(ctx, name, &group_layout, &buffers);
        let blocks = params.n_fluid.div_ceil(WORKGROUP_SIZE).max(1);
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
