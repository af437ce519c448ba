// requires: billboard.wgsl
// Step 3 of the water style (shaders/water.wgsl) in compute, a thread per pixel: the
// splat's depth keys turned into eye distances in place (water_resolve_depth), then the
// narrow-range filter along x and along y, run twice (SMOOTHING_ITERATIONS), between
// buffers of one f32 per pixel, row by row. As full-screen draws on the H200 the four
// passes took 2.4 ms at 1920 x 1080, waiting on the few graphics-capable units a GH100
// chip has, as the splats did (water_splat.wgsl).

@group(0) @binding(1) var<uniform> water: Water;
@group(0) @binding(2) var<storage, read> depth_in: array<f32>;
@group(0) @binding(3) var<storage, read_write> depth_out: array<u32>;

fn depth_at(p: vec2<i32>) -> f32 {
    let size = vec2<i32>(water.screen.zw);
    if any(p < vec2<i32>(0)) || any(p >= size) {
        return 0.0;
    }
    return depth_in[p.y * size.x + p.x];
}

// Step 3: the narrow-range filter along `dir` at pixel `p`. The range is taken about the
// plane through the centre with the depth's slope over the filter's width (from the
// samples at both ends, where both are fluid), not about the centre's depth: a surface
// seen at a grazing angle changes depth by more than the range within the filter, and a
// flat range would cut it into terraces.
fn narrow_range(p: vec2<i32>, dir: vec2<i32>) -> f32 {
    let z0 = depth_at(p);
    if z0 <= 0.0 {
        return 0.0;
    }
    let sigma = water.smoothing.x * water.smoothing.y / z0;
    let radius = i32(min(ceil(2.0 * sigma), water.limits.x));
    if radius < 1 {
        return z0;
    }
    let mu = water.smoothing.z;
    let ends = vec2<f32>(depth_at(p + radius * dir), depth_at(p - radius * dir));
    var slope = 0.0;
    if all(ends > vec2<f32>(0.0)) && abs(ends.x - ends.y) < 2.0 * mu * f32(radius) {
        slope = (ends.x - ends.y) / (2.0 * f32(radius));
    }
    var sum = 0.0;
    var weights = 0.0;
    for (var k = -radius; k <= radius; k++) {
        let expected = z0 + slope * f32(k);
        var z = depth_at(p + k * dir);
        if z <= 0.0 || z > expected + mu {
            continue;
        }
        z = max(z, expected - mu);
        let w = exp(-f32(k * k) / (2.0 * sigma * sigma));
        sum += w * z;
        weights += w;
    }
    return sum / weights;
}

// The pixel of thread `gid`, or (-1, -1) past the image's edge.
fn pixel_of(gid: vec3<u32>) -> vec2<i32> {
    let p = vec2<i32>(gid.xy);
    return select(vec2<i32>(-1), p, all(p < vec2<i32>(water.screen.zw)));
}

// The splat's keys (depth_out, water_splat.wgsl's depth_keys) as eye distances (f32 bits).
@compute @workgroup_size(WATER_TILE, WATER_TILE)
fn water_resolve_depth(@builtin(global_invocation_id) gid: vec3<u32>) {
    let p = pixel_of(gid);
    if p.x >= 0 {
        let k = u32(p.y) * u32(water.screen.z) + u32(p.x);
        depth_out[k] = bitcast<u32>(eye_distance_of(depth_out[k]));
    }
}

@compute @workgroup_size(WATER_TILE, WATER_TILE)
fn water_smooth_x(@builtin(global_invocation_id) gid: vec3<u32>) {
    let p = pixel_of(gid);
    if p.x >= 0 {
        depth_out[u32(p.y) * u32(water.screen.z) + u32(p.x)] = bitcast<u32>(narrow_range(p, vec2<i32>(1, 0)));
    }
}

@compute @workgroup_size(WATER_TILE, WATER_TILE)
fn water_smooth_y(@builtin(global_invocation_id) gid: vec3<u32>) {
    let p = pixel_of(gid);
    if p.x >= 0 {
        depth_out[u32(p.y) * u32(water.screen.z) + u32(p.x)] = bitcast<u32>(narrow_range(p, vec2<i32>(0, 1)));
    }
}
