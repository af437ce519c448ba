//! Offscreen rendering of the particles: shaded spheres (shaders/spheres.wgsl,
//! render/spheres.rs) or screen-space water (shaders/water.wgsl, render/water.rs).
//!
//! A frame is an opaque pass (the container and, when asked, the boundary particles, drawn
//! as billboards by shaders/billboard.wgsl into an RGBA8 target with a 32-bit depth buffer),
//! then the style's compute passes, which read the fluid from the GPU solver's own position,
//! velocity and pressure (or density) buffers in place (no copy, no CPU round trip; the CPU
//! backends upload their arrays first) and write the frame, then the translucent walls
//! (render/frame.rs). [`Renderer::read_image`] copies the frame back for a PNG. The fluid
//! is not drawn by the rasteriser: on a GH100 chip (H100, H200), whose graphics-capable
//! units are few, the instanced draws took 5.8 ms (spheres) and 17 ms (water) at 1M
//! particles and 1920 x 1080, the compute passes 0.9 and 1.4 ms (BENCHMARKS.md).

mod frame;
mod shared;
mod spheres;
pub(crate) mod water;

use crate::timer::Timer;
use crate::{Error, GpuContext, GpuSimulation};
use bytemuck::{Pod, Zeroable};
use frame::Frame;
use glam::{Mat4, Vec3};
use iisph_core::scene::Pose;
use iisph_core::Scene;
use shared::{begin, pipeline, texture, Depth, COLOR_FORMAT, DEPTH_FORMAT};
use spheres::Spheres;
use std::time::Instant;
use water::{EyeDepth, Water, WaterUniform};

/// What the fluid's colour shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ColorBy {
    /// |v|, from 0 to sqrt(2 g H) of the domain height H.
    #[default]
    Speed,
    /// p, from 0 to rho0 g H.
    Pressure,
    /// The density error `100 (rho / rho0 - 1)`, percent, from 0 to 1 %
    /// (`iisph_core::derived::density_error`).
    DensityError,
    /// |curl v|, 1/s, from 0 to 10 sqrt(2 g / H) (`iisph_core::derived::vorticity`).
    Vorticity,
}

impl ColorBy {
    /// Whether the colour is a field derived on the CPU from the state
    /// (`iisph_core::derived`), handed to the renderer in the pressure's place
    /// ([`Particles::Cpu`]'s `p`).
    pub fn derived(self) -> bool {
        matches!(self, Self::DensityError | Self::Vorticity)
    }

    /// Its name and unit, for a colour bar's label.
    pub fn label(self) -> (&'static str, &'static str) {
        match self {
            Self::Speed => ("speed", "m/s"),
            Self::Pressure => ("pressure", "Pa"),
            Self::DensityError => ("density error", "%"),
            Self::Vorticity => ("vorticity", "1/s"),
        }
    }
}

impl std::str::FromStr for ColorBy {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "speed" => Ok(Self::Speed),
            "pressure" => Ok(Self::Pressure),
            "density-error" => Ok(Self::DensityError),
            "vorticity" => Ok(Self::Vorticity),
            _ => Err(format!("unknown colouring `{s}` (expected speed, pressure, density-error or vorticity)")),
        }
    }
}

/// The colour ramp of shaders/billboard.wgsl's `ramp` (blue, cyan, yellow, red over
/// [0, 1]), for a colour bar drawn beside the frame.
pub fn ramp(t: f32) -> [f32; 3] {
    let s = t.clamp(0.0, 1.0);
    let stops = [[0.10, 0.25, 0.85], [0.15, 0.80, 0.95], [0.98, 0.90, 0.20], [0.90, 0.15, 0.10]];
    let k = ((3.0 * s) as usize).min(2);
    let f = 3.0 * s - k as f32;
    std::array::from_fn(|c| stops[k][c] + (stops[k + 1][c] - stops[k][c]) * f)
}

/// How the fluid is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Style {
    /// Shaded sphere impostors coloured by speed or pressure (the thesis's picture, and
    /// the debugging view).
    #[default]
    Spheres,
    /// A smoothed free surface with refraction-like tint by thickness, Fresnel reflection
    /// of a sky and a highlight (the colouring does not apply).
    Water,
}

impl std::str::FromStr for Style {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "spheres" => Ok(Self::Spheres),
            "water" => Ok(Self::Water),
            _ => Err(format!("unknown style `{s}` (expected spheres or water)")),
        }
    }
}

/// Image size and what is drawn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderSettings {
    pub width: u32,
    pub height: u32,
    pub style: Style,
    pub color_by: ColorBy,
    /// Colour range in the field's unit ([`ColorBy::label`]); None: from the scene (see
    /// [`ColorBy`]).
    pub range: Option<(f32, f32)>,
    /// Draw the boundary particles too (grey); they are hidden by default.
    pub show_boundary: bool,
    /// Draw the container: the floor and obstacles solid, the walls of a 3D scene
    /// translucent (those of a 2D scene solid). On by default.
    pub show_container: bool,
    /// The colour format drawn into (a window's surface format for the viewer).
    pub format: wgpu::TextureFormat,
}

impl Default for RenderSettings {
    fn default() -> Self {
        Self {
            width: 960,
            height: 540,
            style: Style::Spheres,
            color_by: ColorBy::Speed,
            range: None,
            show_boundary: false,
            show_container: true,
            format: COLOR_FORMAT,
        }
    }
}

pub use crate::layout::CameraUniform;

/// Where the particles to draw are.
pub enum Particles<'a> {
    /// The GPU solver's buffers, drawn in place.
    Gpu(&'a GpuSimulation),
    /// CPU arrays (any order): fluid positions, velocities, the field drawn in the
    /// pressure's slot, and the boundary. That field is the pressure, or a derived colour
    /// ([`ColorBy::derived`]) in the spheres style, and the density in the water style
    /// (its spray), as the GPU solver's buffers give them in place.
    Cpu { x: &'a [Vec3], v: &'a [Vec3], p: &'a [f32], boundary: &'a [Vec3] },
}

pub use crate::layout::BACKGROUND;

/// A vertex of the container's triangles (`vs_solid` in shaders/billboard.wgsl).
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
struct SolidVertex {
    pos: [f32; 3],
    normal: [f32; 3],
    color: [f32; 4],
}

/// The colour of the floor and obstacles, and of the walls (alpha: their opacity in 3D).
const SOLID_COLOR: [f32; 4] = [0.62, 0.60, 0.56, 1.0];
const WALL_COLOR: [f32; 4] = [0.70, 0.78, 0.86, 0.22];
/// A drain's box: translucent, darker than the walls.
const DRAIN_COLOR: [f32; 4] = [0.30, 0.34, 0.40, 0.35];

/// The 12 triangles of the box `[lo, hi]`, outward.
fn box_triangles(lo: Vec3, hi: Vec3, color: [f32; 4], out: &mut Vec<SolidVertex>) {
    for axis in 0..3 {
        for side in [0, 1] {
            let mut n = Vec3::ZERO;
            n[axis] = if side == 1 { 1.0 } else { -1.0 };
            let (u, w) = ((axis + 1) % 3, (axis + 2) % 3);
            let corner = |a: bool, b: bool| {
                let mut p = lo;
                p[axis] = if side == 1 { hi[axis] } else { lo[axis] };
                p[u] = if a { hi[u] } else { lo[u] };
                p[w] = if b { hi[w] } else { lo[w] };
                SolidVertex { pos: p.to_array(), normal: n.to_array(), color }
            };
            let quad = [corner(false, false), corner(true, false), corner(true, true), corner(false, true)];
            out.extend([quad[0], quad[1], quad[2], quad[0], quad[2], quad[3]]);
        }
    }
}

/// The container of `scene` as triangles: the solid ones (floor, obstacles, and the walls
/// of a 2D scene), then the translucent ones (the walls of a 3D scene); with their counts.
/// A moving obstacle is drawn where its path puts it at time `t`, a body at its pose in
/// `bodies` (obstacle index, pose).
fn container_triangles(scene: &Scene, t: f64, bodies: &[(usize, Pose)]) -> (Vec<SolidVertex>, u32, u32) {
    let (walls, _) = scene.solid_boxes();
    let (mut solid, mut glass) = (Vec::new(), Vec::new());
    for (k, (lo, hi)) in walls.into_iter().enumerate() {
        // The floor (the first box) and every wall of a 2D scene are solid.
        if k == 0 || scene.is_planar() {
            box_triangles(lo, hi, SOLID_COLOR, &mut solid);
        } else {
            box_triangles(lo, hi, WALL_COLOR, &mut glass);
        }
    }
    for (k, o) in scene.obstacles.iter().enumerate() {
        let shape = scene.solid(o);
        let first = solid.len();
        if o.shape.is_box() {
            box_triangles(shape.lo, shape.hi, SOLID_COLOR, &mut solid);
        } else {
            let vertex = |(p, n): (Vec3, Vec3)| SolidVertex { pos: p.to_array(), normal: n.to_array(), color: SOLID_COLOR };
            solid.extend(shape.triangles().into_iter().map(vertex));
        }
        let pose = scene.path_of(k).map(|p| p.pose(t)).or_else(|| bodies.iter().find(|b| b.0 == k).map(|b| b.1));
        if let Some(pose) = pose {
            for v in &mut solid[first..] {
                v.pos = pose.apply(Vec3::from(v.pos)).to_array();
                v.normal = (pose.rotation * Vec3::from(v.normal)).to_array();
            }
        }
    }
    flow_triangles(scene, &mut solid, &mut glass);
    let (n_solid, n_glass) = (solid.len() as u32, glass.len() as u32);
    solid.extend(glass);
    (solid, n_solid, n_glass)
}

/// The drains, translucent (`glass`), and each emitter's nozzle, a solid plate three spacings
/// thick just behind its layer, turned with its direction (`solid`). In 2D both are one
/// spacing deep around the particles' plane.
fn flow_triangles(scene: &Scene, solid: &mut Vec<SolidVertex>, glass: &mut Vec<SolidVertex>) {
    let s = scene.simulation.spacing;
    for (lo, hi) in scene.drain_boxes() {
        let (lo, hi) = if scene.is_planar() { (lo.with_z(-0.5 * s), hi.with_z(0.5 * s)) } else { (lo, hi) };
        box_triangles(lo, hi, DRAIN_COLOR, glass);
    }
    for k in 0..scene.emitters.len() {
        let e = scene.emitter(k);
        let d = e.velocity.normalize();
        let across = scene.emitter_axes(d).0;
        // Columns across, along, and their cross product: a proper rotation.
        let turn = glam::Mat3::from_cols(across, d, across.cross(d));
        let (lo, hi) = e.points.iter().fold((Vec3::MAX, Vec3::MIN), |(lo, hi), &q| {
            let l = turn.transpose() * q;
            (lo.min(l), hi.max(l))
        });
        let plate = (Vec3::new(lo.x - 0.5 * s, -3.5 * s, lo.z - 0.5 * s), Vec3::new(hi.x + 0.5 * s, -0.5 * s, hi.z + 0.5 * s));
        let first = solid.len();
        box_triangles(plate.0, plate.1, SOLID_COLOR, solid);
        for v in &mut solid[first..] {
            v.pos = (e.centre + turn * Vec3::from(v.pos)).to_array();
            v.normal = (turn * Vec3::from(v.normal)).to_array();
        }
    }
}

/// Uploaded CPU arrays, grown as needed.
struct Uploads {
    x: wgpu::Buffer,
    v: wgpu::Buffer,
    p: wgpu::Buffer,
    capacity: usize,
}

/// An offscreen billboard renderer on one device.
pub struct Renderer {
    settings: RenderSettings,
    /// The opaque scene's pipelines: the boundary particles and the container's opaque
    /// triangles (the translucent ones are drawn by the style's frame, render/frame.rs).
    boundary: wgpu::RenderPipeline,
    solid: wgpu::RenderPipeline,
    /// The container's vertices (built from the scene at the first render) and how many of
    /// them are solid, then translucent.
    container: Option<(wgpu::Buffer, u32, u32)>,
    camera: wgpu::Buffer,
    group: wgpu::BindGroup,
    color: wgpu::Texture,
    depth_view: wgpu::TextureView,
    color_view: wgpu::TextureView,
    uploads: Option<Uploads>,
    cpu_boundary: Option<(wgpu::Buffer, u32)>,
    /// The style's passes: the water's, or the spheres' (one of the two).
    water: Option<Water>,
    spheres: Option<Spheres>,
    /// Eye and target replacing the scene camera's (the viewer's orbit camera).
    camera_override: Option<(Vec3, Vec3)>,
    /// The simulated time of the next frame, s, where the moving obstacles are drawn
    /// ([`Renderer::set_time`]), and the rigid bodies' poses ([`Renderer::set_bodies`]).
    time: f64,
    bodies: Vec<(usize, Pose)>,
    /// Timestamps around each pass, once [`Renderer::profile`] asked for them, and the
    /// last frame's GPU ms per pass.
    timer: Option<Timer>,
    pass_ms: Vec<(&'static str, f64, u64)>,
    /// The last frame's [`water::thickness_down`] and particle radius (m).
    thickness_down: u32,
    radius: f32,
}

/// A texture row of `bytes`, padded to the copy alignment.
fn padded_row(bytes: u32) -> u32 {
    bytes.div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT
}

/// The scene camera's view and projection for an image of `aspect` = width / height
/// (right-handed, depth 0..1 as wgpu uses).
pub fn view_projection(scene: &Scene, aspect: f32) -> (Mat4, Mat4) {
    let (eye, target) = scene.camera_eye_target();
    look(scene, eye, target, aspect)
}

/// View and projection from `eye` towards `target`, with the scene's up and field of view.
fn look(scene: &Scene, eye: Vec3, target: Vec3, aspect: f32) -> (Mat4, Mat4) {
    let view = Mat4::look_at_rh(eye, target, Vec3::from(scene.camera.up));
    let reach = (target - eye).length() + 4.0 * scene.domain_height().max(1.0);
    let proj = Mat4::perspective_rh(scene.camera.fov_deg.to_radians(), aspect, 1e-3 * reach, 4.0 * reach);
    (view, proj)
}

impl Renderer {
    /// A renderer of `settings.width` x `settings.height` images on `ctx`'s device.
    pub fn new(ctx: &GpuContext, settings: RenderSettings) -> Result<Self, Error> {
        let max = ctx.limits.max_texture_dimension_2d;
        if settings.width == 0 || settings.height == 0 || settings.width > max || settings.height > max {
            return Err(Error::ResourceLimit(format!(
                "image size {}x{} is outside what the adapter can render (1 to {max} pixels a side)",
                settings.width, settings.height
            )));
        }
        let dev = &ctx.device;
        let module = crate::wgsl::pass_module(ctx, "billboard.wgsl");
        let layout = camera_layout(dev);
        let pipeline_layout = dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("billboard"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let vec4 = |location| wgpu::VertexAttribute { format: wgpu::VertexFormat::Float32x4, offset: 0, shader_location: location };
        let instance = |stride, attributes| {
            Some(wgpu::VertexBufferLayout { array_stride: stride, step_mode: wgpu::VertexStepMode::Instance, attributes })
        };
        // x is vec4 (w: the flying/lost mark; crates/iisph-gpu/src/buffers.rs).
        let a0 = [vec4(0)];
        let boundary_buffers = [instance(16, &a0[..])];
        // Both styles draw the opaque scene into an RGBA8 target of their own.
        let draw_opaque = |vs, buffers, fs, topology| {
            pipeline(dev, &pipeline_layout, &module, (vs, buffers), fs, topology, Depth::Write, (COLOR_FORMAT, None))
        };
        let strip = wgpu::PrimitiveTopology::TriangleStrip;
        let boundary = draw_opaque("vs_boundary", &boundary_buffers, "fs_sphere", strip);
        let solid_attributes = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32x4];
        let solid_buffers =
            [Some(wgpu::VertexBufferLayout { array_stride: 40, step_mode: wgpu::VertexStepMode::Vertex, attributes: &solid_attributes })];
        let list = wgpu::PrimitiveTopology::TriangleList;
        let solid = draw_opaque("vs_solid", &solid_buffers, "fs_solid", list);
        let camera = dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some("camera"),
            size: std::mem::size_of::<CameraUniform>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let group = dev.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("billboard"),
            layout: &layout,
            entries: &[wgpu::BindGroupEntry { binding: 0, resource: camera.as_entire_binding() }],
        });
        let size = (settings.width, settings.height);
        // The styles' last compute pass writes an RGBA8 frame itself.
        let writes = settings.format == COLOR_FORMAT;
        let storage = if writes { wgpu::TextureUsages::STORAGE_BINDING } else { wgpu::TextureUsages::empty() };
        let color =
            texture(dev, "frame", settings.format, size, wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC | storage);
        let color_view = color.create_view(&Default::default());
        // Also read by the styles' splats (their occlusion by the opaque scene).
        let depth =
            texture(dev, "depth", DEPTH_FORMAT, size, wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING);
        let depth_view = depth.create_view(&Default::default());
        let frame = (settings.format, size, writes.then_some(&color_view));
        let water = (settings.style == Style::Water).then(|| Water::new(ctx, (&layout, &camera), frame, &depth_view, &solid_buffers));
        let spheres = (settings.style == Style::Spheres).then(|| Spheres::new(ctx, &layout, frame, &depth_view, &solid_buffers));
        Ok(Self {
            settings,
            boundary,
            solid,
            container: None,
            camera,
            group,
            color_view,
            depth_view,
            color,
            uploads: None,
            cpu_boundary: None,
            water,
            spheres,
            camera_override: None,
            time: 0.0,
            bodies: Vec::new(),
            timer: None,
            pass_ms: Vec::new(),
            thickness_down: 1,
            radius: 0.0,
        })
    }

    /// Times every later frame's passes on the GPU (where the adapter has timestamp
    /// queries; false where it has none). Each frame then also waits for the timestamps'
    /// readback, so profiled frames' wall times are not the renderer's.
    pub fn profile(&mut self, ctx: &GpuContext) -> bool {
        self.timer = Timer::new(ctx);
        self.timer.is_some()
    }

    /// The last profiled frame's GPU time per pass, ms, and its fragment-shader
    /// invocations (0 where the device does not count them), in drawing order (the
    /// water's smoothing passes summed into one entry); empty unless [`Renderer::profile`].
    pub fn pass_ms(&self) -> &[(&'static str, f64, u64)] {
        &self.pass_ms
    }

    /// The last profiled frame's GPU time from its first pass's start to its last pass's
    /// end, ms (the passes, and the copies and waits between them); None unless
    /// [`Renderer::profile`].
    pub fn frame_span_ms(&self) -> Option<f64> {
        self.timer.as_ref().and_then(Timer::span_ms)
    }

    /// Draws the next frames' moving obstacles where their paths put them at `t` (s).
    pub fn set_time(&mut self, t: f64) {
        self.time = t;
    }

    /// Draws the next frames' rigid bodies at these poses (obstacle index, pose).
    pub fn set_bodies(&mut self, poses: Vec<(usize, Pose)>) {
        self.bodies = poses;
    }

    pub fn settings(&self) -> &RenderSettings {
        &self.settings
    }

    /// Looks from `eye` at `target` instead of the scene camera (None: the scene's).
    pub fn set_camera(&mut self, camera: Option<(Vec3, Vec3)>) {
        self.camera_override = camera;
    }

    /// The view and projection of this renderer's camera.
    fn view_proj(&self, scene: &Scene) -> (Mat4, Mat4) {
        let aspect = self.settings.width as f32 / self.settings.height as f32;
        match self.camera_override {
            Some((eye, target)) => look(scene, eye, target, aspect),
            None => view_projection(scene, aspect),
        }
    }

    /// The colour range: the settings' own, else the scene's default for the field
    /// ([`ColorBy`], H the domain height).
    pub fn color_range(&self, scene: &Scene) -> (f32, f32) {
        let g = Vec3::from(scene.simulation.gravity).length();
        let depth = scene.domain_height();
        self.settings.range.unwrap_or(match self.settings.color_by {
            ColorBy::Speed => (0.0, (2.0 * g * depth).sqrt().max(1e-3)),
            ColorBy::Pressure => (0.0, (scene.simulation.rest_density * g * depth).max(1e-3)),
            ColorBy::DensityError => (0.0, 1.0),
            ColorBy::Vorticity => (0.0, 10.0 * (2.0 * g / depth.max(1e-6)).sqrt().max(1e-3)),
        })
    }

    /// Whether the field in the pressure's slot is the density (the water style's spray,
    /// [`Particles::Cpu`]): the GPU solver's buffer drawn in place, or what a CPU solver
    /// must hand over.
    pub fn draws_densities(&self) -> bool {
        self.water.is_some()
    }

    /// The uniform for `scene`'s camera and colouring.
    pub fn camera_uniform(&self, scene: &Scene) -> CameraUniform {
        let s = &self.settings;
        let (view, proj) = self.view_proj(scene);
        let (lo, hi) = self.color_range(scene);
        let light = Vec3::new(0.35, 0.6, 0.72).normalize();
        CameraUniform {
            view: view.to_cols_array_2d(),
            proj: proj.to_cols_array_2d(),
            light: [light.x, light.y, light.z, 0.0],
            radius: 0.5 * scene.simulation.spacing,
            // The third vertex attribute: the pressure, or the derived field in its place.
            color_by: (s.color_by == ColorBy::Pressure || s.color_by.derived()) as u32,
            lo,
            hi,
            hide_below: scene.grid_geometry().map(|g| g.origin.y).unwrap_or(f32::NEG_INFINITY),
            depth_splat: if scene.is_planar() { 1.5 } else { 1.25 },
            rest_density: scene.simulation.rest_density,
            thickness_down: water::thickness_down(scene) as f32,
        }
    }

    /// Draws one frame and waits until the GPU has finished it. Returns the render time
    /// in ms (for CPU particles, this includes their upload).
    pub fn render(&mut self, ctx: &GpuContext, scene: &Scene, particles: Particles) -> Result<f64, Error> {
        self.render_into(ctx, scene, particles, None)
    }

    /// As [`Renderer::render`], into `target` (a view of the settings' size and format,
    /// such as a window's surface texture) instead of the offscreen frame.
    pub fn render_into(
        &mut self,
        ctx: &GpuContext,
        scene: &Scene,
        particles: Particles,
        target: Option<&wgpu::TextureView>,
    ) -> Result<f64, Error> {
        let start = Instant::now();
        self.prepare(ctx, scene, &particles)?;
        let container = self.container.as_ref().filter(|_| self.settings.show_container);
        let (fluid, boundary) = match particles {
            Particles::Gpu(sim) => {
                let b = sim.render_buffers();
                let field = if self.draws_densities() { b.rho } else { b.p };
                ((b.x, b.v, field, b.n), Some((b.boundary, b.n_boundary)))
            }
            Particles::Cpu { x, .. } => {
                let u = self.uploads.as_ref().expect("uploaded");
                ((&u.x, &u.v, &u.p, x.len() as u32), self.cpu_boundary.as_ref().map(|(b, n)| (b, *n)))
            }
        };
        let draw_opaque = |pass: &mut wgpu::RenderPass| {
            if let Some((buffer, n_solid, _)) = container.filter(|c| c.1 > 0) {
                pass.set_pipeline(&self.solid);
                pass.set_vertex_buffer(0, buffer.slice(..));
                pass.draw(0..*n_solid, 0..1);
            }
            if let (true, Some((b, nb))) = (self.settings.show_boundary, boundary) {
                if nb > 0 {
                    pass.set_pipeline(&self.boundary);
                    pass.set_vertex_buffer(0, b.slice(..16 * nb as u64));
                    pass.draw(0..3, 0..nb);
                }
            }
        };
        let view = target.unwrap_or(&self.color_view);
        let frame = if target.is_some() { Frame::View(view) } else { Frame::Own(view) };
        // The opaque scene's target is cleared with alpha 0, which marks "nothing" (the
        // frame's clear colour lies behind).
        let [r, g, b, _] = BACKGROUND.map(|c| c as f64 / 255.0);
        let clear = wgpu::Color { r, g, b, a: 0.0 };
        let scene_view = match (&self.water, &self.spheres) {
            (Some(w), _) => w.scene_view(),
            (_, Some(s)) => s.scene_view(),
            (None, None) => unreachable!("a renderer has one style"),
        };
        let mut encoder = ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("render") });
        {
            let target = (scene_view, wgpu::LoadOp::Clear(clear));
            let mut pass = begin(
                (&mut encoder, self.timer.as_ref()),
                "opaque",
                target.0,
                target.1,
                Some((&self.depth_view, wgpu::LoadOp::Clear(1.0))),
            );
            pass.set_bind_group(0, &self.group, &[]);
            draw_opaque(&mut pass);
        }
        let container = container.map(|(b, n_solid, n_glass)| (b, *n_solid, *n_glass));
        let passes = (ctx, &mut encoder, self.timer.as_ref());
        let camera = (&self.camera, &self.group);
        if let Some(water) = &self.water {
            water.encode(passes, self.thickness_down, camera, (&self.depth_view, frame), (fluid.0, fluid.2, fluid.3), container);
        } else if let Some(spheres) = &self.spheres {
            spheres.encode(passes, camera, (&self.depth_view, frame), fluid, container);
        }
        if let Some(timer) = &self.timer {
            timer.resolve(&mut encoder);
        }
        ctx.queue.submit([encoder.finish()]);
        ctx.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| Error::Readback(e.to_string()))?;
        let ms = start.elapsed().as_secs_f64() * 1e3;
        if let Some(timer) = &self.timer {
            self.pass_ms = timer.read_counted(ctx, true)?;
        }
        Ok(ms)
    }

    /// Everything a frame needs before it is drawn: the camera, a CPU solver's particles
    /// uploaded (their lengths checked), the container's triangles (built once) and the
    /// water's uniform.
    fn prepare(&mut self, ctx: &GpuContext, scene: &Scene, particles: &Particles) -> Result<(), Error> {
        ctx.queue.write_buffer(&self.camera, 0, bytemuck::bytes_of(&self.camera_uniform(scene)));
        self.thickness_down = water::thickness_down(scene);
        self.radius = 0.5 * scene.simulation.spacing;
        if let Particles::Cpu { x, v, p, boundary } = *particles {
            if x.len() != v.len() || x.len() != p.len() {
                return Err(Error::Input(iisph_core::Error::Scene(format!(
                    "render: {} positions, {} velocities and {} pressures differ in length",
                    x.len(),
                    v.len(),
                    p.len()
                ))));
            }
            let drains = iisph_core::scene::Flow::of_drains(scene);
            self.upload(ctx, x, v, p, boundary, scene.has_moving_parts(), &drains);
        }
        // A container with moving obstacles is built again for every frame.
        if self.settings.show_container && (self.container.is_none() || scene.has_moving_parts()) {
            use wgpu::util::DeviceExt;
            let (vertices, n_solid, n_glass) = container_triangles(scene, self.time, &self.bodies);
            let buffer = ctx.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("container"),
                contents: bytemuck::cast_slice(&vertices),
                usage: wgpu::BufferUsages::VERTEX,
            });
            self.container = Some((buffer, n_solid, n_glass));
        }
        let (view, proj) = self.view_proj(scene);
        if let Some(water) = &mut self.water {
            let uniform = WaterUniform::new(scene, view, proj, self.settings.width, self.settings.height);
            water.write_uniforms(ctx, &uniform, fluid_count(particles), self.thickness_down);
        }
        if let Some(spheres) = &mut self.spheres {
            spheres.write_uniform(ctx, fluid_count(particles));
        }
        Ok(())
    }

    /// Uploads a CPU solver's arrays; the boundary once, or every frame where it moves
    /// (`moving`).
    /// The fluid in a drain is marked removed (w = 2, as the GPU solver's `reorder` marks
    /// it), so the shaders hide it.
    #[allow(clippy::too_many_arguments)]
    fn upload(
        &mut self,
        ctx: &GpuContext,
        x: &[Vec3],
        v: &[Vec3],
        p: &[f32],
        boundary: &[Vec3],
        moving: bool,
        drains: &iisph_core::scene::Flow,
    ) {
        let n = x.len().max(1);
        if self.uploads.as_ref().is_none_or(|u| u.capacity < n) {
            let buffer = |label, bytes| {
                ctx.device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some(label),
                    size: bytes,
                    // STORAGE: the water style's splat reads them.
                    usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                })
            };
            let n64 = n as u64;
            self.uploads = Some(Uploads {
                x: buffer("x upload", 16 * n64),
                v: buffer("v upload", 12 * n64),
                p: buffer("p upload", 4 * n64),
                capacity: n,
            });
        }
        let u = self.uploads.as_ref().expect("just made");
        let vec4 = |a: &[Vec3]| a.iter().map(|q| [q.x, q.y, q.z, 0.0]).collect::<Vec<[f32; 4]>>();
        let marked: Vec<[f32; 4]> = x.iter().map(|q| [q.x, q.y, q.z, if drains.drains(*q) { 2.0 } else { 0.0 }]).collect();
        ctx.queue.write_buffer(&u.x, 0, bytemuck::cast_slice(&marked));
        ctx.queue.write_buffer(&u.v, 0, bytemuck::cast_slice(&crate::sim::packed(v)));
        ctx.queue.write_buffer(&u.p, 0, bytemuck::cast_slice(p));
        if self.settings.show_boundary && (self.cpu_boundary.is_none() || moving) && !boundary.is_empty() {
            use wgpu::util::DeviceExt;
            let b = ctx.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("boundary upload"),
                contents: bytemuck::cast_slice(&vec4(boundary)),
                usage: wgpu::BufferUsages::VERTEX,
            });
            self.cpu_boundary = Some((b, boundary.len() as u32));
        }
    }

    /// The last offscreen frame, copied back from the GPU (RGBA8 settings only).
    pub fn read_image(&self, ctx: &GpuContext) -> Result<image::RgbaImage, Error> {
        let (w, h) = (self.settings.width, self.settings.height);
        let pixels = read_texture(ctx, &self.color, (w, h), 4)?;
        Ok(image::RgbaImage::from_raw(w, h, pixels).expect("w x h RGBA pixels"))
    }

    /// The water style's eye depth (m from the eye, 0 where no fluid) of the last frame,
    /// row by row from the top; None in the spheres style.
    pub fn read_eye_depth(&self, ctx: &GpuContext, which: EyeDepth) -> Result<Option<Vec<f32>>, Error> {
        let Some(water) = &self.water else { return Ok(None) };
        let bytes = ctx.read_buffer(water.eye_depth(which), 4 * self.settings.width as u64 * self.settings.height as u64)?;
        Ok(Some(bytemuck::pod_collect_to_vec(&bytes)))
    }

    /// The water style's thickness of the last frame (step 1 of shaders/water.wgsl) row by
    /// row, each pixel's [metres of water along its ray (what the absorption acts over),
    /// the part of them from spray particles]: in 3D, where the thickness is splatted twice
    /// as coarse ([`water::thickness_down`]), the texel nearest the pixel (the composite
    /// interpolates between four); None in the spheres style.
    pub fn read_thickness(&self, ctx: &GpuContext) -> Result<Option<Vec<[f32; 2]>>, Error> {
        let Some(water) = &self.water else { return Ok(None) };
        let (w, h) = (self.settings.width as usize, self.settings.height as usize);
        let down = self.thickness_down as usize;
        let (buffer, (tw, th)) = water.thickness(self.thickness_down);
        let bytes = ctx.read_buffer(buffer, 8 * tw as u64 * th as u64)?;
        let sums: &[u32] = bytemuck::cast_slice(&bytes);
        let metres = self.radius / crate::layout::THICKNESS_UNITS;
        let texel = |k: usize| [sums[2 * k] as f32 * metres, sums[2 * k + 1] as f32 * metres];
        Ok(Some((0..w * h).map(|k| texel((k / w / down) * tw as usize + (k % w) / down)).collect()))
    }
}

/// How many fluid particles `particles` draws.
fn fluid_count(particles: &Particles) -> u32 {
    match particles {
        Particles::Gpu(sim) => sim.render_buffers().n,
        Particles::Cpu { x, .. } => x.len() as u32,
    }
}

/// The layout of group 0 of every render pipeline: the camera uniform, read by the vertex
/// and fragment stages.
fn camera_layout(dev: &wgpu::Device) -> wgpu::BindGroupLayout {
    dev.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("billboard"),
        entries: &[wgpu::BindGroupLayoutEntry {
            binding: 0,
            visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
            ty: wgpu::BindingType::Buffer { ty: wgpu::BufferBindingType::Uniform, has_dynamic_offset: false, min_binding_size: None },
            count: None,
        }],
    })
}

/// A `width` x `height` texture of `texel`-byte texels copied back, rows unpadded (the
/// texture needs COPY_SRC).
pub fn read_texture(ctx: &GpuContext, texture: &wgpu::Texture, (w, h): (u32, u32), texel: u32) -> Result<Vec<u8>, Error> {
    let row = padded_row(texel * w);
    let staging = ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("texture readback"),
        size: row as u64 * h as u64,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut encoder = ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("texture readback") });
    encoder.copy_texture_to_buffer(
        texture.as_image_copy(),
        wgpu::TexelCopyBufferInfo {
            buffer: &staging,
            layout: wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(row), rows_per_image: Some(h) },
        },
        wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 },
    );
    ctx.queue.submit([encoder.finish()]);
    let bytes = ctx.map_read(&staging)?;
    let mut out = Vec::with_capacity((texel * w * h) as usize);
    for y in 0..h as usize {
        let start = y * row as usize;
        out.extend_from_slice(&bytes[start..start + (texel * w) as usize]);
    }
    Ok(out)
}
