// requires: billboard.wgsl
// The spheres style in compute (the fluid; the container and the boundary particles are
// still drawn, by billboard.wgsl, into the opaque scene first): a visibility buffer.
//
// 1. spheres_clear: every pixel empty;
// 2. spheres_depth: a thread per particle walks the pixels its sphere covers and keeps the
//    nearest surface in front of the opaque scene (atomicMax of depth_key);
// 3. spheres_id: the same walk again (the big particles': spheres_depth_big and
//    spheres_id_big after each); where its surface is the pixel's nearest, the
//    particle writes its index (the lowest of equal ones, as the draws' depth test kept
//    the first drawn);
// 4. spheres_shade: a thread per pixel shades its particle as fs_sphere did (the colour
//    ramp of its speed or pressure, one directional light) over the opaque scene, and
//    writes its surface's depth for the translucent walls (frame.wgsl).
//
// A thread walks its particle's pixels, where they are at most BIG_PIXELS; a larger one (a
// close-up) goes to a list that BIG_GROUPS whole workgroups take one particle at a time
// (spheres_depth_big, spheres_id_big). Besides evening out the threads' work, that keeps
// every invocation's loops short: lavapipe (llvmpipe) ends them after 65 535 iterations in
// all, and drew such particles only in their top rows (NVIDIA's driver drew them whole).
//
// Why: on an H100 at 1M particles the instanced draw took 5.83 ms at 1920 x 1080, and 5.1
// at a field of view of 120 degrees with 17 times fewer fragments: it waited on the
// graphics-capable units, few on a GH100 chip, as the water style's draws did
// (BENCHMARKS.md, "The water style in compute").

@group(0) @binding(1) var<uniform> splat: SplatParams;
@group(0) @binding(2) var<storage, read> x: array<vec4<f32>>;
// Packed vectors, three f32s each.
@group(0) @binding(3) var<storage, read> v: array<f32>;
// The pressure, or the derived field the CPU put in its place.
@group(0) @binding(4) var<storage, read> p: array<f32>;
@group(0) @binding(5) var opaque: texture_depth_2d;
// Per pixel: depth_key of the nearest surface (0: none), then its particle (!0: none).
@group(0) @binding(6) var<storage, read_write> depth_keys: array<atomic<u32>>;
@group(0) @binding(7) var<storage, read_write> ids: array<atomic<u32>>;
// The opaque scene (alpha 0 where nothing is), the frame drawn, and the depth buffer's
// value of the fluid's surface at each pixel (1: none).
@group(0) @binding(8) var scene: texture_2d<f32>;
@group(0) @binding(9) var frame: texture_storage_2d<rgba8unorm, write>;
@group(0) @binding(10) var<storage, read_write> surface_depth: array<f32>;
// The particles covering more than BIG_PIXELS: their count, then their indices.
@group(0) @binding(11) var<storage, read_write> big: array<atomic<u32>>;


const NO_PARTICLE: u32 = 0xffffffffu;

fn frame_size() -> vec2<f32> {
    return vec2<f32>(f32(splat.width), f32(splat.height));
}

// The key of the sphere about view point `c` at pixel `q`: 0 outside its disc or behind
// the opaque scene.
fn sphere_key(c: vec3<f32>, q: vec2<i32>) -> u32 {
    let uv = uv_at(vec2<f32>(q) + 0.5, c, cam.radius, frame_size());
    let r2 = dot(uv, uv);
    if r2 > 1.0 {
        return 0u;
    }
    let z = c.z + sqrt(1.0 - r2) * cam.radius;
    if ndc_depth(z) >= textureLoad(opaque, q, 0) {
        return 0u;
    }
    return depth_key(-z);
}

// The particle of thread `gid` and its splat centre (w = 0: none or not drawn).
fn particle_of(gid: vec3<u32>) -> vec4<f32> {
    let i = gid.x + gid.y * splat.groups_x * WORKGROUP_SIZE;
    if i >= splat.n {
        return vec4<f32>(0.0);
    }
    return splat_centre(x[i]);
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn spheres_clear(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let k = gid.x + gid.y * groups.x * WORKGROUP_SIZE;
    if k < splat.width * splat.height {
        atomicStore(&depth_keys[k], 0u);
        atomicStore(&ids[k], NO_PARTICLE);
    }
    if k == 0u {
        atomicStore(&big[0], 0u);
    }
}

fn sphere_box(c: vec3<f32>) -> vec4<i32> {
    return pixel_box(c, cam.radius, vec2<u32>(splat.width, splat.height), 1.0, frame_size());
}

// The nearest surface at pixel `q` from the sphere about `c`.
fn keep_nearest(c: vec3<f32>, q: vec2<i32>) {
    let key = sphere_key(c, q);
    if key != 0u {
        atomicMax(&depth_keys[u32(q.y) * splat.width + u32(q.x)], key);
    }
}

// Particle `i` at pixel `q`, if its surface about `c` is the nearest there.
fn claim(i: u32, c: vec3<f32>, q: vec2<i32>) {
    let k = u32(q.y) * splat.width + u32(q.x);
    let key = sphere_key(c, q);
    if key != 0u && key == atomicLoad(&depth_keys[k]) {
        atomicMin(&ids[k], i);
    }
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn spheres_depth(@builtin(global_invocation_id) gid: vec3<u32>) {
    let c = particle_of(gid);
    if c.w == 0.0 {
        return;
    }
    let b = sphere_box(c.xyz);
    if box_pixels(b) > BIG_PIXELS {
        let slot = atomicAdd(&big[0], 1u);
        atomicStore(&big[1u + slot], gid.x + gid.y * splat.groups_x * WORKGROUP_SIZE);
        return;
    }
    for (var qy = b.y; qy <= b.w; qy++) {
        for (var qx = b.x; qx <= b.z; qx++) {
            keep_nearest(c.xyz, vec2<i32>(qx, qy));
        }
    }
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn spheres_depth_big(@builtin(workgroup_id) group: vec3<u32>, @builtin(local_invocation_index) lane: u32) {
    let count = atomicLoad(&big[0]);
    for (var e = group.x; e < count; e += BIG_GROUPS) {
        let c = splat_centre(x[atomicLoad(&big[1u + e])]).xyz;
        let b = sphere_box(c);
        for (var k = i32(lane); k < box_pixels(b); k += i32(WORKGROUP_SIZE)) {
            keep_nearest(c, box_pixel(b, k));
        }
    }
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn spheres_id(@builtin(global_invocation_id) gid: vec3<u32>) {
    let c = particle_of(gid);
    if c.w == 0.0 {
        return;
    }
    let i = gid.x + gid.y * splat.groups_x * WORKGROUP_SIZE;
    let b = sphere_box(c.xyz);
    if box_pixels(b) > BIG_PIXELS {
        return;
    }
    for (var qy = b.y; qy <= b.w; qy++) {
        for (var qx = b.x; qx <= b.z; qx++) {
            claim(i, c.xyz, vec2<i32>(qx, qy));
        }
    }
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn spheres_id_big(@builtin(workgroup_id) group: vec3<u32>, @builtin(local_invocation_index) lane: u32) {
    let count = atomicLoad(&big[0]);
    for (var e = group.x; e < count; e += BIG_GROUPS) {
        let i = atomicLoad(&big[1u + e]);
        let c = splat_centre(x[i]).xyz;
        let b = sphere_box(c);
        for (var k = i32(lane); k < box_pixels(b); k += i32(WORKGROUP_SIZE)) {
            claim(i, c, box_pixel(b, k));
        }
    }
}

@compute @workgroup_size(WATER_TILE, WATER_TILE)
fn spheres_shade(@builtin(global_invocation_id) gid: vec3<u32>) {
    if gid.x >= splat.width || gid.y >= splat.height {
        return;
    }
    let q = vec2<i32>(gid.xy);
    let k = gid.y * splat.width + gid.x;
    let i = atomicLoad(&ids[k]);
    if i == NO_PARTICLE {
        let behind = textureLoad(scene, q, 0);
        textureStore(frame, q, vec4<f32>(select(BACKGROUND, behind.rgb, behind.a > 0.0), 1.0));
        surface_depth[k] = 1.0;
        return;
    }
    let c = splat_centre(x[i]).xyz;
    let uv = uv_at(vec2<f32>(q) + 0.5, c, cam.radius, frame_size());
    let normal = vec3<f32>(uv, sqrt(max(1.0 - dot(uv, uv), 0.0)));
    var value = length(vec3<f32>(v[3u * i], v[3u * i + 1u], v[3u * i + 2u]));
    if cam.color_by == 1u {
        value = p[i];
    }
    let color = ramp((value - cam.lo) / max(cam.hi - cam.lo, 1e-20));
    let diffuse = max(dot(normal, normalize(cam.light.xyz)), 0.0);
    textureStore(frame, q, vec4<f32>(color * (0.35 + 0.65 * diffuse), 1.0));
    surface_depth[k] = ndc_depth(c.z + normal.z * cam.radius);
}
