// requires: common.wgsl
// `neighbour_search` on the GPU (sim.rs): `compute_keys` writes each particle's sort key
// (iisph_core::sim::sort_key: its cell, FLYING_KEY outside the grid, LOST_KEY below it)
// and its index for the radix sort, and counts the flying, the lost and those outside
// the box; `reorder` gathers the persistent fields into the sorted order and marks the
// flying with x.w = 1 and the lost with x.w = 2 (and v = 0: they stop where they are).

@group(0) @binding(8) var<storage, read_write> keys: array<u32>;
@group(0) @binding(9) var<storage, read_write> order: array<u32>;
// The unsorted copies the gather reads.
@group(0) @binding(10) var<storage, read> x_old: array<vec4<f32>>;
@group(0) @binding(11) var<storage, read> v_old: array<vec4<f32>>;
@group(0) @binding(12) var<storage, read> p_old: array<f32>;
@group(0) @binding(13) var<storage, read> id_old: array<u32>;
// The sorted fields.
@group(0) @binding(14) var<storage, read_write> x_sorted: array<vec4<f32>>;
@group(0) @binding(15) var<storage, read_write> v_sorted: array<vec4<f32>>;
@group(0) @binding(16) var<storage, read_write> p_sorted: array<f32>;
@group(0) @binding(17) var<storage, read_write> id_sorted: array<u32>;
@group(0) @binding(18) var<storage, read_write> events: array<atomic<u32>>;

const FLYING_KEY: u32 = 0xfffffffeu;
const LOST_KEY: u32 = 0xffffffffu;

@compute @workgroup_size(256)
fn compute_keys(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = invocation(gid);
    if (i >= params.n_fluid) {
        return;
    }
    let p = x_old[i].xyz;
    var key = FLYING_KEY;
    let c = cell_coords(p);
    if (p.y < params.origin.y) {
        key = LOST_KEY;
        atomicAdd(&events[STAT_LOST], 1u);
    } else if (finite3(p) && all(c >= vec3<i32>(0)) && all(c < vec3<i32>(params.dims))) {
        key = spread[u32(c.x)] | spread[params.dims.x + u32(c.y)] | spread[params.dims.x + params.dims.y + u32(c.z)];
    } else {
        atomicAdd(&events[STAT_FLYING], 1u);
    }
    if (key != LOST_KEY && !(all(p >= params.box_min) && all(p <= params.box_max))) {
        atomicAdd(&events[STAT_OUTSIDE], 1u);
    }
    keys[i] = key;
    order[i] = i;
}

@compute @workgroup_size(256)
fn reorder(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = invocation(gid);
    if (i >= params.n_fluid) {
        return;
    }
    let src = order[i];
    var p = x_old[src];
    var v = v_old[src];
    p.w = 0.0;
    if (keys[i] == FLYING_KEY) {
        p.w = FLYING;
    } else if (keys[i] == LOST_KEY) {
        p.w = LOST;
        v = vec4<f32>(0.0);
    }
    x_sorted[i] = p;
    v_sorted[i] = v;
    p_sorted[i] = p_old[src];
    id_sorted[i] = id_old[src];
}
