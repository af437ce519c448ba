//! The water style of [`crate::Renderer`]: screen-space fluid rendering from the particle
//! buffers (shaders/water.wgsl says what each step computes). Its buffers, pipelines and
//! bind groups; the renderer draws its opaque pass into [`Water::scene_view`], and
//! [`Water::encode`] records the rest: three compute passes (the splats; the smoothing;
//! the composite) and the frame. On the H200 at 1M particles and 1920 x 1080 the style
//! took 16.7 ms as draws and full-screen passes, which wait on the few graphics-capable
//! units of a GH100 chip, and 2.6 ms with the splats and the smoothing in compute
//! (BENCHMARKS.md, "Where the water style's time goes").

use super::frame::{ComputeFrame, Frame};
use super::shared::{begin_compute, grow_big_list, particle_groups};
use crate::layout::{SplatParams, BIG_GROUPS, WATER_TILE};
use crate::timer::Timer;
use crate::{GpuContext, Pipeline};
use glam::{Mat4, Vec3};
use iisph_core::Scene;

/// Times the x and y smoothing passes run (Truong and Yuksel 2018 use a few).
pub const SMOOTHING_ITERATIONS: usize = 2;
/// The filter's Gaussian sigma and its narrow range, in particle spacings.
const SIGMA_SPACINGS: f32 = 1.5;
const RANGE_SPACINGS: f32 = 2.0;
/// The largest filter radius in pixels (close-ups are smoothed less than SIGMA_SPACINGS
/// says, for a bounded cost per pixel).
const MAX_FILTER_RADIUS_PX: f32 = 24.0;
/// The absorption per metre times the tint's length scale (the domain height in 3D, two
/// spacings in 2D), before the channels' factors (1, 0.42, 0.24: red first). 3D: 16 (4
/// until 2026-12-24, when a full tank at rest read as half empty, its floor showing
/// through); 2D: 4 (the sheet is one spacing thick).
pub const ABSORPTION: f32 = 16.0;
const ABSORPTION_2D: f32 = 4.0;

pub use crate::layout::WaterUniform;

impl WaterUniform {
    /// For `scene` seen through `view` and `proj` in a `width` x `height` image. The
    /// tint's length scale is the domain height in 3D and the spacing in 2D (one layer of
    /// particles is all the thickness there is).
    pub fn new(scene: &Scene, view: Mat4, proj: Mat4, width: u32, height: u32) -> Self {
        let s = scene.simulation.spacing;
        let length = if scene.is_planar() { 2.0 * s } else { scene.domain_height().max(s) };
        let absorption = if scene.is_planar() { ABSORPTION_2D } else { ABSORPTION };
        let up = view.transform_vector3(Vec3::from(scene.camera.up).normalize_or(Vec3::Y));
        let (w, h) = (width as f32, height as f32);
        // A 2D scene's particle plane (z = 0) at the camera's target, from the eye: the
        // planar composite's depth (and its flag, > 0).
        let target = Vec3::from(scene.camera.target);
        let plane = if scene.is_planar() { (-view.transform_point3(Vec3::new(target.x, target.y, 0.0)).z).max(1e-6) } else { 0.0 };
        Self {
            screen: [1.0 / proj.x_axis.x, 1.0 / proj.y_axis.y, w, h],
            up: [up.x, up.y, up.z, plane],
            smoothing: [SIGMA_SPACINGS * s, 0.5 * proj.y_axis.y * h, RANGE_SPACINGS * s, absorption / length],
            limits: [MAX_FILTER_RADIUS_PX, 0.03 * h / length, proj.z_axis.z, proj.w_axis.z],
        }
    }
}

/// How many times coarser than the frame the thickness is splatted: 2 in 3D, where the
/// thickness only tints the water (Beer-Lambert) and its draw was 81 M blended fragments
/// at 1M particles, 16 ms of the H200's 28.8 ms frame (BENCHMARKS.md); 1 in 2D, whose
/// outline is the thickness field's iso-line.
pub(crate) fn thickness_down(scene: &Scene) -> u32 {
    if scene.is_planar() {
        1
    } else {
        2
    }
}

/// Which eye-depth image [`crate::Renderer::read_eye_depth`] copies back.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EyeDepth {
    /// The nearest sphere surface (step 2).
    Spheres,
    /// After the smoothing (what the composite shades).
    Smoothed,
}

pub(crate) struct Water {
    uniform: wgpu::Buffer,
    /// The opaque scene's target, the frame the composite writes, the translucent walls.
    frame: ComputeFrame,
    /// The smoothed eye depth, one f32 per pixel row by row (the splat's nearest surfaces
    /// are `depth_keys`, resolved in place; the x-smoothed a buffer the bind groups hold).
    smooth: wgpu::Buffer,
    /// Step 3's passes (shaders/water_smooth.wgsl) with their bind groups, in order.
    smoothing: Vec<(Pipeline, wgpu::BindGroup)>,
    /// Steps 1 and 2 (shaders/water_splat.wgsl): the clear and the pass, their uniform,
    /// the opaque scene's depth they test against, and the buffers they add into (the
    /// thickness sized for texels as many as the frame's: 2D splats it at full size).
    clear: Pipeline,
    splat: Pipeline,
    splat_big: Pipeline,
    /// The particles covering many pixels: their count and indices (room for every one).
    big: wgpu::Buffer,
    splat_params: wgpu::Buffer,
    opaque_depth: wgpu::TextureView,
    depth_keys: wgpu::Buffer,
    thickness_sum: wgpu::Buffer,
    /// Step 4 (shaders/water.wgsl): the pass, and its group drawing into the renderer's
    /// own frame (where that is RGBA8) or into `composed`, an RGBA8 image of its own.
    composite: Pipeline,
    into_frame: Option<wgpu::BindGroup>,
    into_composed: wgpu::BindGroup,
    /// The frame's size, pixels.
    size: (u32, u32),
}

/// Where [`Water::encode`] finds the fluid: positions, densities (the spray) and count.
pub(crate) type Fluid<'a> = (&'a wgpu::Buffer, &'a wgpu::Buffer, u32);

impl Water {
    /// `camera_layout` is group 0 of the render passes and `camera` its uniform (the
    /// billboard camera); `format` the frame's, `size` its pixels, and `frame` its view
    /// where the composite can write it (RGBA8, storage); `opaque_depth` the renderer's
    /// depth buffer; `solid_buffers` the container's vertex layout (the translucent walls
    /// are drawn here).
    pub(crate) fn new(
        ctx: &GpuContext,
        (camera_layout, camera): (&wgpu::BindGroupLayout, &wgpu::Buffer),
        (format, size, frame): (wgpu::TextureFormat, (u32, u32), Option<&wgpu::TextureView>),
        opaque_depth: &wgpu::TextureView,
        solid_buffers: &[Option<wgpu::VertexBufferLayout>],
    ) -> Self {
        let dev = &ctx.device;
        let uniform = dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some("water"),
            size: std::mem::size_of::<WaterUniform>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let compute_frame = ComputeFrame::new(ctx, camera_layout, (format, size, frame), solid_buffers);
        let storage = |label, bytes: u64, usage| {
            dev.create_buffer(&wgpu::BufferDescriptor { label: Some(label), size: bytes.max(4), usage, mapped_at_creation: false })
        };
        let pixels = size.0 as u64 * size.1 as u64;
        let written = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST;
        let read_back = written | wgpu::BufferUsages::COPY_SRC;
        let depth_keys = storage("water depth", 4 * pixels, read_back);
        let temp = storage("water depth (x smoothed)", 4 * pixels, read_back);
        let smooth = storage("water depth (smoothed)", 4 * pixels, read_back);
        let thickness_sum = storage("water thickness sums", 8 * pixels, read_back);
        let splat_params =
            storage("water splat", std::mem::size_of::<SplatParams>() as u64, wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST);
        // The resolve in place (its input slot bound to a buffer it does not touch), then
        // x and y twice, ping-ponging through temp.
        let mut steps = vec![("water_resolve_depth", &temp, &depth_keys)];
        let mut input = &depth_keys;
        for _ in 0..SMOOTHING_ITERATIONS {
            steps.extend([("water_smooth_x", input, &temp), ("water_smooth_y", &temp, &smooth)]);
            input = &smooth;
        }
        let smoothing = steps
            .into_iter()
            .map(|(entry, depth_in, depth_out)| {
                let pass = Pipeline::new(ctx, crate::passes::pipeline(entry));
                let group = pass.bind(ctx, &[camera, &uniform, depth_in, depth_out], &[1, 1, pixels, pixels]);
                (pass, group)
            })
            .collect();
        let composite = Pipeline::new(ctx, crate::passes::pipeline("water_composite"));
        let composite_into = |out: &wgpu::TextureView| {
            let buffers = [camera, &uniform, &smooth, &thickness_sum];
            let mut resources: Vec<wgpu::BindingResource> = buffers.iter().map(|b| b.as_entire_binding()).collect();
            resources.extend([
                wgpu::BindingResource::TextureView(compute_frame.scene_view()),
                wgpu::BindingResource::TextureView(out),
                compute_frame.surface_depth().as_entire_binding(),
            ]);
            composite.bind_resources(ctx, &resources, &[1, 1, pixels, 2 * pixels, 0, 0, pixels])
        };
        let (own, composed) = compute_frame.outputs();
        let (into_frame, into_composed) = (own.map(composite_into), composite_into(composed));
        Self {
            clear: Pipeline::new(ctx, crate::passes::pipeline("water_clear")),
            splat: Pipeline::new(ctx, crate::passes::pipeline("water_splat")),
            splat_big: Pipeline::new(ctx, crate::passes::pipeline("water_splat_big")),
            big: storage("water big particles", 8, wgpu::BufferUsages::STORAGE),
            splat_params,
            opaque_depth: opaque_depth.clone(),
            depth_keys,
            thickness_sum,
            composite,
            into_frame,
            into_composed,
            frame: compute_frame,
            size,
            uniform,
            smooth,
            smoothing,
        }
    }

    /// Where the renderer draws the opaque scene in this style (an RGBA8 target).
    pub(crate) fn scene_view(&self) -> &wgpu::TextureView {
        self.frame.scene_view()
    }

    /// The thickness sums (step 1: metres of water along each texel's ray, then the
    /// spray's part of them, in THICKNESS_UNITS per radius: billboard.wgsl) and their
    /// texels' size for `down` ([`thickness_down`]).
    pub(crate) fn thickness(&self, down: u32) -> (&wgpu::Buffer, (u32, u32)) {
        (&self.thickness_sum, self.thickness_size(down))
    }

    /// The eye depth `which`, one f32 per pixel row by row.
    pub(crate) fn eye_depth(&self, which: EyeDepth) -> &wgpu::Buffer {
        match which {
            EyeDepth::Spheres => &self.depth_keys,
            EyeDepth::Smoothed => &self.smooth,
        }
    }

    /// The thickness target's size for `down` ([`thickness_down`]).
    fn thickness_size(&self, down: u32) -> (u32, u32) {
        (self.size.0.div_ceil(down), self.size.1.div_ceil(down))
    }

    /// The next frame's uniforms: `uniform`, and the splat's for `n` fluid particles with
    /// the thickness `down` times coarser than the frame.
    pub(crate) fn write_uniforms(&mut self, ctx: &GpuContext, uniform: &WaterUniform, n: u32, down: u32) {
        grow_big_list(ctx, &mut self.big, n);
        ctx.queue.write_buffer(&self.uniform, 0, bytemuck::bytes_of(uniform));
        let (groups_x, _) = particle_groups(ctx, n);
        let (thickness_width, thickness_height) = self.thickness_size(down);
        let params = SplatParams { n, groups_x, width: self.size.0, height: self.size.1, thickness_width, thickness_height, _pad: [0; 2] };
        ctx.queue.write_buffer(&self.splat_params, 0, bytemuck::bytes_of(&params));
    }

    /// Everything after the opaque pass, which drew into [`Water::scene_view`] and left its
    /// depth in `depth`: the splat over `fluid` (its thickness `down` times coarser than
    /// the frame, [`thickness_down`]); the smoothing; the composite, into `frame` or into
    /// an image then drawn into it; and the translucent walls over it (`container`: its
    /// vertices, and the first translucent one and their count; drawn against `depth` and
    /// the water's surface). `camera` is the camera uniform, `camera_group` group 0 of the
    /// render passes.
    pub(crate) fn encode(
        &self,
        (ctx, encoder, timer): (&GpuContext, &mut wgpu::CommandEncoder, Option<&Timer>),
        down: u32,
        (camera, camera_group): (&wgpu::Buffer, &wgpu::BindGroup),
        (depth, frame): (&wgpu::TextureView, Frame),
        fluid: Fluid,
        container: Option<(&wgpu::Buffer, u32, u32)>,
    ) {
        let (w, h) = self.size;
        let (x, rho, n) = fluid;
        if n == 0 {
            encoder.clear_buffer(&self.depth_keys, 0, None);
            encoder.clear_buffer(&self.thickness_sum, 0, None);
        } else {
            let (tw, th) = self.thickness_size(down);
            let (pixels, texels) = (w as u64 * h as u64, 2 * tw as u64 * th as u64);
            let elements = [1, 1, n as u64, n as u64, 0, pixels, texels, n as u64 + 1];
            let resources = [
                camera.as_entire_binding(),
                self.splat_params.as_entire_binding(),
                x.as_entire_binding(),
                rho.as_entire_binding(),
                wgpu::BindingResource::TextureView(&self.opaque_depth),
                self.depth_keys.as_entire_binding(),
                self.thickness_sum.as_entire_binding(),
                self.big.as_entire_binding(),
            ];
            let mut cp = begin_compute((&mut *encoder, timer), "water splats");
            let each = |threads| particle_groups(ctx, threads);
            for (pass, (groups_x, groups_y)) in
                [(&self.clear, each(pixels.max(texels) as u32)), (&self.splat, each(n)), (&self.splat_big, (BIG_GROUPS, 1))]
            {
                let group = pass.bind_resources(ctx, &resources, &elements);
                cp.set_pipeline(&pass.pipeline);
                cp.set_bind_group(0, &group, &[]);
                cp.dispatch_workgroups(groups_x, groups_y, 1);
            }
        }
        let tiles = (w.div_ceil(WATER_TILE), h.div_ceil(WATER_TILE));
        {
            let mut cp = begin_compute((&mut *encoder, timer), "water smoothing");
            for (pass, group) in &self.smoothing {
                cp.set_pipeline(&pass.pipeline);
                cp.set_bind_group(0, group, &[]);
                cp.dispatch_workgroups(tiles.0, tiles.1, 1);
            }
        }
        // The group bound to the image ComputeFrame::output gives for this frame.
        let group = match (&self.into_frame, self.frame.composes(&frame)) {
            (Some(group), false) => group,
            _ => &self.into_composed,
        };
        {
            let mut cp = begin_compute((&mut *encoder, timer), "water composite");
            cp.set_pipeline(&self.composite.pipeline);
            cp.set_bind_group(0, group, &[]);
            cp.dispatch_workgroups(tiles.0, tiles.1, 1);
        }
        self.frame.finish((encoder, timer), (camera_group, depth), frame, container);
    }
}
