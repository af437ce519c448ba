//! The water style of [`crate::Renderer`]: screen-space fluid rendering on the billboards
//! (shaders/water.wgsl says what each pass computes). Its targets, pipelines and bind
//! groups; the renderer records the passes in [`Water::encode`] between its opaque pass
//! (into [`Water::scene_view`], not the frame) and its translucent one.

use super::shared::{begin, pipeline, texture, Depth};
use crate::timer::Timer;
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

const EYE_DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R32Float;
/// Blendable everywhere (R32Float blending is an optional feature): the thickness, and
/// its part from spray particles (shaders/water.wgsl, step 1).
const THICKNESS_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rg16Float;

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

/// How many times coarser than the frame the thickness splats are drawn: 2 in 3D, where the
/// thickness only tints the water (Beer-Lambert) and the splats were 81 M blended fragments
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
    thickness: (wgpu::Texture, wgpu::TextureView),
    raw: (wgpu::Texture, wgpu::TextureView),
    temp: wgpu::TextureView,
    smooth: (wgpu::Texture, wgpu::TextureView),
    /// Group 1 with depth_in = raw, temp and smooth.
    from_raw: wgpu::BindGroup,
    from_temp: wgpu::BindGroup,
    from_smooth: wgpu::BindGroup,
    thickness_pipeline: wgpu::RenderPipeline,
    /// The thickness splats' group 1: the opaque scene's depth, which they test
    /// themselves (drawn coarser than the frame, they cannot use it as their attachment).
    occlusion: wgpu::BindGroup,
    /// The frame's size, pixels.
    size: (u32, u32),
    depth_pipeline: wgpu::RenderPipeline,
    smooth_x: wgpu::RenderPipeline,
    smooth_y: wgpu::RenderPipeline,
    composite: wgpu::RenderPipeline,
}

impl Water {
    /// `camera_layout` is group 0 (the billboard camera) and `splat_layout` the pipeline
    /// layout of that group alone (the depth splats bind no texture: they draw into one);
    /// `fluid_buffers` the billboards' instance layout; `format` the frame's and
    /// `opaque_depth` the renderer's depth buffer, which the thickness splats read (at
    /// their coarser resolution they cannot use it as their own).
    pub(crate) fn new(
        dev: &wgpu::Device,
        module: &wgpu::ShaderModule,
        (camera_layout, splat_layout): (&wgpu::BindGroupLayout, &wgpu::PipelineLayout),
        fluid_buffers: &[Option<wgpu::VertexBufferLayout>],
        (format, opaque_depth): (wgpu::TextureFormat, &wgpu::TextureView),
        size: (u32, u32),
    ) -> Self {
        let layout = bind_group_layout(dev);
        let occlusion_layout = dev.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("water thickness occlusion"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 4,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Texture {
                    sample_type: wgpu::TextureSampleType::Depth,
                    view_dimension: wgpu::TextureViewDimension::D2,
                    multisampled: false,
                },
                count: None,
            }],
        });
        let occlusion = dev.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("water thickness occlusion"),
            layout: &occlusion_layout,
            entries: &[wgpu::BindGroupEntry { binding: 4, resource: wgpu::BindingResource::TextureView(opaque_depth) }],
        });
        let thickness_layout = dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("water thickness"),
            bind_group_layouts: &[Some(camera_layout), Some(&occlusion_layout)],
            immediate_size: 0,
        });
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
        let thickness = target(dev, "water thickness", THICKNESS_FORMAT, size);
        let raw = target(dev, "water depth", EYE_DEPTH_FORMAT, size);
        let (_, temp) = target(dev, "water depth (x smoothed)", EYE_DEPTH_FORMAT, size);
        let smooth = target(dev, "water depth (smoothed)", EYE_DEPTH_FORMAT, size);
        let group = |depth: &wgpu::TextureView| {
            dev.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("water"),
                layout: &layout,
                entries: &[
                    wgpu::BindGroupEntry { binding: 0, resource: uniform.as_entire_binding() },
                    wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::TextureView(depth) },
                    wgpu::BindGroupEntry { binding: 2, resource: wgpu::BindingResource::TextureView(&thickness.1) },
                    wgpu::BindGroupEntry { binding: 3, resource: wgpu::BindingResource::TextureView(&scene) },
                ],
            })
        };
        let (from_raw, from_temp, from_smooth) = (group(&raw.1), group(&temp), group(&smooth.1));
        let strip = wgpu::PrimitiveTopology::TriangleStrip;
        let list = wgpu::PrimitiveTopology::TriangleList;
        let additive = wgpu::BlendState {
            color: wgpu::BlendComponent {
                src_factor: wgpu::BlendFactor::One,
                dst_factor: wgpu::BlendFactor::One,
                operation: wgpu::BlendOperation::Add,
            },
            alpha: wgpu::BlendComponent::REPLACE,
        };
        let splat =
            |layout, vs, fs, depth, format, blend| pipeline(dev, layout, module, (vs, fluid_buffers), fs, strip, depth, (format, blend));
        let screen = |fs, depth, format| pipeline(dev, &pipeline_layout, module, ("vs_screen", &[]), fs, list, depth, (format, None));
        Self {
            thickness_pipeline: splat(&thickness_layout, "vs_thickness", "fs_thickness", Depth::None, THICKNESS_FORMAT, Some(additive)),
            depth_pipeline: splat(splat_layout, "vs_depth", "fs_depth", Depth::Write, EYE_DEPTH_FORMAT, None),
            occlusion,
            size,
            smooth_x: screen("fs_smooth_x", Depth::None, EYE_DEPTH_FORMAT),
            smooth_y: screen("fs_smooth_y", Depth::None, EYE_DEPTH_FORMAT),
            composite: screen("fs_composite", Depth::Always, format),
            uniform,
            scene,
            thickness,
            raw,
            temp,
            smooth,
            from_raw,
            from_temp,
            from_smooth,
        }
    }

    /// Where the renderer draws the opaque scene in this style.
    pub(crate) fn scene_view(&self) -> &wgpu::TextureView {
        &self.scene
    }

    /// The thickness target (step 1: metres of water along each pixel's ray, then the
    /// spray's part of them), Rg16Float.
    pub(crate) fn thickness(&self) -> &wgpu::Texture {
        &self.thickness.0
    }

    pub(crate) fn eye_depth(&self, which: EyeDepth) -> &wgpu::Texture {
        match which {
            EyeDepth::Spheres => &self.raw.0,
            EyeDepth::Smoothed => &self.smooth.0,
        }
    }

    pub(crate) fn write_uniform(&self, queue: &wgpu::Queue, uniform: &WaterUniform) {
        queue.write_buffer(&self.uniform, 0, bytemuck::bytes_of(uniform));
    }

    /// Steps 1 to 3 after the opaque pass (which drew into [`Water::scene_view`] and left
    /// its depth in `depth`), the thickness `down` times coarser than the frame
    /// ([`thickness_down`]), then the frame: cleared to `background`, the opaque scene
    /// drawn again (`draw_opaque`), the composite over it (writing the smoothed surface's
    /// depth), and the translucent walls tested against that (`draw_glass`).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn encode(
        &self,
        (encoder, timer): (&mut wgpu::CommandEncoder, Option<&Timer>),
        down: u32,
        camera: &wgpu::BindGroup,
        (depth, frame, background): (&wgpu::TextureView, &wgpu::TextureView, wgpu::Color),
        draw_fluid: impl Fn(&mut wgpu::RenderPass, &wgpu::RenderPipeline),
        draw_opaque: impl FnOnce(&mut wgpu::RenderPass),
        draw_glass: impl FnOnce(&mut wgpu::RenderPass),
    ) {
        let clear_zero = wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT);
        {
            // Into the target's top-left 1 / down of each side (the composite reads it there).
            let mut pass = begin((&mut *encoder, timer), "water thickness", &self.thickness.1, clear_zero, None);
            let (w, h) = (self.size.0 as f32 / down as f32, self.size.1 as f32 / down as f32);
            pass.set_viewport(0.0, 0.0, w, h, 0.0, 1.0);
            pass.set_bind_group(0, camera, &[]);
            pass.set_bind_group(1, &self.occlusion, &[]);
            draw_fluid(&mut pass, &self.thickness_pipeline);
        }
        {
            let mut pass = begin((&mut *encoder, timer), "water depth", &self.raw.1, clear_zero, Some((depth, wgpu::LoadOp::Load)));
            pass.set_bind_group(0, camera, &[]);
            draw_fluid(&mut pass, &self.depth_pipeline);
        }
        let mut input = &self.from_raw;
        for _ in 0..SMOOTHING_ITERATIONS {
            for (pipeline, output, next) in
                [(&self.smooth_x, &self.temp, &self.from_temp), (&self.smooth_y, &self.smooth.1, &self.from_smooth)]
            {
                let mut pass = begin((&mut *encoder, timer), "water smoothing", output, clear_zero, None);
                pass.set_bind_group(0, camera, &[]);
                pass.set_bind_group(1, input, &[]);
                pass.set_pipeline(pipeline);
                pass.draw(0..3, 0..1);
                input = next;
            }
        }
        let mut pass = begin(
            (&mut *encoder, timer),
            "water composite",
            frame,
            wgpu::LoadOp::Clear(background),
            Some((depth, wgpu::LoadOp::Clear(1.0))),
        );
        pass.set_bind_group(0, camera, &[]);
        draw_opaque(&mut pass);
        pass.set_bind_group(1, &self.from_smooth, &[]);
        pass.set_pipeline(&self.composite);
        pass.draw(0..3, 0..1);
        draw_glass(&mut pass);
    }
}

/// The layout of the water's group 1: its uniform, then the eye depth, the thickness and
/// the scene behind the water, as unfilterable textures read by the fragment stages.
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
            wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Buffer { ty: wgpu::BufferBindingType::Uniform, has_dynamic_offset: false, min_binding_size: None },
                count: None,
            },
            texture_entry(1),
            texture_entry(2),
            texture_entry(3),
        ],
    })
}
