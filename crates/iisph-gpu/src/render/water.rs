//! The water style of [`crate::Renderer`]: screen-space fluid rendering on the billboards
//! (shaders/water.wgsl says what each pass computes). Its targets, pipelines and bind
//! groups; the renderer records the passes in [`Water::encode`] between its opaque pass
//! (into [`Water::scene_view`], not the frame) and its translucent one.

use super::shared::{begin, pipeline, texture, Depth};
use crate::layout::{SplatParams, WATER_TILE, WORKGROUP_SIZE};
use crate::timer::Timer;
use crate::{GpuContext, Pipeline};
use bytemuck::{Pod, Zeroable};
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

/// The Rust twin of `Water` in shaders/water.wgsl (64 bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct WaterUniform {
    pub screen: [f32; 4],
    /// The world's up direction in view space; w: a 2D scene's particle plane's eye
    /// distance (0 in 3D: the planar composite's flag).
    pub up: [f32; 4],
    pub smoothing: [f32; 4],
    pub limits: [f32; 4],
}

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

/// One offscreen target of the settings' size, drawn into and read by later passes.
fn target(dev: &wgpu::Device, label: &str, format: wgpu::TextureFormat, size: (u32, u32)) -> (wgpu::Texture, wgpu::TextureView) {
    let usage = wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_SRC;
    let texture = texture(dev, label, format, size, usage);
    let view = texture.create_view(&Default::default());
    (texture, view)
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
    scene: wgpu::TextureView,
    /// The smoothed eye depth, one f32 per pixel row by row (the splat's nearest surfaces
    /// are `depth_keys`, resolved in place; the x-smoothed a buffer the bind groups hold).
    smooth: wgpu::Buffer,
    /// The composite's group 1 (depth_in = smooth).
    from_smooth: wgpu::BindGroup,
    /// Step 3's passes (shaders/water_smooth.wgsl) with their bind groups, in order.
    smoothing: Vec<(Pipeline, wgpu::BindGroup)>,
    /// Steps 1 and 2 (shaders/water_splat.wgsl): the pass, its uniform, the opaque scene's
    /// depth copied for it (rows of `opaque_row` f32s), and the buffers it adds into (the
    /// thickness sized for a target as large as the frame: 2D draws it at full size).
    splat: Pipeline,
    splat_params: wgpu::Buffer,
    opaque: wgpu::Buffer,
    opaque_row: u32,
    depth_keys: wgpu::Buffer,
    thickness_sum: wgpu::Buffer,
    /// The frame's size, pixels.
    size: (u32, u32),
    composite: wgpu::RenderPipeline,
}

/// Where [`Water::encode`] finds the fluid: positions, densities (the spray) and count.
pub(crate) type Fluid<'a> = (&'a wgpu::Buffer, &'a wgpu::Buffer, u32);

impl Water {
    /// `camera_layout` is group 0 of the render passes and `camera` its uniform (the
    /// billboard camera), `format` the frame's, `size` its pixels.
    pub(crate) fn new(
        ctx: &GpuContext,
        module: &wgpu::ShaderModule,
        (camera_layout, camera): (&wgpu::BindGroupLayout, &wgpu::Buffer),
        format: wgpu::TextureFormat,
        size: (u32, u32),
    ) -> Self {
        let dev = &ctx.device;
        let layout = bind_group_layout(dev);
        let pipeline_layout = dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("water"),
            bind_group_layouts: &[Some(camera_layout), Some(&layout)],
            immediate_size: 0,
        });
        let uniform = dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some("water"),
            size: std::mem::size_of::<WaterUniform>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let (_, scene) = target(dev, "water scene", format, size);
        let storage = |label, bytes: u64, usage| {
            dev.create_buffer(&wgpu::BufferDescriptor { label: Some(label), size: bytes.max(4), usage, mapped_at_creation: false })
        };
        let pixels = size.0 as u64 * size.1 as u64;
        let opaque_row = super::padded_row(4 * size.0) / 4;
        let written = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST;
        let read_back = written | wgpu::BufferUsages::COPY_SRC;
        let opaque = storage("water opaque depth", 4 * opaque_row as u64 * size.1 as u64, written);
        let depth_keys = storage("water depth", 4 * pixels, read_back);
        let temp = storage("water depth (x smoothed)", 4 * pixels, read_back);
        let smooth = storage("water depth (smoothed)", 4 * pixels, read_back);
        let thickness_sum = storage("water thickness sums", 8 * pixels, read_back);
        let splat_params =
            storage("water splat", std::mem::size_of::<SplatParams>() as u64, wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST);
        let from_smooth = dev.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("water"),
            layout: &layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: uniform.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: smooth.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 2, resource: thickness_sum.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 3, resource: wgpu::BindingResource::TextureView(&scene) },
            ],
        });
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
        let list = wgpu::PrimitiveTopology::TriangleList;
        let screen = |fs, depth, format| pipeline(dev, &pipeline_layout, module, ("vs_screen", &[]), fs, list, depth, (format, None));
        Self {
            splat: Pipeline::new(ctx, crate::passes::pipeline("water_splat")),
            splat_params,
            opaque,
            opaque_row,
            depth_keys,
            thickness_sum,
            size,
            composite: screen("fs_composite", Depth::Always, format),
            uniform,
            scene,
            smooth,
            from_smooth,
            smoothing,
        }
    }

    /// Where the renderer draws the opaque scene in this style.
    pub(crate) fn scene_view(&self) -> &wgpu::TextureView {
        &self.scene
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
    pub(crate) fn write_uniforms(&self, ctx: &GpuContext, uniform: &WaterUniform, n: u32, down: u32) {
        ctx.queue.write_buffer(&self.uniform, 0, bytemuck::bytes_of(uniform));
        let blocks = n.div_ceil(WORKGROUP_SIZE).max(1);
        let groups_x = blocks.min(ctx.limits.max_compute_workgroups_per_dimension);
        let (thickness_width, thickness_height) = self.thickness_size(down);
        let params = SplatParams {
            n,
            groups_x,
            width: self.size.0,
            height: self.size.1,
            thickness_width,
            thickness_height,
            opaque_row: self.opaque_row,
            _pad: 0,
        };
        ctx.queue.write_buffer(&self.splat_params, 0, bytemuck::bytes_of(&params));
    }

    /// Steps 1 to 3 after the opaque pass (which drew into [`Water::scene_view`] and left
    /// its depth in `depth`): the opaque depth copied for the splat, the splat over `fluid`
    /// (its thickness `down` times coarser than the frame, [`thickness_down`]), the two
    /// resolves and the smoothing; then the frame: cleared to `background`, the opaque
    /// scene drawn again (`draw_opaque`), the composite over it (writing the smoothed
    /// surface's depth), and the translucent walls tested against that (`draw_glass`).
    /// `camera` is the camera uniform, `camera_group` group 0 of the render passes.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn encode(
        &self,
        (ctx, encoder, timer): (&GpuContext, &mut wgpu::CommandEncoder, Option<&Timer>),
        down: u32,
        (camera, camera_group): (&wgpu::Buffer, &wgpu::BindGroup),
        (depth, frame, background): ((&wgpu::Texture, &wgpu::TextureView), &wgpu::TextureView, wgpu::Color),
        fluid: Fluid,
        draw_opaque: impl FnOnce(&mut wgpu::RenderPass),
        draw_glass: impl FnOnce(&mut wgpu::RenderPass),
    ) {
        let (w, h) = self.size;
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: depth.0,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::DepthOnly,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &self.opaque,
                layout: wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(4 * self.opaque_row), rows_per_image: Some(h) },
            },
            wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 },
        );
        encoder.clear_buffer(&self.depth_keys, 0, None);
        encoder.clear_buffer(&self.thickness_sum, 0, None);
        let (x, rho, n) = fluid;
        if n > 0 {
            let (tw, th) = self.thickness_size(down);
            let elements = [1, 1, n as u64, n as u64, self.opaque_row as u64 * h as u64, w as u64 * h as u64, 2 * tw as u64 * th as u64];
            let group =
                self.splat.bind(ctx, &[camera, &self.splat_params, x, rho, &self.opaque, &self.depth_keys, &self.thickness_sum], &elements);
            let (timestamp_writes, count) = timer.map_or((None, None), |t| t.counted_writes("water splats"));
            let mut cp = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("water splats"), timestamp_writes });
            if let Some((set, k)) = count {
                cp.begin_pipeline_statistics_query(set, k);
            }
            let blocks = n.div_ceil(WORKGROUP_SIZE);
            let groups_x = blocks.min(ctx.limits.max_compute_workgroups_per_dimension);
            cp.set_pipeline(&self.splat.pipeline);
            cp.set_bind_group(0, &group, &[]);
            cp.dispatch_workgroups(groups_x, blocks.div_ceil(groups_x), 1);
            if count.is_some() {
                cp.end_pipeline_statistics_query();
            }
        }
        {
            let (timestamp_writes, count) = timer.map_or((None, None), |t| t.counted_writes("water smoothing"));
            let mut cp = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("water smoothing"), timestamp_writes });
            if let Some((set, k)) = count {
                cp.begin_pipeline_statistics_query(set, k);
            }
            for (pass, group) in &self.smoothing {
                cp.set_pipeline(&pass.pipeline);
                cp.set_bind_group(0, group, &[]);
                cp.dispatch_workgroups(w.div_ceil(WATER_TILE), h.div_ceil(WATER_TILE), 1);
            }
            if count.is_some() {
                cp.end_pipeline_statistics_query();
            }
        }
        let mut pass = begin(
            (&mut *encoder, timer),
            "water composite",
            frame,
            wgpu::LoadOp::Clear(background),
            Some((depth.1, wgpu::LoadOp::Clear(1.0))),
        );
        pass.set_bind_group(0, camera_group, &[]);
        draw_opaque(&mut pass);
        pass.set_bind_group(1, &self.from_smooth, &[]);
        pass.set_pipeline(&self.composite);
        pass.draw(0..3, 0..1);
        draw_glass(&mut pass);
    }
}

/// The layout of the composite's group 1: its uniform, the smoothed eye depth and the
/// thickness sums (storage buffers), and the scene behind the water (an unfilterable
/// texture), read by the fragment stage.
fn bind_group_layout(dev: &wgpu::Device) -> wgpu::BindGroupLayout {
    let texture_entry = |binding| wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::FRAGMENT,
        ty: wgpu::BindingType::Texture {
            sample_type: wgpu::TextureSampleType::Float { filterable: false },
            view_dimension: wgpu::TextureViewDimension::D2,
            multisampled: false,
        },
        count: None,
    };
    dev.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("water"),
        entries: &[
            buffer_entry(0, wgpu::BufferBindingType::Uniform),
            buffer_entry(1, wgpu::BufferBindingType::Storage { read_only: true }),
            buffer_entry(2, wgpu::BufferBindingType::Storage { read_only: true }),
            texture_entry(3),
        ],
    })
}

/// A buffer at `binding` of a fragment stage's group.
fn buffer_entry(binding: u32, ty: wgpu::BufferBindingType) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::FRAGMENT,
        ty: wgpu::BindingType::Buffer { ty, has_dynamic_offset: false, min_binding_size: None },
        count: None,
    }
}
