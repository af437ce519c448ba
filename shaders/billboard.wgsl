// The renderer's shared WGSL: the camera, the billboard sphere impostors the opaque scene
// draws (the boundary particles, grey, when asked) and its container, and what the styles'
// compute passes share (spheres.wgsl, water_splat.wgsl: the splat geometry; the colour
// ramp the fluid is coloured by, speed or pressure over [lo, hi], blue - cyan - yellow -
// red).
//
// A billboard is one instance per particle, three vertices per instance (one triangle):
// the vertex stage places a camera-facing triangle around the disc of the particle's
// radius in view space; the fragment stage cuts the disc, writes the depth of the sphere's
// front surface (so overlapping spheres intersect correctly under the depth test) and
// shades it with one directional light.

struct Camera {
    view: mat4x4<f32>,
    proj: mat4x4<f32>,
    // View-space direction towards the light (w unused).
    light: vec4<f32>,
    radius: f32,
    // 0: speed |v|, 1: pressure p.
    color_by: u32,
    lo: f32,
    hi: f32,
    // Fluid particles below this height (the lost, parked below the grid) are not drawn,
    // nor those marked removed (x.w = 2: drained; iisph-gpu's LOST mark).
    hide_below: f32,
    // The water style's depth splats, in radii (crates/iisph-gpu's CameraUniform).
    depth_splat: f32,
    // kg/m^3, for the water style's spray.
    rest_density: f32,
    // The water style's thickness is drawn this many times coarser than the frame (2 in
    // 3D, 1 in 2D; crates/iisph-gpu's CameraUniform).
    thickness_down: f32,
};

@group(0) @binding(0) var<uniform> cam: Camera;

// The water style's uniform (water.wgsl, water_smooth.wgsl). Rust twin:
// iisph_gpu::water::WaterUniform.
struct Water {
    // 1 / proj[0][0], 1 / proj[1][1], image width and height (pixels).
    screen: vec4<f32>,
    // The world's up direction in view space; w: a 2D scene's particle plane's eye distance
    // (0 in 3D).
    up: vec4<f32>,
    // Filter sigma (m), pixels per metre at unit distance, narrow range (m), absorption
    // per metre of thickness.
    smoothing: vec4<f32>,
    // Largest filter radius (pixels), refraction shift (pixels per metre of thickness),
    // and proj[2][2], proj[3][2] (the depth buffer's value of an eye distance).
    limits: vec4<f32>,
};

// The compute passes that splat particles (water_splat.wgsl, spheres.wgsl). Rust twin:
// iisph_gpu::layout::SplatParams.
struct SplatParams {
    // Fluid particles, and workgroups along x of the 2D dispatch.
    n: u32,
    groups_x: u32,
    // The frame's size, and the water's thickness texels (the frame's over
    // thickness_down, rounded up).
    width: u32,
    height: u32,
    thickness_width: u32,
    thickness_height: u32,
    _pad: vec2<u32>,
};

// The depth buffer's value (0 near, 1 far) of the view-space point at depth z (< 0).
fn ndc_depth(z: f32) -> f32 {
    return (cam.proj[2][2] * z + cam.proj[3][2]) / -z;
}

// The view-space centre of a fluid particle at `x` for a splat, w = 1; w = 0 where it is
// not drawn: lost (below cam.hide_below, the grid's bottom), drained (x.w = 2, iisph-gpu's
// mark), or its centre behind the eye's near plane or past the far one.
fn splat_centre(x: vec4<f32>) -> vec4<f32> {
    if x.y < cam.hide_below || x.w == 2.0 {
        return vec4<f32>(0.0);
    }
    let c = (cam.view * vec4<f32>(x.xyz, 1.0)).xyz;
    let depth = ndc_depth(c.z);
    if -c.z <= 0.0 || depth < 0.0 || depth > 1.0 {
        return vec4<f32>(0.0);
    }
    return vec4<f32>(c, 1.0);
}

// The pixels of an image of `size` whose centres (in frame pixels, the frame `frame`
// pixels large: (i + 0.5) * scale) fall within the disc of `radius` about view point `c`
// seen from the eye: [lo, hi] inclusive, empty where hi < lo.
fn pixel_box(c: vec3<f32>, radius: f32, size: vec2<u32>, scale: f32, frame: vec2<f32>) -> vec4<i32> {
    let focal = vec2<f32>(cam.proj[0][0], cam.proj[1][1]);
    // Normalised device coordinates of the disc's extent, then frame pixels (y down).
    let ndc_lo = (c.xy - radius) / -c.z * focal;
    let ndc_hi = (c.xy + radius) / -c.z * focal;
    let fx = vec2<f32>(ndc_lo.x + 1.0, ndc_hi.x + 1.0) * 0.5 * frame.x;
    let fy = vec2<f32>(1.0 - ndc_hi.y, 1.0 - ndc_lo.y) * 0.5 * frame.y;
    let lo = vec2<i32>(ceil(vec2<f32>(fx.x, fy.x) / scale - 0.5));
    let hi = vec2<i32>(floor(vec2<f32>(fx.y, fy.y) / scale - 0.5));
    return vec4<i32>(max(lo, vec2<i32>(0)), min(hi, vec2<i32>(size) - 1));
}

// The uv (in radii) on the sphere of `radius` about view point `c` of the ray through
// frame position `f` (pixels of a frame `frame` large): where the ray meets the plane
// through the centre facing the camera, as the billboards' interpolation gives it.
fn uv_at(f: vec2<f32>, c: vec3<f32>, radius: f32, frame: vec2<f32>) -> vec2<f32> {
    let ndc = vec2<f32>(f.x / frame.x * 2.0 - 1.0, 1.0 - f.y / frame.y * 2.0);
    let ray = ndc / vec2<f32>(cam.proj[0][0], cam.proj[1][1]);
    return (ray * -c.z - c.xy) / radius;
}

// A particle whose pixel box holds more than BIG_PIXELS is walked by a whole workgroup,
// not by one thread (spheres.wgsl, water_splat.wgsl): that evens out the threads' work,
// and lavapipe (llvmpipe) ends an invocation's loops after 65 535 iterations in all.
const BIG_PIXELS: i32 = 4096;

// The pixels of box `b` (inclusive), at most 0.
fn box_pixels(b: vec4<i32>) -> i32 {
    return max(b.z - b.x + 1, 0) * max(b.w - b.y + 1, 0);
}

// Pixel `k` of box `b`, row by row.
fn box_pixel(b: vec4<i32>, k: i32) -> vec2<i32> {
    let w = b.z - b.x + 1;
    return vec2<i32>(b.x + k % w, b.y + k / w);
}

// The water style's splat buffers (water_splat.wgsl fills them, water.wgsl reads them):
// thickness in fixed point, THICKNESS_UNITS per particle radius (the prelude's), and the
// nearest surface's eye distance as a key that grows as the distance shrinks (0: no
// fluid), for atomicMax.

fn depth_key(eye_distance: f32) -> u32 {
    return 0xffffffffu - bitcast<u32>(eye_distance);
}

fn eye_distance_of(key: u32) -> f32 {
    return select(bitcast<f32>(0xffffffffu - key), 0.0, key == 0u);
}

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) uv: vec2<f32>,
    @location(1) centre: vec3<f32>,
    @location(2) color: vec3<f32>,
};

fn ramp(t: f32) -> vec3<f32> {
    let s = clamp(t, 0.0, 1.0);
    let blue = vec3<f32>(0.10, 0.25, 0.85);
    let cyan = vec3<f32>(0.15, 0.80, 0.95);
    let yellow = vec3<f32>(0.98, 0.90, 0.20);
    let red = vec3<f32>(0.90, 0.15, 0.10);
    if s < 1.0 / 3.0 {
        return mix(blue, cyan, 3.0 * s);
    }
    if s < 2.0 / 3.0 {
        return mix(cyan, yellow, 3.0 * s - 1.0);
    }
    return mix(yellow, red, 3.0 * s - 2.0);
}

// The triangle around the disc of `radius` about `x`, facing the camera: corners 0-2 of
// the triangle whose inscribed circle is the disc (uv = (-sqrt 3, -1), (sqrt 3, -1), (0, 2)).
// It has 30 % more area than the disc's square and half its triangles. On the H200 at 1M
// particles it took the spheres pass from 7.65 to 5.83 ms and the water frame from 28.8 to
// 23.7 ms (BENCHMARKS.md, "Where the water style's time goes").
fn billboard_of(corner: u32, x: vec3<f32>, color: vec3<f32>, radius: f32) -> VsOut {
    return billboard_at(corner, x, color, radius, 0.0);
}

// The same triangle moved `forward` towards the camera (view space +z), scaled about the
// eye so that it covers the same pixels (each pixel keeps its uv); at most half way to the
// eye.
fn billboard_at(corner: u32, x: vec3<f32>, color: vec3<f32>, radius: f32, forward: f32) -> VsOut {
    let uv = select(select(vec2<f32>(0.0, 2.0), vec2<f32>(1.7320508, -1.0), corner == 1u), vec2<f32>(-1.7320508, -1.0), corner == 0u);
    let centre = (cam.view * vec4<f32>(x, 1.0)).xyz;
    let distance = max(-centre.z, 1e-6);
    let shift = min(forward, 0.5 * distance);
    let corner_at = vec3<f32>((centre.xy + uv * radius) * (1.0 - shift / distance), centre.z + shift);
    var out: VsOut;
    out.clip = cam.proj * vec4<f32>(corner_at, 1.0);
    out.uv = uv;
    out.centre = centre;
    out.color = color;
    return out;
}

// A sphere impostor whose fragments write the depth of the sphere's surface: its triangle
// at the sphere's front, so that no fragment writes a depth nearer than the one the
// rasteriser gave it. The fragment stages say so (`@early_depth_test(greater_equal)`,
// conservative depth: stripped where the device lacks it), and the depth test can then
// drop the fragments behind what is already drawn before they run, as it does for
// surfaces that write no depth of their own. On the H200 at 1M particles the spheres pass
// then shades 15.5 M of the 70.7 M fragments it covers; its time did not move (8.3 ms),
// so shading was not what it waited on.
fn sphere_billboard(corner: u32, x: vec3<f32>, color: vec3<f32>, radius: f32) -> VsOut {
    return billboard_at(corner, x, color, radius, radius);
}

fn billboard(corner: u32, x: vec3<f32>, color: vec3<f32>) -> VsOut {
    return sphere_billboard(corner, x, color, cam.radius);
}

@vertex
fn vs_boundary(@builtin(vertex_index) corner: u32, @location(0) x: vec4<f32>) -> VsOut {
    return billboard(corner, x.xyz, vec3<f32>(0.55, 0.55, 0.58));
}

struct FsOut {
    @location(0) color: vec4<f32>,
    @builtin(frag_depth) depth: f32,
};

@fragment
@early_depth_test(greater_equal)
fn fs_sphere(in: VsOut) -> FsOut {
    let r2 = dot(in.uv, in.uv);
    if r2 > 1.0 {
        discard;
    }
    let normal = vec3<f32>(in.uv, sqrt(1.0 - r2));
    let surface = in.centre + normal * cam.radius;
    let clip = cam.proj * vec4<f32>(surface, 1.0);
    let diffuse = max(dot(normal, normalize(cam.light.xyz)), 0.0);
    var out: FsOut;
    out.color = vec4<f32>(in.color * (0.35 + 0.65 * diffuse), 1.0);
    out.depth = clip.z / clip.w;
    return out;
}

// The container: the floor, walls and obstacles as shaded triangles (crates/iisph-gpu's
// render.rs builds them from the scene's solid boxes), drawn before the particles when
// opaque and after them, blended, when translucent (the walls of a 3D scene).
struct SolidOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) normal: vec3<f32>,
    @location(1) color: vec4<f32>,
};

@vertex
fn vs_solid(@location(0) pos: vec3<f32>, @location(1) normal: vec3<f32>, @location(2) color: vec4<f32>) -> SolidOut {
    var o: SolidOut;
    o.clip = cam.proj * cam.view * vec4<f32>(pos, 1.0);
    o.normal = (cam.view * vec4<f32>(normal, 0.0)).xyz;
    o.color = color;
    return o;
}

fn solid_color(i: SolidOut) -> vec4<f32> {
    let shade = 0.45 + 0.55 * abs(dot(normalize(i.normal), normalize(cam.light.xyz)));
    return vec4<f32>(i.color.rgb * shade, i.color.a);
}

@fragment
fn fs_solid(i: SolidOut) -> @location(0) vec4<f32> {
    return solid_color(i);
}
