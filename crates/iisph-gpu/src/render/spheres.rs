//! The spheres style of [`crate::Renderer`] in compute (shaders/spheres.wgsl): a
//! visibility buffer of the fluid's sphere impostors over the opaque scene, in place of an
//! instanced draw, which on a GH100 chip waits on its few graphics-capable units.

use super::frame::{ComputeFrame, Frame};
use super::shared::{begin_compute, grow_big_list, particle_groups};
use crate::layout::{SplatParams, BIG_GROUPS, WATER_TILE};
use crate::timer::Timer;
use crate::{GpuContext, Pipeline};

/// Where [`Spheres::encode`] finds the fluid: positions, velocities (packed), the field
/// in the pressure's slot, and the count.
pub(crate) type Fluid<'a> = (&'a wgpu::Buffer, &'a wgpu::Buffer, &'a wgpu::Buffer, u32);

pub(crate) struct Spheres {
    frame: ComputeFrame,
    /// spheres_clear, spheres_depth, spheres_depth_big, spheres_id, spheres_id_big and
    /// spheres_shade, and their uniform.
    passes: [Pipeline; 6],
    params: wgpu::Buffer,
    opaque_depth: wgpu::TextureView,
    /// Per pixel: the nearest surface's depth key, and its particle.
    depth_keys: wgpu::Buffer,
    ids: wgpu::Buffer,
    /// The particles covering many pixels: their count and indices (room for every one).
    big: wgpu::Buffer,
    size: (u32, u32),
}

impl Spheres {
    /// As [`super::water::Water::new`]: `camera_layout` is group 0 of the render passes;
    /// `format` the frame's, `size` its pixels, `own` its view where the shading can write
    /// it; `opaque_depth` the renderer's depth buffer; `solid_buffers` the container's
    /// vertex layout.
    pub(crate) fn new(
        ctx: &GpuContext,
        camera_layout: &wgpu::BindGroupLayout,
        (format, size, own): (wgpu::TextureFormat, (u32, u32), Option<&wgpu::TextureView>),
        opaque_depth: &wgpu::TextureView,
        solid_buffers: &[Option<wgpu::VertexBufferLayout>],
    ) -> Self {
        let dev = &ctx.device;
        let buffer = |label, bytes: u64, usage| {
            dev.create_buffer(&wgpu::BufferDescriptor { label: Some(label), size: bytes, usage, mapped_at_creation: false })
        };
        let pixels = size.0 as u64 * size.1 as u64;
        let pass = |entry| Pipeline::new(ctx, crate::passes::pipeline(entry));
        Self {
            frame: ComputeFrame::new(ctx, camera_layout, (format, size, own), solid_buffers),
            passes: ["spheres_clear", "spheres_depth", "spheres_depth_big", "spheres_id", "spheres_id_big", "spheres_shade"].map(pass),
            params: buffer(
                "spheres",
                std::mem::size_of::<SplatParams>() as u64,
                wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            ),
            opaque_depth: opaque_depth.clone(),
            depth_keys: buffer("spheres depth", 4 * pixels, wgpu::BufferUsages::STORAGE),
            ids: buffer("spheres particles", 4 * pixels, wgpu::BufferUsages::STORAGE),
            big: buffer("spheres big particles", 8, wgpu::BufferUsages::STORAGE),
            size,
        }
    }

    /// Where the renderer draws the opaque scene in this style (an RGBA8 target).
    pub(crate) fn scene_view(&self) -> &wgpu::TextureView {
        self.frame.scene_view()
    }

    /// The next frame's uniform, for `n` fluid particles (the list of big ones grown to
    /// hold them all).
    pub(crate) fn write_uniform(&mut self, ctx: &GpuContext, n: u32) {
        grow_big_list(ctx, &mut self.big, n);
        let (width, height) = self.size;
        let params = SplatParams { n, groups_x: particle_groups(ctx, n).0, width, height, ..Default::default() };
        ctx.queue.write_buffer(&self.params, 0, bytemuck::bytes_of(&params));
    }

    /// Everything after the opaque pass, which drew into [`Spheres::scene_view`] and left
    /// its depth in `depth`: the fluid's visibility buffer and its shading, into `frame`
    /// (or an image then drawn into it), and the translucent walls over it (`container`,
    /// as [`ComputeFrame::finish`] takes it). `camera` is the camera uniform,
    /// `camera_group` group 0 of the render passes.
    pub(crate) fn encode(
        &self,
        (ctx, encoder, timer): (&GpuContext, &mut wgpu::CommandEncoder, Option<&Timer>),
        (camera, camera_group): (&wgpu::Buffer, &wgpu::BindGroup),
        (depth, frame): (&wgpu::TextureView, Frame),
        (x, v, p, n): Fluid,
        container: Option<(&wgpu::Buffer, u32, u32)>,
    ) {
        let (w, h) = self.size;
        let out = self.frame.output(&frame);
        let pixels = w as u64 * h as u64;
        let (n64, tv) = (n as u64, wgpu::BindingResource::TextureView);
        let resources = [
            camera.as_entire_binding(),
            self.params.as_entire_binding(),
            x.as_entire_binding(),
            v.as_entire_binding(),
            p.as_entire_binding(),
            tv(&self.opaque_depth),
            self.depth_keys.as_entire_binding(),
            self.ids.as_entire_binding(),
            tv(self.frame.scene_view()),
            tv(out),
            self.frame.surface_depth().as_entire_binding(),
            self.big.as_entire_binding(),
        ];
        let elements = [1, 1, n64, 3 * n64, n64, 0, pixels, pixels, 0, 0, pixels, n64 + 1];
        let groups = self.passes.each_ref().map(|pass| pass.bind_resources(ctx, &resources, &elements));
        {
            let mut cp = begin_compute((&mut *encoder, timer), "spheres");
            let big = (BIG_GROUPS, 1);
            let dispatches = [
                particle_groups(ctx, (w * h).max(1)),
                particle_groups(ctx, n),
                big,
                particle_groups(ctx, n),
                big,
                (w.div_ceil(WATER_TILE), h.div_ceil(WATER_TILE)),
            ];
            for (k, (pass, group)) in self.passes.iter().zip(&groups).enumerate() {
                // No particle: nothing to splat, only the clear and the opaque scene.
                if n == 0 && (1..=4).contains(&k) {
                    continue;
                }
                cp.set_pipeline(&pass.pipeline);
                cp.set_bind_group(0, group, &[]);
                cp.dispatch_workgroups(dispatches[k].0, dispatches[k].1, 1);
            }
        }
        self.frame.finish((encoder, timer), (camera_group, depth), frame, container);
    }
}
