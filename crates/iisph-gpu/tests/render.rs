//! The renderer on whatever adapter is present (lavapipe in CI): particles land where the
//! scene camera projects them, the depth test (not the draw order) decides overlaps, the
//! colour follows the speed, the GPU solver's buffers drawn in place give the same image
//! as its state uploaded from the CPU (both styles), the container is drawn (both
//! styles), and the water style of a block at rest is one smooth, unbroken surface.

use glam::{Vec3, Vec4Swizzles};
use iisph_core::Scene;
use iisph_gpu::{ColorBy, EyeDepth, GpuSimulation, Particles, RenderSettings, Renderer, Style, BACKGROUND};

mod common;
use common::{check_layout, context};

#[test]
fn camera_uniform_matches_the_wgsl_layout() {
    use iisph_gpu::CameraUniform as C;
    use std::mem::offset_of;
    check_layout(
        "billboard.wgsl",
        "Camera",
        std::mem::size_of::<C>(),
        &[
            ("view", offset_of!(C, view)),
            ("proj", offset_of!(C, proj)),
            ("light", offset_of!(C, light)),
            ("radius", offset_of!(C, radius)),
            ("color_by", offset_of!(C, color_by)),
            ("lo", offset_of!(C, lo)),
            ("hi", offset_of!(C, hi)),
            ("hide_below", offset_of!(C, hide_below)),
            ("depth_splat", offset_of!(C, depth_splat)),
            ("rest_density", offset_of!(C, rest_density)),
            ("thickness_down", offset_of!(C, thickness_down)),
        ],
    );
}

#[test]
fn water_uniform_matches_the_wgsl_layout() {
    use iisph_gpu::WaterUniform as W;
    use std::mem::offset_of;
    check_layout(
        "water.wgsl",
        "Water",
        std::mem::size_of::<W>(),
        &[
            ("screen", offset_of!(W, screen)),
            ("up", offset_of!(W, up)),
            ("smoothing", offset_of!(W, smoothing)),
            ("limits", offset_of!(W, limits)),
        ],
    );
}

/// The shaders' clear colour over the open background (the prelude's) is the renderer's.
#[test]
fn water_background_matches_the_renderers() {
    let wgsl = iisph_gpu::shader_source("water.wgsl");
    let line = wgsl.lines().find(|l| l.starts_with("const BACKGROUND")).expect("the prelude declares BACKGROUND");
    let inside = &line[line.find("vec3<f32>(").expect("a vec3") + 10..];
    let rgb: Vec<u8> = inside[..inside.find(')').unwrap()].split(',').map(|v| v.trim().parse::<f32>().unwrap() as u8).collect();
    assert_eq!(rgb, BACKGROUND[..3], "{line}");
}

fn scene() -> Scene {
    Scene::load("hydrostatic", &[("simulation.spacing".into(), "0.1".into())]).unwrap()
}

/// Pixel centre and radius (pixels) of a sphere of radius `r` at `x`.
fn project(scene: &Scene, s: &RenderSettings, x: Vec3, r: f32) -> (f32, f32, f32) {
    let (view, proj) = iisph_gpu::view_projection(scene, s.width as f32 / s.height as f32);
    let c = view * x.extend(1.0);
    let clip = proj * c;
    let ndc = clip.xyz() / clip.w;
    let px = (ndc.x + 1.0) * 0.5 * s.width as f32;
    let py = (1.0 - ndc.y) * 0.5 * s.height as f32;
    (px, py, r * proj.col(1).y / -c.z * 0.5 * s.height as f32)
}

fn pixel(img: &image::RgbaImage, x: f32, y: f32) -> [u8; 4] {
    img.get_pixel(x as u32, y as u32).0
}

/// Five spheres at known places: each shows at its projected centre (the centroid of its
/// pixels within half a pixel of it: a sphere impostor moved towards the camera without
/// being scaled back drew 1-2 pixels outward, away from the image centre), the image is
/// background two radii outside each, and the covered area is the projected discs' area.
#[test]
fn particles_appear_where_the_camera_projects_them() {
    let Some(ctx) = context() else { return };
    let scene = scene();
    let settings = RenderSettings { width: 320, height: 200, show_container: false, ..Default::default() };
    let mut r = Renderer::new(&ctx, settings).unwrap();
    let x =
        [Vec3::new(0.5, 0.5, 0.5), Vec3::new(0.1, 0.2, 0.1), Vec3::new(0.9, 0.9, 0.2), Vec3::new(0.2, 1.0, 0.8), Vec3::new(0.85, 0.1, 0.9)];
    let v = [Vec3::ZERO; 5];
    let p = [0.0f32; 5];
    r.render(&ctx, &scene, Particles::Cpu { x: &x, v: &v, p: &p, boundary: &[] }).unwrap();
    let img = r.read_image(&ctx).unwrap();
    let radius = 0.5 * scene.simulation.spacing;
    let mut expected_area = 0.0;
    for q in x {
        let (px, py, pr) = project(&scene, &settings, q, radius);
        assert!(pr > 2.0 && px > 3.0 * pr && py > 3.0 * pr, "test geometry: {q} at ({px}, {py}) r {pr}");
        assert_ne!(pixel(&img, px, py), BACKGROUND, "nothing drawn at the projection ({px}, {py}) of {q}");
        for (dx, dy) in [(2.0, 0.0), (-2.0, 0.0), (0.0, 2.0), (0.0, -2.0)] {
            assert_eq!(pixel(&img, px + dx * pr, py + dy * pr), BACKGROUND, "drawn two radii away from {q}");
        }
        let (mut n, mut sx, mut sy) = (0.0f32, 0.0f32, 0.0f32);
        for j in (py - 2.0 * pr) as u32..=(py + 2.0 * pr) as u32 {
            for i in (px - 2.0 * pr) as u32..=(px + 2.0 * pr) as u32 {
                if img.get_pixel(i, j).0 != BACKGROUND {
                    (n, sx, sy) = (n + 1.0, sx + i as f32 + 0.5, sy + j as f32 + 0.5);
                }
            }
        }
        let off = (sx / n - px).hypot(sy / n - py);
        eprintln!("{q}: its pixels' centroid {off:.3} px from its projection (radius {pr:.1} px)");
        assert!(off < 0.5, "{q} is drawn {off} px from where the camera projects it");
        expected_area += std::f32::consts::PI * pr * pr;
    }
    let covered = img.pixels().filter(|p| p.0 != BACKGROUND).count() as f32;
    eprintln!("covered {covered} pixels, projected discs {expected_area:.0}");
    assert!((covered / expected_area - 1.0).abs() < 0.15, "covered {covered} pixels, discs {expected_area}");
}

/// A particle close to the camera, covering 125 000 pixels, is drawn whole in both styles:
/// every pixel of its projected disc (but its rim) is fluid. Its pixels go to a whole
/// workgroup (billboard.wgsl's BIG_PIXELS); walked by one thread, lavapipe stopped the walk
/// after 65 535 pixels and drew only the disc's top rows.
#[test]
fn a_particle_filling_the_view_is_drawn_whole() {
    let Some(ctx) = context() else { return };
    let scene = scene();
    let (w, h) = (480u32, 300u32);
    let q = Vec3::new(0.5, 0.5, 0.5);
    let radius = 0.5 * scene.simulation.spacing;
    // The distance at which the particle's disc is 200 pixels in radius.
    let focal = 0.5 * h as f32 / (0.5 * scene.camera.fov_deg.to_radians()).tan();
    let distance = radius * focal / 200.0;
    for style in [Style::Spheres, Style::Water] {
        let settings = RenderSettings { width: w, height: h, style, show_container: false, ..Default::default() };
        let mut r = Renderer::new(&ctx, settings).unwrap();
        r.set_camera(Some((q + Vec3::new(0.0, 0.0, distance), q)));
        let p = [scene.simulation.rest_density];
        r.render(&ctx, &scene, Particles::Cpu { x: &[q], v: &[Vec3::ZERO], p: &p, boundary: &[] }).unwrap();
        let img = r.read_image(&ctx).unwrap();
        let (cx, cy) = (0.5 * w as f32, 0.5 * h as f32);
        let (mut inside, mut drawn) = (0, 0);
        for (j, i) in (0..h).flat_map(|j| (0..w).map(move |i| (j, i))) {
            if (i as f32 + 0.5 - cx).hypot(j as f32 + 0.5 - cy) < 195.0 {
                inside += 1;
                drawn += (img.get_pixel(i, j).0 != BACKGROUND) as u32;
            }
        }
        assert!(inside > 100_000, "test geometry: {inside} pixels inside");
        assert_eq!(drawn, inside, "{style:?}: {drawn} of the disc's {inside} pixels drawn");
    }
}

/// A fast (red) sphere in front of one at rest (blue), on the same line of sight: the
/// near one shows whichever is drawn first.
#[test]
fn the_depth_test_decides_overlaps() {
    let Some(ctx) = context() else { return };
    let scene = scene();
    let settings = RenderSettings { width: 160, height: 100, color_by: ColorBy::Speed, show_container: false, ..Default::default() };
    let mut r = Renderer::new(&ctx, settings).unwrap();
    let (eye, target) = scene.camera_eye_target();
    let dir = (target - eye).normalize();
    let far = target;
    let near = target - 0.3 * dir;
    let (px, py, _) = project(&scene, &settings, target, 0.05);
    let fast = Vec3::new(100.0, 0.0, 0.0);
    for (x, v) in [([near, far], [fast, Vec3::ZERO]), ([far, near], [Vec3::ZERO, fast])] {
        r.render(&ctx, &scene, Particles::Cpu { x: &x, v: &v, p: &[0.0, 0.0], boundary: &[] }).unwrap();
        let c = pixel(&r.read_image(&ctx).unwrap(), px, py);
        assert!(c[0] > 2 * c[2], "the near, fast sphere is red: got {c:?}");
    }
    // Alone, the far sphere at rest is blue.
    r.render(&ctx, &scene, Particles::Cpu { x: &[far], v: &[Vec3::ZERO], p: &[0.0], boundary: &[] }).unwrap();
    let c = pixel(&r.read_image(&ctx).unwrap(), px, py);
    assert!(c[2] > 2 * c[0], "a sphere at rest is blue: got {c:?}");
}

/// The GPU solver drawn from its own buffers equals its state read back and uploaded,
/// pixel for pixel in both styles, with and without the boundary.
#[test]
fn gpu_buffers_drawn_in_place_equal_the_uploaded_state() {
    let Some(ctx) = context() else { return };
    let scene = Scene::load("breaking_dam", &[("simulation.scale".into(), "0.55".into())]).unwrap();
    let mut sim = GpuSimulation::new(ctx, scene.clone()).unwrap();
    for _ in 0..5 {
        sim.step().unwrap();
    }
    let iisph_core::io::Fields { x, v, p, rho, .. } = sim.fields().unwrap();
    let boundary = scene.build().boundary_x;
    for (style, show_boundary) in [(Style::Spheres, false), (Style::Spheres, true), (Style::Water, false), (Style::Water, true)] {
        let settings = RenderSettings { width: 200, height: 120, style, show_boundary, ..Default::default() };
        let ctx = sim.context();
        let mut r = Renderer::new(ctx, settings).unwrap();
        let ms = r.render(ctx, &scene, Particles::Gpu(&sim)).unwrap();
        let in_place = r.read_image(ctx).unwrap();
        // The water style draws the densities from the pressure's slot (its spray).
        let field = if style == Style::Water { &rho } else { &p };
        r.render(ctx, &scene, Particles::Cpu { x: &x, v: &v, p: field, boundary: &boundary }).unwrap();
        let uploaded = r.read_image(ctx).unwrap();
        let drawn = in_place.pixels().filter(|p| p.0 != BACKGROUND).count();
        eprintln!("{style:?}, boundary shown: {show_boundary}: {drawn} pixels drawn, render {ms:.2} ms");
        assert!(drawn > 1000, "only {drawn} pixels drawn");
        // The uploaded state is in scene order, the GPU's buffers in sorted order: each
        // pixel's nearest surface (an atomic max), its particle (the lowest index of equal
        // surfaces, which on this lattice are none) and the water's fixed-point thickness
        // sums (integer adds) do not depend on the order, so the frames are the same.
        let differing = in_place.pixels().zip(uploaded.pixels()).filter(|(a, b)| a != b).count();
        eprintln!("  {differing} pixels differ");
        assert_eq!(differing, 0, "{style:?}: {differing} pixels differ between in-place and uploaded frames");
    }
}

/// A lost particle (parked below the bottom of the neighbour grid) is not drawn, though
/// the camera sees where it is; one just above the grid's bottom is.
#[test]
fn lost_particles_are_not_drawn() {
    let Some(ctx) = context() else { return };
    let scene = scene();
    let bottom = scene.grid_geometry().unwrap().origin.y;
    let settings = RenderSettings { width: 320, height: 200, show_container: false, ..Default::default() };
    let mut r = Renderer::new(&ctx, settings).unwrap();
    let radius = 0.5 * scene.simulation.spacing;
    for (y, drawn) in [(bottom + 0.01, true), (bottom - 0.01, false)] {
        let x = [Vec3::new(0.5, y, 0.5)];
        r.render(&ctx, &scene, Particles::Cpu { x: &x, v: &[Vec3::ZERO], p: &[0.0], boundary: &[] }).unwrap();
        let img = r.read_image(&ctx).unwrap();
        let (px, py, _) = project(&scene, &settings, x[0], radius);
        assert_eq!(pixel(&img, px, py) != BACKGROUND, drawn, "particle at y = {y} (grid bottom {bottom})");
    }
}

/// The container is drawn where it projects (on by default), in both styles: with it, the
/// floor of breaking_dam's box far from the water (x = 5 m, the middle in z) and an
/// obstacle of the gallery scene are not background; without it they are. In 2D the side
/// walls are drawn beside the water, and fountain_2d's drain (translucent) above its weir.
#[test]
fn the_container_is_drawn_where_it_projects() {
    let Some(ctx) = context() else { return };
    let cases: [(&str, Vec3); 4] = [
        ("breaking_dam", Vec3::new(5.0, -0.02, 1.5)),
        ("gallery", Vec3::ZERO),
        ("dam_break_mm_2d", Vec3::new(-0.02, 0.6, 0.0)),
        ("fountain_2d", Vec3::new(1.96, 0.9, 0.0)),
    ];
    for (name, mut q) in cases {
        let scene = Scene::load(name, &[]).unwrap();
        if name == "gallery" {
            // The top face's centre of the first obstacle.
            let o = &scene.obstacles[0];
            q = Vec3::new(0.5 * (o.min[0] + o.max[0]), o.max[1], 0.5 * (o.min[2] + o.max[2])) * scene.simulation.scale;
        }
        let setup = scene.build();
        let (x, v) = (setup.fluid_x, setup.fluid_v);
        let p = vec![scene.simulation.rest_density; x.len()];
        let mut drawn = Vec::new();
        for (style, show_container) in [(Style::Spheres, true), (Style::Spheres, false), (Style::Water, true), (Style::Water, false)] {
            let settings = RenderSettings { width: 320, height: 200, style, show_container, ..Default::default() };
            let mut r = Renderer::new(&ctx, settings).unwrap();
            r.render(&ctx, &scene, Particles::Cpu { x: &x, v: &v, p: &p, boundary: &[] }).unwrap();
            let img = r.read_image(&ctx).unwrap();
            let (px, py, _) = project(&scene, &settings, q, 0.0);
            assert!(px > 0.0 && py > 0.0 && px < 320.0 && py < 200.0, "{name}: {q} projects outside the image");
            drawn.push(pixel(&img, px, py) != BACKGROUND);
        }
        assert_eq!(drawn, [true, false, true, false], "{name}: the container at {q} (spheres with it, without it; water with, without)");
    }
}

/// The water style composes its frame in compute and copies it into the renderer's own
/// RGBA8 frame; into any other view (a window's surface, another format) it draws it, with
/// the translucent walls over it. Both give the same picture: breaking_dam's block in its
/// glass box, drawn into a BGRA8 texture of the caller's, against the renderer's own frame.
#[test]
fn water_style_draws_the_same_frame_into_another_view() {
    let Some(ctx) = context() else { return };
    let scene = Scene::load("breaking_dam", &[]).unwrap();
    let setup = scene.build();
    let (x, v) = (setup.fluid_x, setup.fluid_v);
    let rho = vec![scene.simulation.rest_density; x.len()];
    let (w, h) = (200u32, 120u32);
    let particles = || Particles::Cpu { x: &x, v: &v, p: &rho, boundary: &[] };
    let settings = RenderSettings { width: w, height: h, style: Style::Water, ..Default::default() };
    let mut own = Renderer::new(&ctx, settings).unwrap();
    own.render(&ctx, &scene, particles()).unwrap();
    let own = own.read_image(&ctx).unwrap();
    let format = wgpu::TextureFormat::Bgra8Unorm;
    let mut other = Renderer::new(&ctx, RenderSettings { format, ..settings }).unwrap();
    let texture = ctx.device.create_texture(&wgpu::TextureDescriptor {
        label: Some("caller's frame"),
        size: wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        view_formats: &[],
    });
    other.render_into(&ctx, &scene, particles(), Some(&texture.create_view(&Default::default()))).unwrap();
    let bytes = iisph_gpu::read_texture(&ctx, &texture, (w, h), 4).unwrap();
    let (mut water, mut worst) = (0, 0);
    for (j, i) in (0..h).flat_map(|j| (0..w).map(move |i| (j, i))) {
        let bgra = &bytes[4 * (j * w + i) as usize..][..4];
        let rgba = own.get_pixel(i, j).0;
        let drawn = [bgra[2], bgra[1], bgra[0], bgra[3]];
        worst = worst.max((0..4).map(|c| drawn[c].abs_diff(rgba[c])).max().unwrap());
        water += (rgba != BACKGROUND) as u32;
    }
    assert!(water > w * h / 20, "the block covers {water} of {} pixels", w * h);
    assert!(worst <= 1, "the frame drawn into another view differs from the own frame by up to {worst} levels");
}

/// A block of fluid at rest in the water style: every pixel inside its projection (the
/// spheres' coverage, two pixels in from its edge) is water, none is background, and the
/// smoothed surface has lost the spheres' bumps: the second difference of the eye depth
/// between neighbouring pixels, over the block's inside, is a fraction of what it is on
/// the spheres. (The crease lines where two faces of the block meet keep a large second
/// difference after any smoothing, so the comparison is of the median and the 90th
/// percentile, not of the maximum.)
#[test]
fn water_style_of_a_block_at_rest_is_a_continuous_smooth_surface() {
    let Some(ctx) = context() else { return };
    let scene = scene();
    let setup = scene.build();
    let (x, v) = (setup.fluid_x, setup.fluid_v);
    // The field in the pressure's slot: the density in the water style, a block at rest.
    let p = vec![scene.simulation.rest_density; x.len()];
    let (w, h) = (320usize, 200usize);
    let draw = |style| {
        let settings = RenderSettings { width: w as u32, height: h as u32, style, show_container: false, ..Default::default() };
        let mut r = Renderer::new(&ctx, settings).unwrap();
        r.render(&ctx, &scene, Particles::Cpu { x: &x, v: &v, p: &p, boundary: &[] }).unwrap();
        r
    };
    let spheres = draw(Style::Spheres).read_image(&ctx).unwrap();
    let water = draw(Style::Water);
    let image = water.read_image(&ctx).unwrap();
    let raw = water.read_eye_depth(&ctx, EyeDepth::Spheres).unwrap().unwrap();
    let smooth = water.read_eye_depth(&ctx, EyeDepth::Smoothed).unwrap().unwrap();
    let covered = |i: usize, j: usize| spheres.get_pixel(i as u32, j as u32).0 != BACKGROUND;
    // Inside: covered with all pixels within `margin` covered too.
    let inside = |i: usize, j: usize, margin: usize| {
        i >= margin && j >= margin && i + margin < w && j + margin < h && {
            (j - margin..=j + margin).all(|b| (i - margin..=i + margin).all(|a| covered(a, b)))
        }
    };
    let (mut n_inside, mut holes) = (0, 0);
    let (mut d2_raw, mut d2_smooth) = (Vec::new(), Vec::new());
    for j in 0..h {
        for i in 0..w {
            if !inside(i, j, 2) {
                continue;
            }
            n_inside += 1;
            if smooth[j * w + i] <= 0.0 || image.get_pixel(i as u32, j as u32).0 == BACKGROUND {
                holes += 1;
            }
            for (di, dj) in [(1, 0), (0, 1)] {
                let at = |z: &[f32], s: isize| z[(j as isize + s * dj) as usize * w + (i as isize + s * di) as usize];
                d2_raw.push((at(&raw, 1) - 2.0 * at(&raw, 0) + at(&raw, -1)).abs());
                d2_smooth.push((at(&smooth, 1) - 2.0 * at(&smooth, 0) + at(&smooth, -1)).abs());
            }
        }
    }
    assert!(n_inside > 5000, "test geometry: only {n_inside} pixels inside the block");
    assert_eq!(holes, 0, "{holes} of {n_inside} pixels inside the block show no water");
    let quantile = |v: &mut Vec<f32>, q: f64| {
        v.sort_by(f32::total_cmp);
        v[((v.len() - 1) as f64 * q) as usize]
    };
    let (raw50, raw90) = (quantile(&mut d2_raw, 0.5), quantile(&mut d2_raw, 0.9));
    let (smooth50, smooth90) = (quantile(&mut d2_smooth, 0.5), quantile(&mut d2_smooth, 0.9));
    eprintln!(
        "|second difference| of eye depth (m): spheres median {raw50:.2e} p90 {raw90:.2e}, water median {smooth50:.2e} p90 {smooth90:.2e}"
    );
    assert!(raw90 > 1e-3, "test geometry: the spheres' surface is not bumpy at this size ({raw90} m)");
    assert!(smooth50 < 0.25 * raw50 && smooth90 < 0.25 * raw90, "the water surface keeps the spheres' bumps");
}

/// The 2D water style draws a block at rest as one sheet (shaders/water.wgsl, the planar
/// composite): jittered by up to 0.2 spacings (a settled fluid's disorder), the 2D tank's
/// water shows no background pixel inside its outline; its colour is even inside (the
/// mean step between horizontal neighbours a fraction of the spheres' disc texture); and
/// its top edge is smooth: the first water pixel of each column of the middle 80 % wanders
/// over at most 0.6 spacings (the jittered top row itself spans 0.4), less than the
/// spheres' outline does.
#[test]
fn water_style_of_a_2d_block_at_rest_is_an_unbroken_even_sheet() {
    let Some(ctx) = context() else { return };
    let scene = Scene::load("hydrostatic_2d", &[]).unwrap();
    let s = scene.simulation.spacing;
    let x: Vec<Vec3> = scene
        .build()
        .fluid_x
        .iter()
        .enumerate()
        .map(|(n, p)| {
            let h = |k: u32| {
                ((n as u32 * 2 + k).wrapping_mul(0x9E37_79B9).rotate_left(11).wrapping_mul(0x85EB_CA6B) >> 8) as f32 / 16_777_216.0 - 0.5
            };
            *p + Vec3::new(h(0), h(1), 0.0) * 0.4 * s
        })
        .collect();
    let (v, p) = (vec![Vec3::ZERO; x.len()], vec![0.0; x.len()]);
    let (w, h) = (400u32, 300u32);
    let draw = |style| {
        let settings = RenderSettings { width: w, height: h, style, show_container: false, ..Default::default() };
        let mut r = Renderer::new(&ctx, settings).unwrap();
        r.render(&ctx, &scene, Particles::Cpu { x: &x, v: &v, p: &p, boundary: &[] }).unwrap();
        r.read_image(&ctx).unwrap()
    };
    let (spheres, water) = (draw(Style::Spheres), draw(Style::Water));
    let covered = |img: &image::RgbaImage, i: u32, j: u32| img.get_pixel(i, j).0 != BACKGROUND;
    // The water's outline from the spheres' own: its bounding box, 3 pixels in.
    let (mut lo, mut hi) = ((w, h), (0, 0));
    for j in 0..h {
        for i in 0..w {
            if covered(&spheres, i, j) {
                lo = (lo.0.min(i), lo.1.min(j));
                hi = (hi.0.max(i), hi.1.max(j));
            }
        }
    }
    assert!(hi.0 > lo.0 + 50 && hi.1 > lo.1 + 50, "test geometry: the block spans {lo:?} to {hi:?}");
    let inner = |img: &image::RgbaImage| -> (usize, usize, f64) {
        let (mut n, mut holes, mut steps) = (0, 0, 0.0);
        for j in lo.1 + 3..hi.1 - 3 {
            for i in lo.0 + 3..hi.0 - 3 {
                n += 1;
                holes += !covered(img, i, j) as usize;
                let (a, b) = (img.get_pixel(i, j).0, img.get_pixel(i + 1, j).0);
                steps += (0..3).map(|c| (a[c] as f64 - b[c] as f64).abs()).sum::<f64>() / 3.0;
            }
        }
        (n, holes, steps / n as f64)
    };
    let (n, holes, water_step) = inner(&water);
    let (_, _, sphere_step) = inner(&spheres);
    let top_spread = |img: &image::RgbaImage| {
        let tops: Vec<u32> =
            (lo.0 + (hi.0 - lo.0) / 10..hi.0 - (hi.0 - lo.0) / 10).map(|i| (0..h).find(|&j| covered(img, i, j)).unwrap_or(h)).collect();
        tops.iter().max().unwrap() - tops.iter().min().unwrap()
    };
    let (spread, sphere_spread) = (top_spread(&water), top_spread(&spheres));
    // The jittered top row itself wanders by 0.4 spacings.
    let spacing_px = (hi.0 - lo.0) as f32 / (scene.fluids[0].max[0] - scene.fluids[0].min[0]) * s;
    eprintln!(
        "2D water: {holes} holes in {n} pixels; mean colour step {water_step:.2} levels (spheres {sphere_step:.2}); top edge within {spread} px (spheres {sphere_spread}, a spacing {spacing_px:.1} px)"
    );
    assert_eq!(holes, 0, "{holes} of {n} pixels inside the 2D block show no water");
    assert!(
        water_step < 0.25 * sphere_step,
        "the sheet's colour steps {water_step:.2} levels between neighbours (spheres {sphere_step:.2})"
    );
    assert!(
        spread as f32 <= 0.6 * spacing_px && spread < sphere_spread,
        "the top edge wanders over {spread} pixels (spheres {sphere_spread})"
    );
}

/// The water style's thickness, which the Beer-Lambert absorption acts over, is the water's
/// path length along each ray: for a 3D tank of water at rest (the lattice, 20 x 20 x 20),
/// over the rays that enter and leave the block through faces, at least two spacings from
/// the faces' edges, the mean thickness is within 10 % of the mean path length through the
/// block, and the mean absorption of the blue channel (the least absorbed) within 10 % of
/// the Beer-Lambert value for those lengths. Would fail if the splats lost or doubled
/// volume, or the absorption read another thickness.
#[test]
fn water_style_thickness_is_the_path_length_through_the_water() {
    let Some(ctx) = context() else { return };
    let scene = Scene::load("hydrostatic", &[]).unwrap();
    let x = scene.build().fluid_x;
    // The water style reads densities in the pressure's slot: a block at rest.
    let (v, p) = (vec![Vec3::ZERO; x.len()], vec![scene.simulation.rest_density; x.len()]);
    let (w, h) = (320u32, 240u32);
    let settings = RenderSettings { width: w, height: h, style: Style::Water, show_container: false, ..Default::default() };
    let mut r = Renderer::new(&ctx, settings).unwrap();
    r.render(&ctx, &scene, Particles::Cpu { x: &x, v: &v, p: &p, boundary: &[] }).unwrap();
    let thickness: Vec<f32> = r.read_thickness(&ctx).unwrap().unwrap().iter().map(|t| t[0]).collect();
    let s = scene.simulation.spacing;
    let (lo, hi) = (Vec3::from(scene.fluids[0].min), Vec3::from(scene.fluids[0].max));
    let (view, proj) = iisph_gpu::view_projection(&scene, w as f32 / h as f32);
    let inverse = (proj * view).inverse();
    // Where the ray of pixel (i, j) enters and leaves the block (slabs), if it does.
    let crossing = |i: u32, j: u32| -> Option<(Vec3, Vec3)> {
        let ndc = glam::Vec2::new((i as f32 + 0.5) / w as f32 * 2.0 - 1.0, 1.0 - (j as f32 + 0.5) / h as f32 * 2.0);
        let a = inverse.project_point3(ndc.extend(0.0));
        let d = (inverse.project_point3(ndc.extend(0.5)) - a).normalize();
        let (t1, t2) = ((lo - a) / d, (hi - a) / d);
        let (near, far) = (t1.min(t2).max_element(), t1.max(t2).min_element());
        (far > near && near > 0.0).then(|| (a + d * near, a + d * far))
    };
    // A point on the block's surface at least `m` from every edge of its face.
    let clear = |q: Vec3, m: f32| (0..3).filter(|&k| (q[k] - lo[k]).min(hi[k] - q[k]) > 1e-4).all(|k| q[k] - lo[k] > m && hi[k] - q[k] > m);
    // The blue channel's absorption per metre (shaders/water.wgsl's `transmitted`).
    let absorb = iisph_gpu::ABSORPTION / scene.domain_height() * 0.24;
    let (mut n, mut sum_t, mut sum_l, mut sum_a, mut sum_al) = (0usize, 0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for j in 0..h {
        for i in 0..w {
            let Some((enter, leave)) = crossing(i, j) else { continue };
            if !(clear(enter, 2.0 * s) && clear(leave, 2.0 * s)) {
                continue;
            }
            let (t, l) = (thickness[(j * w + i) as usize] as f64, (leave - enter).length() as f64);
            n += 1;
            sum_t += t;
            sum_l += l;
            sum_a += 1.0 - (-absorb as f64 * t).exp();
            sum_al += 1.0 - (-absorb as f64 * l).exp();
        }
    }
    assert!(n > 2000, "test geometry: only {n} rays cross the block cleanly");
    let (ratio, absorption) = (sum_t / sum_l, sum_a / sum_al);
    eprintln!(
        "{n} rays: mean thickness {:.4} m against a path of {:.4} m ({ratio:.4}); absorption {absorption:.4} of Beer-Lambert's",
        sum_t / n as f64,
        sum_l / n as f64
    );
    assert!((ratio - 1.0).abs() < 0.1, "the thickness is {ratio:.3} of the path length");
    assert!((absorption - 1.0).abs() < 0.1, "the absorption is {absorption:.3} of Beer-Lambert's");
}

/// The water style's spray is by each particle's density (shaders/water.wgsl, `spray_of`),
/// not by how thin the water looks along a ray: `simple`'s block in mid-air, with the
/// densities the CPU solver gives it after one step (0.6 of the rest density at its
/// corners, 0.72 along its edges, 0.85 on its faces), has no spray in any pixel, its
/// grazing outline included; a lone particle beside it (its own kernel sum, W(0) m = 0.32
/// of the rest density) is spray through and through. The rule it replaced, water
/// thinner than 0.35-0.75 spacings along the ray, whitened the block's outline: the
/// count of such outline pixels is printed and must be there for the test to mean it.
#[test]
fn water_style_spray_is_the_isolated_particles_not_the_thin_outline() {
    let Some(ctx) = context() else { return };
    let scene = Scene::load("simple", &[]).unwrap();
    let mut sim = iisph_core::Simulation::new(scene.clone(), iisph_core::Exec::Rayon).unwrap();
    sim.step().unwrap();
    let (mut x, mut rho) = (sim.positions(), sim.densities());
    let lone = Vec3::new(5.3, 2.4, 1.5);
    x.push(lone);
    rho.push(scene.kernel().w_zero() * scene.particle_mass());
    let v = vec![Vec3::ZERO; x.len()];
    let (w, h) = (320u32, 200u32);
    let settings = RenderSettings { width: w, height: h, style: Style::Water, show_container: false, ..Default::default() };
    let mut r = Renderer::new(&ctx, settings).unwrap();
    r.render(&ctx, &scene, Particles::Cpu { x: &x, v: &v, p: &rho, boundary: &[] }).unwrap();
    let splats = r.read_thickness(&ctx).unwrap().unwrap();
    let (px, py, radius) = project(&scene, &settings, lone, 0.5 * scene.simulation.spacing);
    assert!(px > 0.0 && px < w as f32 && py > 0.0 && py < h as f32, "test geometry: the lone particle projects outside the image");
    let near_lone = |i: u32, j: u32| (i as f32 + 0.5 - px).hypot(j as f32 + 0.5 - py) < 4.0 * radius + 2.0;
    let s = scene.simulation.spacing;
    let (mut block, mut thin, mut worst) = (0usize, 0usize, 0.0f32);
    for j in 0..h {
        for i in 0..w {
            let [t, spray] = splats[(j * w + i) as usize];
            if t <= 0.0 || near_lone(i, j) {
                continue;
            }
            block += 1;
            thin += (t < 0.75 * s) as usize;
            worst = worst.max(spray / t);
        }
    }
    let [t, spray] = splats[(py as u32 * w + px as u32) as usize];
    eprintln!(
        "block: {block} pixels, {thin} of them thinner than 0.75 spacings, largest spray fraction {worst:.3}; the lone particle {:.3}",
        spray / t
    );
    assert!(block > 3000 && thin > 20, "test geometry: {block} block pixels, {thin} thin ones");
    assert!(worst < 0.05, "the block's water is drawn as spray: fraction {worst:.3}");
    assert!(t > 0.0 && spray / t > 0.99, "the lone particle is not spray: thickness {t}, spray {spray}");
}
