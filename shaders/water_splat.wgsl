// requires: billboard.wgsl
// Steps 1 and 2 of the water style (shaders/water.wgsl) as one compute pass: each thread
// takes one fluid particle, walks the pixels its spheres cover and adds its thickness and
// its nearest surface with atomics, in place of two instanced draws.
//
// Why compute: on the H200 at 1M particles the two draws took 6.8 and 5.25 ms of a 16.7 ms
// frame, and at a field of view of 120 degrees (17 times fewer fragments) still 2.7 and
// 2.2 ms. They waited on the rasteriser and the few graphics-capable units a GH100 chip has,
// not on the shading; a compute pass runs on every unit (BENCHMARKS.md, "Where the water
// style's time goes").
//
// What each pixel gets is what the draws gave it, with one difference: the depth is the
// nearest sphere surface itself (atomicMax of an inverted key), where the draws let the
// sphere with the nearest front plane win the whole pixel.
//
// 1. thickness: the chord along the pixel's ray of a sphere of radius thickness_spread()
//    about the particle, scaled to the particle's volume, summed in fixed point
//    (THICKNESS_UNITS per radius, from the prelude) at the thickness target's resolution (cam.thickness_down
//    times coarser than the frame); the spray's part of it (spray_of) in the second word.
//    A particle whose centre plane is behind the opaque scene at the frame pixel under the
//    texel adds nothing there;
// 2. depth: the eye distance of the sphere of cam.depth_splat radii's front surface, where
//    it is in front of the opaque scene, kept if nearer than what the pixel holds.
//
// A thread walks its particle's pixels, where they are at most BIG_PIXELS (billboard.wgsl);
// a larger one goes to a list that whole workgroups take (water_splat_big).
//
// A pixel's uv on a sphere is where its ray meets the plane through the sphere's centre
// facing the camera, in radii, as the billboards' interpolation gives it (billboard_at).

@group(0) @binding(1) var<uniform> splat: SplatParams;
@group(0) @binding(2) var<storage, read> x: array<vec4<f32>>;
// The density (the water style draws it in the pressure's slot), for the spray.
@group(0) @binding(3) var<storage, read> rho: array<f32>;
// The opaque scene's depth buffer after the opaque pass.
@group(0) @binding(4) var opaque: texture_depth_2d;
// Per frame pixel: 0 (no fluid) or depth_key of the nearest surface's eye distance.
@group(0) @binding(5) var<storage, read_write> depth_keys: array<atomic<u32>>;
// Per thickness texel: the thickness, then its spray part, in THICKNESS_UNITS per radius.
@group(0) @binding(6) var<storage, read_write> thickness_sum: array<atomic<u32>>;
// The particles covering more than BIG_PIXELS: their count, then their indices.
@group(0) @binding(7) var<storage, read_write> big: array<atomic<u32>>;

// Step 1: a sphere of radius THICKNESS_SPREAD r per particle (times cam.depth_splat: 1.25
// in 3D, 1.5 in 2D, whose field must be even across one layer), whose chords along the rays are
// scaled to add up to the particle's volume, (2 r)^3 (a spread wider than the particle,
// so touching particles give an even thickness, not one dot each). On a 2D square
// lattice the field is then 0.75-1.13 of a spacing inside and 0.27-0.30 half a spacing
// out from the edge (a spread of 2 r: 0.48-1.35 inside, which drew the lattice).
const THICKNESS_SPREAD: f32 = 2.0;

fn thickness_spread() -> f32 {
    return THICKNESS_SPREAD * cam.depth_splat * cam.radius;
}

// A particle's density below SPRAY_DENSITY_FULL of the rest density makes it spray in
// full, above SPRAY_DENSITY_NONE not at all. The density is a kernel-weighted count of
// its neighbours (fluid and boundary): Ihmsen et al. 2012 classify by the neighbour count
// (spray under 6 within the support), and the density reads the same without a count of
// its own. At h = 2 spacings in 3D an isolated particle reads 0.32 of the rest density, a
// chain of them 0.48, a single-layer sheet about 0.7, a block's face 0.85, its edge 0.72,
// its corner 0.6, the water against a wall or the floor 1 (the boundary counts). So a lone
// drop or a thread of them is spray and any water body's outline is not, however thin it
// looks along a grazing ray.
const SPRAY_DENSITY_FULL: f32 = 0.45;
const SPRAY_DENSITY_NONE: f32 = 0.6;

// How much of particle density `density` (kg/m^3; 0 for a flying particle) is spray.
fn spray_of(density: f32) -> f32 {
    return 1.0 - smoothstep(SPRAY_DENSITY_FULL, SPRAY_DENSITY_NONE, density / cam.rest_density);
}

// The opaque scene's depth at frame pixel `p` (clamped to the frame).
fn opaque_at(p: vec2<i32>) -> f32 {
    let q = clamp(p, vec2<i32>(0), vec2<i32>(i32(splat.width), i32(splat.height)) - 1);
    return textureLoad(opaque, q, 0);
}

fn frame_size() -> vec2<f32> {
    return vec2<f32>(f32(splat.width), f32(splat.height));
}

// Step 1's texels of the particle about view point `c`, and step 2's pixels.
fn thickness_box(c: vec3<f32>) -> vec4<i32> {
    let size = vec2<u32>(splat.thickness_width, splat.thickness_height);
    return pixel_box(c, thickness_spread(), size, cam.thickness_down, frame_size());
}

fn depth_box(c: vec3<f32>) -> vec4<i32> {
    return pixel_box(c, cam.depth_splat * cam.radius, vec2<u32>(splat.width, splat.height), 1.0, frame_size());
}

// Step 1 at texel `t` for particle `i` about view point `c`: the chord of its spread
// sphere there, behind the opaque scene at the frame pixel under the texel nothing.
fn add_thickness(i: u32, c: vec3<f32>, t: vec2<i32>) {
    let spread = thickness_spread();
    let f = (vec2<f32>(t) + 0.5) * cam.thickness_down;
    let uv = uv_at(f, c, spread, frame_size());
    let r2 = dot(uv, uv);
    // The depth of the plane through the centre facing the camera: the billboard's.
    if r2 > 1.0 || ndc_depth(c.z) >= opaque_at(vec2<i32>(f)) {
        return;
    }
    let volume = 8.0 * cam.radius * cam.radius * cam.radius;
    let thickness = 2.0 * spread * sqrt(1.0 - r2) * volume / (4.0 / 3.0 * 3.14159265 * spread * spread * spread);
    let units = THICKNESS_UNITS / cam.radius;
    let k = 2u * (u32(t.y) * splat.thickness_width + u32(t.x));
    atomicAdd(&thickness_sum[k], u32(thickness * units + 0.5));
    atomicAdd(&thickness_sum[k + 1u], u32(thickness * spray_of(rho[i]) * units + 0.5));
}

// Step 2 at pixel `q` for the particle about `c`: its sphere's front surface, kept if
// nearer than what the pixel holds and in front of the opaque scene.
fn keep_surface(c: vec3<f32>, q: vec2<i32>) {
    let radius = cam.depth_splat * cam.radius;
    let uv = uv_at(vec2<f32>(q) + 0.5, c, radius, frame_size());
    let r2 = dot(uv, uv);
    if r2 > 1.0 {
        return;
    }
    let z = c.z + sqrt(1.0 - r2) * radius;
    if ndc_depth(z) >= opaque_at(q) {
        return;
    }
    atomicMax(&depth_keys[u32(q.y) * splat.width + u32(q.x)], depth_key(-z));
}

// Both sums emptied before the splat, a thread per word (a dispatch in the splat's compute
// pass costs less than two buffer clears between passes).
@compute @workgroup_size(WORKGROUP_SIZE)
fn water_clear(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let k = gid.x + gid.y * groups.x * WORKGROUP_SIZE;
    if k < splat.width * splat.height {
        atomicStore(&depth_keys[k], 0u);
    }
    if k < 2u * splat.thickness_width * splat.thickness_height {
        atomicStore(&thickness_sum[k], 0u);
    }
    if k == 0u {
        atomicStore(&big[0], 0u);
    }
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn water_splat(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x + gid.y * splat.groups_x * WORKGROUP_SIZE;
    if i >= splat.n {
        return;
    }
    let centre = splat_centre(x[i]);
    if centre.w == 0.0 {
        return;
    }
    let c = centre.xyz;
    let tbox = thickness_box(c);
    let dbox = depth_box(c);
    if max(box_pixels(tbox), box_pixels(dbox)) > BIG_PIXELS {
        let slot = atomicAdd(&big[0], 1u);
        atomicStore(&big[1u + slot], i);
        return;
    }
    for (var ty = tbox.y; ty <= tbox.w; ty++) {
        for (var tx = tbox.x; tx <= tbox.z; tx++) {
            add_thickness(i, c, vec2<i32>(tx, ty));
        }
    }
    for (var py = dbox.y; py <= dbox.w; py++) {
        for (var px = dbox.x; px <= dbox.z; px++) {
            keep_surface(c, vec2<i32>(px, py));
        }
    }
}

// The particles covering more than BIG_PIXELS, a workgroup each (BIG_GROUPS of them take
// every BIG_GROUPS-th of the list).
@compute @workgroup_size(WORKGROUP_SIZE)
fn water_splat_big(@builtin(workgroup_id) group: vec3<u32>, @builtin(local_invocation_index) lane: u32) {
    let count = atomicLoad(&big[0]);
    for (var e = group.x; e < count; e += BIG_GROUPS) {
        let i = atomicLoad(&big[1u + e]);
        let c = splat_centre(x[i]).xyz;
        let tbox = thickness_box(c);
    let dbox = depth_box(c);
        for (var k = i32(lane); k < box_pixels(tbox); k += i32(WORKGROUP_SIZE)) {
            add_thickness(i, c, box_pixel(tbox, k));
        }
        for (var k = i32(lane); k < box_pixels(dbox); k += i32(WORKGROUP_SIZE)) {
            keep_surface(c, box_pixel(dbox, k));
        }
    }
}
