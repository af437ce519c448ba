//! The renderer's GPU helpers, shared by the billboards and the water style: its formats,
//! how a pipeline meets the depth buffer, and the pipeline, texture and render-pass
//! builders.

use crate::layout::WORKGROUP_SIZE;
use crate::timer::Timer;
use crate::GpuContext;

pub(crate) const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
pub(crate) const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// How a pipeline meets the depth buffer.
#[derive(Clone, Copy, PartialEq, Eq)]
pub(crate) enum Depth {
    /// Tested (less) and written: opaque surfaces.
    Write,
    /// Tested, not written: translucent surfaces.
    Test,
    /// Neither tested nor written, in a pass with a depth buffer (the water's composed
    /// frame drawn under its translucent walls).
    Ignore,
}

/// A render pipeline of the renderer: its vertex entry and buffers, fragment entry,
/// topology, depth use, and target format and blending.
#[allow(clippy::too_many_arguments)]
pub(crate) fn pipeline(
    dev: &wgpu::Device,
    layout: &wgpu::PipelineLayout,
    module: &wgpu::ShaderModule,
    (vs, buffers): (&str, &[Option<wgpu::VertexBufferLayout>]),
    fs: &str,
    topology: wgpu::PrimitiveTopology,
    depth: Depth,
    (format, blend): (wgpu::TextureFormat, Option<wgpu::BlendState>),
) -> wgpu::RenderPipeline {
    dev.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(fs),
        layout: Some(layout),
        vertex: wgpu::VertexState { module, entry_point: Some(vs), compilation_options: Default::default(), buffers },
        primitive: wgpu::PrimitiveState { topology, ..Default::default() },
        depth_stencil: Some(wgpu::DepthStencilState {
            format: DEPTH_FORMAT,
            depth_write_enabled: Some(depth == Depth::Write),
            depth_compare: Some(if depth == Depth::Ignore { wgpu::CompareFunction::Always } else { wgpu::CompareFunction::Less }),
            stencil: Default::default(),
            bias: Default::default(),
        }),
        multisample: Default::default(),
        fragment: Some(wgpu::FragmentState {
            module,
            entry_point: Some(fs),
            compilation_options: Default::default(),
            targets: &[Some(wgpu::ColorTargetState { format, blend, write_mask: wgpu::ColorWrites::ALL })],
        }),
        multiview_mask: None,
        cache: None,
    })
}
/// A 2D texture of `width` x `height` (the renderer's targets).
pub(crate) fn texture(
    dev: &wgpu::Device,
    label: &str,
    format: wgpu::TextureFormat,
    (width, height): (u32, u32),
    usage: wgpu::TextureUsages,
) -> wgpu::Texture {
    dev.create_texture(&wgpu::TextureDescriptor {
        label: Some(label),
        size: wgpu::Extent3d { width, height, depth_or_array_layers: 1 },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage,
        view_formats: &[],
    })
}

/// One offscreen target of the settings' size, drawn into and read by later passes.
pub(crate) fn target(
    dev: &wgpu::Device,
    label: &str,
    format: wgpu::TextureFormat,
    size: (u32, u32),
    usage: wgpu::TextureUsages,
) -> (wgpu::Texture, wgpu::TextureView) {
    let texture = texture(dev, label, format, size, usage | wgpu::TextureUsages::TEXTURE_BINDING);
    let view = texture.create_view(&Default::default());
    (texture, view)
}

/// A buffer at `binding` of a fragment stage's group.
pub(crate) fn buffer_entry(binding: u32, ty: wgpu::BufferBindingType) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::FRAGMENT,
        ty: wgpu::BindingType::Buffer { ty, has_dynamic_offset: false, min_binding_size: None },
        count: None,
    }
}

/// A render pass into `color` (loaded or cleared), with a depth buffer (loaded or cleared,
/// and kept) if given, timed as `label` (and its fragments counted) where the renderer
/// profiles.
pub(crate) fn begin<'e>(
    (encoder, timer): (&'e mut wgpu::CommandEncoder, Option<&Timer>),
    label: &'static str,
    color: &wgpu::TextureView,
    load: wgpu::LoadOp<wgpu::Color>,
    depth: Option<(&wgpu::TextureView, wgpu::LoadOp<f32>)>,
) -> Pass<'e> {
    let (timestamp_writes, count) = timer.map_or((None, None), |t| t.render_writes(label));
    let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: Some(label),
        color_attachments: &[Some(wgpu::RenderPassColorAttachment {
            view: color,
            depth_slice: None,
            resolve_target: None,
            ops: wgpu::Operations { load, store: wgpu::StoreOp::Store },
        })],
        depth_stencil_attachment: depth.map(|(view, load)| wgpu::RenderPassDepthStencilAttachment {
            view,
            depth_ops: Some(wgpu::Operations { load, store: wgpu::StoreOp::Store }),
            stencil_ops: None,
        }),
        timestamp_writes,
        occlusion_query_set: None,
        multiview_mask: None,
    });
    if let Some((set, k)) = count {
        pass.begin_pipeline_statistics_query(set, k);
    }
    Counted { pass, counting: count.is_some() }
}

/// A compute pass of a rendered frame, timed as `label` where the renderer profiles (its
/// count, 0 fragments, keeps the frame's queries written).
pub(crate) fn begin_compute<'e>((encoder, timer): (&'e mut wgpu::CommandEncoder, Option<&Timer>), label: &'static str) -> ComputePass<'e> {
    let (timestamp_writes, count) = timer.map_or((None, None), |t| t.counted_writes(label));
    let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some(label), timestamp_writes });
    if let Some((set, k)) = count {
        pass.begin_pipeline_statistics_query(set, k);
    }
    Counted { pass, counting: count.is_some() }
}

/// A pass whose pipeline-statistics query the renderer ends when the pass ends.
pub(crate) trait CountedPass {
    fn end_count(&mut self);
}

impl CountedPass for wgpu::RenderPass<'_> {
    fn end_count(&mut self) {
        self.end_pipeline_statistics_query();
    }
}

impl CountedPass for wgpu::ComputePass<'_> {
    fn end_count(&mut self) {
        self.end_pipeline_statistics_query();
    }
}

/// A render or compute pass that ends its count, if it has one, when it ends.
pub(crate) struct Counted<P: CountedPass> {
    pass: P,
    counting: bool,
}

pub(crate) type Pass<'e> = Counted<wgpu::RenderPass<'e>>;
pub(crate) type ComputePass<'e> = Counted<wgpu::ComputePass<'e>>;

impl<P: CountedPass> std::ops::Deref for Counted<P> {
    type Target = P;
    fn deref(&self) -> &P {
        &self.pass
    }
}

impl<P: CountedPass> std::ops::DerefMut for Counted<P> {
    fn deref_mut(&mut self) -> &mut P {
        &mut self.pass
    }
}

impl<P: CountedPass> Drop for Counted<P> {
    fn drop(&mut self) {
        if self.counting {
            self.pass.end_count();
        }
    }
}

/// The 2D dispatch of one thread per fluid particle (WORKGROUP_SIZE a group) for `n`.
pub(crate) fn particle_groups(ctx: &GpuContext, n: u32) -> (u32, u32) {
    let blocks = n.div_ceil(WORKGROUP_SIZE).max(1);
    let x = blocks.min(ctx.limits.max_compute_workgroups_per_dimension);
    (x, blocks.div_ceil(x))
}

/// `list` made to hold the count and indices of `n` particles (the styles' list of
/// particles covering many pixels, billboard.wgsl's BIG_PIXELS), replaced where smaller.
pub(crate) fn grow_big_list(ctx: &GpuContext, list: &mut wgpu::Buffer, n: u32) {
    let bytes = 4 * (n as u64 + 1);
    if list.size() < bytes {
        *list = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("big particles"),
            size: bytes,
            usage: wgpu::BufferUsages::STORAGE,
            mapped_at_creation: false,
        });
    }
}
