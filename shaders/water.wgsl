// requires: billboard.wgsl
// The water style: screen-space fluid rendering (van der Laan, Green and Sainz 2009) from
// the solver's particle buffers (crates/iisph-gpu's water.rs runs the passes):
//
// 1. thickness: every particle adds the chord along the view ray of a sphere twice its
//    radius, scaled to the particle's volume, behind the opaque container's depth: metres
//    of water along the ray, and in g the part of them from spray particles (by density,
//    spray_of). In 3D at half the frame's resolution, read back bilinearly;
// 2. depth: the nearest sphere surface's eye distance (0: no fluid; spheres of 1.5 radii
//    in a 2D scene, whose one layer of discs would leave gaps). Steps 1 and 2 are one
//    compute pass (water_splat.wgsl) into storage buffers, which the later steps read;
// 3. smoothing: the narrow-range filter of Truong and Yuksel 2018, separated into a pass
//    along x and one along y, run twice: a Gaussian of the eye depth whose samples behind
//    the centre by more than the range are left out (another surface) and those in front
//    of it by more are clamped to the range (a near edge does not pull a far surface
//    forward), so silhouettes stay sharp while the bumps of the spheres go. The range is
//    taken about the plane of the local depth slope (ours, not the paper's: a surface at
//    a grazing angle would otherwise come out in terraces). In compute
//    (water_smooth.wgsl), into a buffer of eye distances;
// 4. composite: normals from the smoothed depth (the one-sided difference of smaller
//    depth change, so edges do not average two surfaces), then Fresnel (Schlick, F0 =
//    0.02) between a sky reflected in the surface and what is behind, seen through the
//    water displaced by the normal (refraction-like) and tinted by Beer-Lambert
//    absorption over the thickness (behind: the opaque scene, or the sky along the
//    refracted ray where there is none), plus a Blinn-Phong highlight of the light. In
//    compute (water_composite), into the renderer's frame (or an image then drawn into
//    another view), with the smoothed surface's depth, which the translucent walls are
//    tested against (frame.wgsl).
//
// A 2D scene (water.up.w > 0) is one layer of particles in a plane facing the camera: a
// sheet of water, not a surface in depth. Its composite takes the thickness of step 1 as
// a field (the splats' sum: one spacing deep inside the water, half that at its edge,
// by the kernel's symmetry) and draws the iso-line at FIELD_EDGE of it, blended over
// FIELD_BLEND of the field, instead of the spheres' depth: a smooth outline, no hole where a
// particle is missing, an isolated particle as a drop of its own size. Inside, the sheet
// is flat and evenly tinted; the field's gradient, clamped at FIELD_RIM, tilts the normal
// near the outline only, which gives the edge a rounded rim in the Fresnel reflection.

// Step 4 in compute, a thread per pixel (water_composite): on the H200 the full-screen draw
// took 1.0 ms at 1920 x 1080, half the frame once the splats and the smoothing ran in
// compute.
@group(0) @binding(1) var<uniform> water: Water;
// The smoothed eye depth (water_smooth.wgsl), row by row.
@group(0) @binding(2) var<storage, read> depth_in: array<f32>;
// The splat's thickness sums (water_splat.wgsl), two words a texel, its rows
// thickness_size().x texels long.
@group(0) @binding(3) var<storage, read> thickness_sum: array<u32>;
// The opaque scene (container, boundary particles) drawn before the water, RGBA8; alpha 0
// where nothing is.
@group(0) @binding(4) var scene: texture_2d<f32>;
// What this pass draws: the frame (the renderer's own, or an image drawn into another
// view after), and the depth buffer's value of the water's surface at each pixel (1:
// none), which the translucent walls drawn next are tested against (frame.wgsl).
@group(0) @binding(5) var composed: texture_storage_2d<rgba8unorm, write>;
@group(0) @binding(6) var<storage, read_write> surface_depth: array<f32>;

// The opaque scene at pixel `p` (clamped to the image).
fn scene_at(p: vec2<i32>) -> vec4<f32> {
    let size = vec2<i32>(water.screen.zw);
    return textureLoad(scene, clamp(p, vec2<i32>(0), size - 1), 0);
}

fn depth_at(p: vec2<i32>) -> f32 {
    let size = vec2<i32>(water.screen.zw);
    if any(p < vec2<i32>(0)) || any(p >= size) {
        return 0.0;
    }
    return depth_in[p.y * size.x + p.x];
}

// The view-space point seen at pixel `p` at eye distance `z`.
fn view_point(p: vec2<i32>, z: f32) -> vec3<f32> {
    let ndc = vec2<f32>((f32(p.x) + 0.5) / water.screen.z * 2.0 - 1.0, 1.0 - (f32(p.y) + 0.5) / water.screen.w * 2.0);
    return vec3<f32>(ndc.x * z * water.screen.x, ndc.y * z * water.screen.y, -z);
}

// The surface's tangent along `d` at `p` (view point `c`): the one-sided difference with
// the smaller depth change, the other side where one has no fluid.
fn tangent(p: vec2<i32>, c: vec3<f32>, d: vec2<i32>) -> vec3<f32> {
    let zf = depth_at(p + d);
    let zb = depth_at(p - d);
    let forward = view_point(p + d, zf) - c;
    let backward = c - view_point(p - d, zb);
    if zb <= 0.0 || (zf > 0.0 && abs(forward.z) < abs(backward.z)) {
        if zf <= 0.0 {
            return vec3<f32>(f32(d.x), -f32(d.y), 0.0);
        }
        return forward;
    }
    return backward;
}

fn sky(dir: vec3<f32>) -> vec3<f32> {
    let s = dot(dir, water.up.xyz);
    let horizon = vec3<f32>(0.78, 0.84, 0.90);
    if s >= 0.0 {
        return mix(horizon, vec3<f32>(0.30, 0.50, 0.80), sqrt(s));
    }
    return mix(horizon, vec3<f32>(0.28, 0.27, 0.25), min(-4.0 * s, 1.0));
}

// A pixel's colour and the depth buffer's value of the water's surface there (1: none).
struct Composite {
    color: vec3<f32>,
    depth: f32,
};


// The 2D field's outline, the width of its blend, and where the rim's slope ends, as
// fractions of the full field (one spacing, 2 r). The outline lies about 0.7 spacings out
// from the water's edge (0.2 beyond the spheres' outline); an isolated particle's field
// peaks at 0.21, so it shows as a drop of about its own radius. The rim ends below the
// field's least value inside (0.75).
const FIELD_EDGE: f32 = 0.2;
const FIELD_BLEND: f32 = 0.05;
const FIELD_RIM: f32 = 0.5;

// The thickness texels: the frame's size over cam.thickness_down, rounded up.
fn thickness_size() -> vec2<i32> {
    return vec2<i32>(ceil(water.screen.zw / cam.thickness_down));
}

// Texel `q` of the thickness (clamped to the texels): metres of water along the ray, and
// the spray's part of them.
fn thickness_texel(q: vec2<i32>) -> vec2<f32> {
    let size = thickness_size();
    let c = clamp(q, vec2<i32>(0), size - 1);
    let k = 2 * (c.y * size.x + c.x);
    return vec2<f32>(f32(thickness_sum[k]), f32(thickness_sum[k + 1])) * (cam.radius / THICKNESS_UNITS);
}

// The thickness (step 1) at frame pixel `p`: splatted cam.thickness_down times coarser,
// read between its four nearest texels (bilinear).
fn splats_at(p: vec2<i32>) -> vec2<f32> {
    let down = cam.thickness_down;
    if down <= 1.0 {
        return thickness_texel(p);
    }
    let q = (vec2<f32>(p) + 0.5) / down - 0.5;
    let q0 = vec2<i32>(floor(q));
    let f = q - floor(q);
    let t00 = thickness_texel(q0);
    let t10 = thickness_texel(q0 + vec2<i32>(1, 0));
    let t01 = thickness_texel(q0 + vec2<i32>(0, 1));
    let t11 = thickness_texel(q0 + vec2<i32>(1, 1));
    return mix(mix(t00, t10, f.x), mix(t01, t11, f.x), f.y);
}

// The 2D field at `p` (splatted at the frame's resolution), a fraction of the full (0
// outside the image).
fn field_at(p: vec2<i32>) -> f32 {
    if any(p < vec2<i32>(0)) || any(p >= thickness_size()) {
        return 0.0;
    }
    return thickness_texel(p).x / (2.0 * cam.radius);
}

fn rim_at(p: vec2<i32>) -> f32 {
    return min(field_at(p), FIELD_RIM);
}

// What the water shows at view point `c` with normal `n` through `thickness` metres, over
// `scene` (the opaque scene behind, alpha 0 where nothing is) seen displaced at pixel `p`.
fn shade(p: vec2<i32>, c: vec3<f32>, n_in: vec3<f32>, thickness: f32) -> vec3<f32> {
    var n = n_in;
    let v = normalize(-c);
    if dot(n, v) < 0.0 {
        n = -n;
    }
    // The scene behind, shifted along the normal by the thickness, tinted by absorption.
    let shift = vec2<i32>(vec2<f32>(n.x, -n.y) * thickness * water.limits.y);
    let seen = scene_at(p + shift);
    // Where nothing opaque is behind (alpha 0: the scene image's clear value), the sky
    // along the refracted ray: water seen against the open background still shows.
    let behind = select(sky(refract(-v, n, 1.0 / 1.33)), seen.rgb, seen.a > 0.0);
    let transmitted = exp(-thickness * water.smoothing.w * vec3<f32>(1.0, 0.42, 0.24));
    let deep = vec3<f32>(0.05, 0.28, 0.48);
    let refracted = behind * transmitted + deep * (1.0 - transmitted);
    let fresnel = 0.02 + 0.98 * pow(1.0 - max(dot(n, v), 0.0), 5.0);
    let reflected = sky(reflect(-v, n));
    let l = normalize(cam.light.xyz);
    let highlight = 0.9 * pow(max(dot(n, normalize(l + v)), 0.0), 160.0);
    return mix(refracted, reflected, fresnel) + vec3<f32>(highlight);
}

// The opaque scene at `p`, or the frame's clear colour over the open background (alpha 0),
// with no water.
fn no_water(p: vec2<i32>) -> Composite {
    let behind = scene_at(p);
    return Composite(select(BACKGROUND, behind.rgb, behind.a > 0.0), 1.0);
}

// The depth buffer's value of eye distance `z`.
fn buffer_depth(z: f32) -> f32 {
    return (water.limits.w - water.limits.z * z) / z;
}

// The 2D composite (see the top): the sheet at the particles' plane, water.up.w from the
// eye.
fn composite_planar(p: vec2<i32>) -> Composite {
    let f = field_at(p);
    if f < FIELD_EDGE {
        return no_water(p);
    }
    let z = water.up.w;
    let c = view_point(p, z);
    // The rim's slope per pixel, scaled so that it tilts the normal by about 60 degrees
    // (tan 1.7) where the field rises from FIELD_EDGE to FIELD_RIM, over about 0.7
    // spacings (`width` pixels a spacing).
    let width = 2.0 * cam.radius * water.smoothing.y / z;
    let g = 0.5 * vec2<f32>(rim_at(p + vec2<i32>(1, 0)) - rim_at(p - vec2<i32>(1, 0)), rim_at(p + vec2<i32>(0, 1)) - rim_at(p - vec2<i32>(0, 1)));
    let k = 1.7 * 0.7 * width / (FIELD_RIM - FIELD_EDGE);
    let n = normalize(vec3<f32>(-k * g.x, k * g.y, 1.0));
    let color = shade(p, c, n, 2.0 * cam.radius);
    // The outline blended over the scene behind it (or the clear colour), across
    // FIELD_BLEND of the field.
    let a = smoothstep(FIELD_EDGE, FIELD_EDGE + FIELD_BLEND, f);
    return Composite(mix(no_water(p).color, color, a), buffer_depth(z));
}

// Step 4 at pixel `p`: the water's colour and its smoothed surface's depth where there is
// fluid; elsewhere the opaque scene.
fn composite(p: vec2<i32>) -> Composite {
    if water.up.w > 0.0 {
        return composite_planar(p);
    }
    let z = depth_at(p);
    if z <= 0.0 {
        return no_water(p);
    }
    let c = view_point(p, z);
    let n = normalize(cross(tangent(p, c, vec2<i32>(1, 0)), tangent(p, c, vec2<i32>(0, 1))));
    let splats = splats_at(p);
    let thickness = splats.r;
    // Spray: the part of the water along the ray that spray particles (spray_of) put
    // there is drawn white, not as tiny, dark balls of deep water. Until 2026-12-24 this
    // was where the water was thinner than 0.35-0.75 spacings, which also whitened every
    // grazing outline: the water's contact with the floor and the top of a tank.
    let spray = clamp(splats.g / max(thickness, 1e-12), 0.0, 1.0);
    return Composite(mix(shade(p, c, n, thickness), vec3<f32>(0.88, 0.92, 0.96), 0.85 * spray), buffer_depth(z));
}

@compute @workgroup_size(WATER_TILE, WATER_TILE)
fn water_composite(@builtin(global_invocation_id) gid: vec3<u32>) {
    let size = vec2<u32>(water.screen.zw);
    if any(gid.xy >= size) {
        return;
    }
    let out = composite(vec2<i32>(gid.xy));
    textureStore(composed, gid.xy, vec4<f32>(out.color, 1.0));
    surface_depth[gid.y * size.x + gid.x] = out.depth;
}
