//! `iisph view`: the simulation live in a window, drawn from the GPU buffers (the GPU
//! backend) or from the CPU arrays uploaded each frame.
//!
//! Mouse: drag to orbit, wheel to zoom. Keys: space pause/run, S or the right arrow one
//! step, R reset, C the colour's field (speed, pressure, density error, vorticity), B
//! boundary, W container, V spheres/water style, Esc quit. The title shows FPS,
//! particles, iterations and the measured density error.

use crate::CliError;
use clap::Args;
use glam::Vec3;
use iisph_core::scene::{parse_override, DEFAULT_SCENE};
use iisph_core::Scene;
use iisph_gpu::{ColorBy, GpuContext, RenderSettings, Renderer, Style};
use iisph_solver::{render_device, Backend, Solver, SolverError};
use std::sync::Arc;
use std::time::Instant;
use winit::application::ApplicationHandler;
use winit::event::{ElementState, MouseButton, MouseScrollDelta, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::keyboard::{Key, NamedKey};
use winit::window::{Window, WindowId};

#[derive(Args, Debug)]
pub struct ViewArgs {
    /// A scene file or bundled scene name [default: breaking_dam].
    pub scene: Option<String>,
    /// auto, seq, rayon or gpu (the GPU draws from its own buffers).
    #[arg(long, default_value = "auto", value_parser = |s: &str| s.parse::<Backend>())]
    pub backend: Backend,
    /// Override a scene value (repeatable), as for `iisph run`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub overrides: Vec<String>,
    /// speed or pressure.
    #[arg(long, default_value = "speed", value_parser = |s: &str| s.parse::<ColorBy>())]
    pub color: ColorBy,
    /// spheres or water (the V key toggles it).
    #[arg(long, default_value = "spheres", value_parser = |s: &str| s.parse::<Style>())]
    pub style: Style,
    /// Simulation steps per drawn frame.
    #[arg(long, default_value_t = 1, value_name = "N")]
    pub steps_per_frame: u32,
    /// Quit after drawing N frames (0: run until closed), for scripted screenshots.
    #[arg(long, default_value_t = 0, value_name = "N")]
    pub exit_after: u64,
}

struct Live {
    window: Arc<Window>,
    surface: wgpu::Surface<'static>,
    config: wgpu::SurfaceConfiguration,
    ctx_cpu: Option<GpuContext>,
    sim: Solver,
    renderer: Renderer,
    settings: RenderSettings,
}

struct App {
    scene: Scene,
    backend: Backend,
    color: ColorBy,
    style: Style,
    steps_per_frame: u32,
    exit_after: u64,
    live: Option<Live>,
    error: Option<CliError>,
    paused: bool,
    single_step: bool,
    // Orbit camera around the scene camera's target.
    target: Vec3,
    distance: f32,
    yaw: f32,
    pitch: f32,
    dragging: bool,
    cursor: Option<(f64, f64)>,
    frames: u64,
    fps: (Instant, u32, f64),
}

impl App {
    fn eye(&self) -> Vec3 {
        let dir = Vec3::new(self.pitch.cos() * self.yaw.sin(), self.pitch.sin(), self.pitch.cos() * self.yaw.cos());
        self.target + self.distance * dir
    }

    fn make_solver(&self, ctx: Option<GpuContext>) -> Result<(Solver, Option<GpuContext>), CliError> {
        let (solver, ctx, _) = Solver::on_context(self.backend, self.scene.clone(), ctx)?;
        Ok((solver, ctx))
    }

    fn start(&mut self, el: &ActiveEventLoop) -> Result<(), CliError> {
        let attrs = Window::default_attributes().with_title("iisph").with_inner_size(winit::dpi::LogicalSize::new(1280.0, 720.0));
        let window = Arc::new(
            el.create_window(attrs).map_err(|e| CliError::Input(format!("iisph view: cannot open a window: {}", winit_reason(&e))))?,
        );
        let (ctx, surface) = GpuContext::for_window(window.clone()).map_err(|e| SolverError::NoGpu(e.to_string()))?;
        let size = window.inner_size();
        let config = surface
            .get_default_config(&ctx.adapter, size.width.max(1), size.height.max(1))
            .ok_or_else(|| CliError::Input(format!("the adapter {} cannot present to this window", ctx.adapter_name())))?;
        surface.configure(&ctx.device, &config);
        let (sim, ctx_cpu) = self.make_solver(Some(ctx))?;
        let settings = RenderSettings {
            width: config.width,
            height: config.height,
            style: self.style,
            color_by: self.color,
            format: config.format,
            ..Default::default()
        };
        let device = render_device(ctx_cpu.as_ref(), &sim);
        let renderer = Renderer::new(device, settings).map_err(SolverError::from)?;
        self.live = Some(Live { window, surface, config, ctx_cpu, sim, renderer, settings });
        Ok(())
    }

    fn frame(&mut self) -> Result<(), CliError> {
        let eye = self.eye();
        let (target, paused, single) = (self.target, self.paused, std::mem::take(&mut self.single_step));
        let Some(live) = self.live.as_mut() else { return Ok(()) };
        if !paused || single {
            for _ in 0..if single { 1 } else { self.steps_per_frame } {
                live.sim.step()?;
            }
        }
        let ctx = render_device(live.ctx_cpu.as_ref(), &live.sim);
        let texture = match live.surface.get_current_texture() {
            wgpu::CurrentSurfaceTexture::Success(t) | wgpu::CurrentSurfaceTexture::Suboptimal(t) => t,
            wgpu::CurrentSurfaceTexture::Outdated | wgpu::CurrentSurfaceTexture::Lost => {
                live.surface.configure(&ctx.device, &live.config);
                return Ok(());
            }
            _ => return Ok(()),
        };
        let view = texture.texture.create_view(&Default::default());
        live.renderer.set_camera(Some((eye, target)));
        live.renderer.set_time(live.sim.time());
        live.renderer.set_bodies(live.sim.body_poses());
        iisph_solver::draw(&mut live.renderer, ctx, &live.sim, Some(&view))?;
        ctx.queue.present(texture);
        self.frames += 1;
        let (since, count, fps) = &mut self.fps;
        *count += 1;
        if since.elapsed().as_secs_f64() >= 0.5 {
            *fps = *count as f64 / since.elapsed().as_secs_f64();
            (*since, *count) = (Instant::now(), 0);
        }
        let st = live.sim.last_stats();
        live.window.set_title(&format!(
            "iisph: {} | {} | {:.1} FPS | {} particles | step {} | {} iterations | density error {:.3} % (max {:.2} %){}",
            live.sim.scene().name,
            live.sim.backend_name(),
            *fps,
            live.sim.fluid_count(),
            st.step,
            st.iterations,
            100.0 * st.avg_density_error,
            100.0 * st.max_density_error,
            if paused { " | paused" } else { "" }
        ));
        Ok(())
    }

    fn resize(&mut self, w: u32, h: u32) -> Result<(), CliError> {
        let Some(live) = self.live.as_mut() else { return Ok(()) };
        if w == 0 || h == 0 {
            return Ok(());
        }
        live.config.width = w;
        live.config.height = h;
        let ctx = render_device(live.ctx_cpu.as_ref(), &live.sim);
        live.surface.configure(&ctx.device, &live.config);
        live.settings.width = w;
        live.settings.height = h;
        live.renderer = Renderer::new(ctx, live.settings).map_err(SolverError::from)?;
        Ok(())
    }

    fn key(&mut self, key: &Key) -> Result<bool, CliError> {
        match key.as_ref() {
            Key::Named(NamedKey::Escape) => return Ok(true),
            Key::Named(NamedKey::Space) => self.paused = !self.paused,
            Key::Named(NamedKey::ArrowRight) | Key::Character("s") => {
                self.paused = true;
                self.single_step = true;
            }
            Key::Character("r") => {
                if let Some(live) = self.live.take() {
                    let ctx = match live.sim {
                        Solver::Gpu(s) => Some(s.context_owned()),
                        Solver::Cpu(_) => live.ctx_cpu,
                    };
                    let (sim, ctx_cpu) = self.make_solver(ctx)?;
                    self.live = Some(Live { sim, ctx_cpu, ..live });
                }
            }
            Key::Character("c") => self.recolour(|s| {
                s.color_by = match s.color_by {
                    ColorBy::Speed => ColorBy::Pressure,
                    ColorBy::Pressure => ColorBy::DensityError,
                    ColorBy::DensityError => ColorBy::Vorticity,
                    ColorBy::Vorticity => ColorBy::Speed,
                }
            })?,
            Key::Character("b") => self.recolour(|s| s.show_boundary = !s.show_boundary)?,
            Key::Character("w") => self.recolour(|s| s.show_container = !s.show_container)?,
            Key::Character("v") => self.recolour(|s| s.style = if s.style == Style::Spheres { Style::Water } else { Style::Spheres })?,
            _ => {}
        }
        Ok(false)
    }

    fn recolour(&mut self, change: impl FnOnce(&mut RenderSettings)) -> Result<(), CliError> {
        let Some(live) = self.live.as_mut() else { return Ok(()) };
        change(&mut live.settings);
        let ctx = render_device(live.ctx_cpu.as_ref(), &live.sim);
        live.renderer = Renderer::new(ctx, live.settings).map_err(SolverError::from)?;
        Ok(())
    }

    fn handle(&mut self, el: &ActiveEventLoop, event: WindowEvent) -> Result<(), CliError> {
        match event {
            WindowEvent::CloseRequested => el.exit(),
            WindowEvent::Resized(size) => self.resize(size.width, size.height)?,
            WindowEvent::RedrawRequested => {
                self.frame()?;
                if self.exit_after > 0 && self.frames >= self.exit_after {
                    el.exit();
                }
                if let Some(live) = &self.live {
                    live.window.request_redraw();
                }
            }
            WindowEvent::KeyboardInput { event, .. } if event.state == ElementState::Pressed && self.key(&event.logical_key)? => {
                el.exit();
            }
            WindowEvent::MouseInput { state, button: MouseButton::Left, .. } => self.dragging = state == ElementState::Pressed,
            WindowEvent::CursorMoved { position, .. } => {
                if let (true, Some((x, y))) = (self.dragging, self.cursor) {
                    self.yaw -= 0.01 * (position.x - x) as f32;
                    self.pitch = (self.pitch + 0.01 * (position.y - y) as f32).clamp(-1.5, 1.5);
                }
                self.cursor = Some((position.x, position.y));
            }
            WindowEvent::MouseWheel { delta, .. } => {
                let lines = match delta {
                    MouseScrollDelta::LineDelta(_, y) => y,
                    MouseScrollDelta::PixelDelta(p) => p.y as f32 / 40.0,
                };
                self.distance = (self.distance * 0.9f32.powf(lines)).max(0.05);
            }
            _ => {}
        }
        Ok(())
    }
}

impl ApplicationHandler for App {
    fn resumed(&mut self, el: &ActiveEventLoop) {
        if self.live.is_none() {
            if let Err(e) = self.start(el) {
                self.error = Some(e);
                el.exit();
            }
        }
    }

    fn window_event(&mut self, el: &ActiveEventLoop, _: WindowId, event: WindowEvent) {
        if let Err(e) = self.handle(el, event) {
            self.error = Some(e);
            el.exit();
        }
    }
}

/// For pictures without a window.
const HEADLESS_HINT: &str = "for pictures without a window use iisph run --png-every K";

/// winit's error text without the "os error at FILE:LINE: " it starts with (a path inside
/// the cargo registry of the machine that built the binary), on one line.
fn winit_reason(e: &dyn std::fmt::Display) -> String {
    let text = e.to_string();
    let reason = match text.strip_prefix("os error at ") {
        // The location ends at the first ": " after the line number.
        Some(rest) => rest.split_once(": ").map_or(rest, |(_, r)| r),
        None => &text,
    };
    reason.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// The event loop could not start: no display at all, or one that did not answer.
fn no_display(e: &winit::error::EventLoopError) -> CliError {
    let set = |k: &str| std::env::var_os(k).is_some_and(|v| !v.is_empty());
    if !(set("DISPLAY") || set("WAYLAND_DISPLAY") || set("WAYLAND_SOCKET")) {
        return CliError::Input(format!("iisph view: no display found (set DISPLAY or WAYLAND_DISPLAY; {HEADLESS_HINT})"));
    }
    CliError::Input(format!("iisph view: cannot open the display: {} ({HEADLESS_HINT})", winit_reason(e)))
}

pub fn view(args: ViewArgs) -> Result<(), CliError> {
    let overrides = args.overrides.iter().map(|s| parse_override(s)).collect::<Result<Vec<_>, _>>()?;
    let scene = Scene::load(args.scene.as_deref().unwrap_or(DEFAULT_SCENE), &overrides)?;
    if args.steps_per_frame == 0 {
        return Err(CliError::Input("--steps-per-frame must be at least 1".into()));
    }
    let (eye, target) = scene.camera_eye_target();
    let offset = eye - target;
    let event_loop = EventLoop::new().map_err(|e| no_display(&e))?;
    event_loop.set_control_flow(ControlFlow::Poll);
    let mut app = App {
        scene,
        backend: args.backend,
        color: args.color,
        style: args.style,
        steps_per_frame: args.steps_per_frame,
        exit_after: args.exit_after,
        live: None,
        error: None,
        paused: false,
        single_step: false,
        target,
        distance: offset.length(),
        yaw: offset.x.atan2(offset.z),
        pitch: (offset.y / offset.length()).asin(),
        dragging: false,
        cursor: None,
        frames: 0,
        fps: (Instant::now(), 0, 0.0),
    };
    event_loop.run_app(&mut app).map_err(|e| CliError::Input(format!("iisph view: the window failed: {}", winit_reason(&e))))?;
    match app.error {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn winit_errors_lose_the_build_machines_paths() {
        let e = "os error at /root/.cargo/registry/src/index.crates.io-1949cf8c6b5b557f/winit-0.30.13/src/platform_impl/linux/mod.rs:763: \
                 neither WAYLAND_DISPLAY nor WAYLAND_SOCKET nor DISPLAY is set.";
        assert_eq!(winit_reason(&e), "neither WAYLAND_DISPLAY nor WAYLAND_SOCKET nor DISPLAY is set.");
        assert_eq!(winit_reason(&"EventLoop can't be recreated"), "EventLoop can't be recreated");
        assert_eq!(winit_reason(&"os error at a.rs:1: two\nlines"), "two lines");
    }
}
