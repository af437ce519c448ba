//! What both styles' compute passes draw into, and how it reaches the frame: the opaque
//! scene's RGBA8 target (drawn first, read by the passes), the frame the last pass writes
//! (the renderer's own where it is RGBA8, else an image of its own then drawn into the
//! caller's view, `fs_blit`), the fluid surface's depth at each pixel, and the translucent
//! walls drawn over the frame against it (shaders/frame.wgsl).

use super::shared::{begin, buffer_entry, pipeline, target, Depth, COLOR_FORMAT};
use crate::timer::Timer;
use crate::GpuContext;

/// Where a frame is drawn: the renderer's own RGBA8 frame (the last compute pass writes
/// it), or another view (an image drawn into it).
pub(crate) enum Frame<'a> {
    Own(&'a wgpu::TextureView),
    View(&'a wgpu::TextureView),
}

pub(crate) struct ComputeFrame {
    scene: wgpu::TextureView,
    /// The renderer's frame where the passes can write it (RGBA8, storage), and the image
    /// of their own they write otherwise.
    own: Option<wgpu::TextureView>,
    composed: wgpu::TextureView,
    surface_depth: wgpu::Buffer,
    blit: wgpu::RenderPipeline,
    glass: wgpu::RenderPipeline,
    group: wgpu::BindGroup,
}

impl ComputeFrame {
    /// `camera_layout` is group 0 of the render passes; `format` the frame's, `size` its
    /// pixels, and `own` its view where the passes can write it; `solid_buffers` the
    /// container's vertex layout.
    pub(crate) fn new(
        ctx: &GpuContext,
        camera_layout: &wgpu::BindGroupLayout,
        (format, size, own): (wgpu::TextureFormat, (u32, u32), Option<&wgpu::TextureView>),
        solid_buffers: &[Option<wgpu::VertexBufferLayout>],
    ) -> Self {
        let dev = &ctx.device;
        let (_, scene) = target(dev, "opaque scene", COLOR_FORMAT, size, wgpu::TextureUsages::RENDER_ATTACHMENT);
        let (_, composed) = target(dev, "composed frame", COLOR_FORMAT, size, wgpu::TextureUsages::STORAGE_BINDING);
        let surface_depth = dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some("fluid surface depth"),
            size: 4 * size.0 as u64 * size.1 as u64,
            usage: wgpu::BufferUsages::STORAGE,
            mapped_at_creation: false,
        });
        let layout = dev.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("frame"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: false },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                buffer_entry(1, wgpu::BufferBindingType::Storage { read_only: true }),
            ],
        });
        let group = dev.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("frame"),
            layout: &layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: wgpu::BindingResource::TextureView(&composed) },
                wgpu::BindGroupEntry { binding: 1, resource: surface_depth.as_entire_binding() },
            ],
        });
        let pipeline_layout = dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("frame"),
            bind_group_layouts: &[Some(camera_layout), Some(&layout)],
            immediate_size: 0,
        });
        let module = crate::wgsl::pass_module(ctx, "frame.wgsl");
        let list = wgpu::PrimitiveTopology::TriangleList;
        let blending = Some(wgpu::BlendState::ALPHA_BLENDING);
        Self {
            blit: pipeline(dev, &pipeline_layout, &module, ("vs_screen", &[]), "fs_blit", list, Depth::Ignore, (format, None)),
            glass: pipeline(dev, &pipeline_layout, &module, ("vs_solid", solid_buffers), "fs_glass", list, Depth::Test, (format, blending)),
            scene,
            own: own.cloned(),
            composed,
            surface_depth,
            group,
        }
    }

    /// Where the renderer draws the opaque scene (an RGBA8 target).
    pub(crate) fn scene_view(&self) -> &wgpu::TextureView {
        &self.scene
    }

    pub(crate) fn surface_depth(&self) -> &wgpu::Buffer {
        &self.surface_depth
    }

    /// The images the last pass may write: the renderer's frame (where it can) and the
    /// image of its own.
    pub(crate) fn outputs(&self) -> (Option<&wgpu::TextureView>, &wgpu::TextureView) {
        (self.own.as_ref(), &self.composed)
    }

    /// Whether the last pass writes the image of its own for `frame` (then drawn into it).
    pub(crate) fn composes(&self, frame: &Frame) -> bool {
        matches!(frame, Frame::View(_)) || self.own.is_none()
    }

    /// The image the last pass writes for `frame`: one of [`ComputeFrame::outputs`].
    pub(crate) fn output(&self, frame: &Frame) -> &wgpu::TextureView {
        match &self.own {
            Some(own) if !self.composes(frame) => own,
            _ => &self.composed,
        }
    }

    /// After the last pass: its image drawn into `frame` where it did not write it, and the
    /// translucent walls over it (`container`: its vertices, and the first translucent one
    /// and their count), tested against `depth` (the opaque scene's) and the fluid's surface.
    pub(crate) fn finish(
        &self,
        (encoder, timer): (&mut wgpu::CommandEncoder, Option<&Timer>),
        (camera_group, depth): (&wgpu::BindGroup, &wgpu::TextureView),
        frame: Frame,
        container: Option<(&wgpu::Buffer, u32, u32)>,
    ) {
        let blit = self.composes(&frame);
        let glass = container.filter(|c| c.2 > 0);
        if !blit && glass.is_none() {
            return;
        }
        let (Frame::Own(view) | Frame::View(view)) = frame;
        let mut pass = begin((encoder, timer), "frame", view, wgpu::LoadOp::Load, Some((depth, wgpu::LoadOp::Load)));
        pass.set_bind_group(0, camera_group, &[]);
        pass.set_bind_group(1, &self.group, &[]);
        if blit {
            pass.set_pipeline(&self.blit);
            pass.draw(0..3, 0..1);
        }
        if let Some((buffer, first, count)) = glass {
            pass.set_pipeline(&self.glass);
            pass.set_vertex_buffer(0, buffer.slice(..));
            pass.draw(first..first + count, 0..1);
        }
    }
}
