// requires: common.wgsl
// `neighbour_search` on the GPU (sim.rs): `compute_keys` writes each particle's sort key
// (iisph_core::sim::sort_key: its cell, FLYING_KEY outside the grid, LOST_KEY below it,
// DRAINED_KEY in a drain; UNBORN_KEY from n_born on) and its index for the radix sort,
// and counts the flying, the lost, the drained and those outside the box; `reorder`
// gathers the persistent fields from their unsorted copies (x_new and v_new from
// integrate, p_next and id_unsorted copied from p and id) into the sorted order, and marks
// the flying with x.w = FLYING and the removed (drained, lost, unborn) with x.w = LOST
// (and v = 0: they stop where they are).

@group(0) @binding(2) var<storage, read_write> keys: array<u32>;
@group(0) @binding(3) var<storage, read_write> values: array<u32>;
@group(0) @binding(4) var<storage, read> x_new: array<Packed3>;
@group(0) @binding(5) var<storage, read> v_new: array<Packed3>;
@group(0) @binding(6) var<storage, read> p_next: array<f32>;
@group(0) @binding(7) var<storage, read> id_unsorted: array<u32>;
@group(0) @binding(8) var<storage, read_write> x: array<vec4<f32>>;
@group(0) @binding(9) var<storage, read_write> v: array<Packed3>;
@group(0) @binding(10) var<storage, read_write> p: array<f32>;
@group(0) @binding(11) var<storage, read_write> id: array<u32>;
@group(0) @binding(12) var<storage, read_write> stats: array<atomic<u32>>;

// Whether `q` is inside one of the drains (Flow::drains).
fn in_drain(q: vec3<f32>) -> bool {
    for (var k = 0u; k < params.n_drains; k++) {
        if (all(q >= params.drains[2u * k].xyz) && all(q <= params.drains[2u * k + 1u].xyz)) {
            return true;
        }
    }
    return false;
}

// In the walls' cores (iisph_core::scene::BreachZone::holds).
fn in_breach(q: vec3<f32>) -> bool {
    let inner = all(q >= params.breach[0].xyz) && all(q <= params.breach[1].xyz);
    let outer = all(q >= params.breach[2].xyz) && all(q <= params.breach[3].xyz);
    return outer && !inner;
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn compute_keys(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = invocation(gid);
    if (i >= params.n_fluid) {
        return;
    }
    let q = unpack3(x_new[i]);
    // Its cell's key if it is in the grid (cell_coords of a NaN is some cell: unused).
    let cell = cell_key(cell_coords(q));
    var key = FLYING_KEY;
    if (i >= params.n_born) {
        key = UNBORN_KEY;
    } else if (q.y < params.origin.y) {
        key = LOST_KEY;
        atomicAdd(&stats[STAT_LOST], 1u);
    } else if (in_drain(q)) {
        key = DRAINED_KEY;
        atomicAdd(&stats[STAT_DRAINED], 1u);
    } else if (finite3(q) && cell != INVALID_KEY) {
        key = cell;
    } else {
        atomicAdd(&stats[STAT_FLYING], 1u);
    }
    if (key < DRAINED_KEY && !(all(q >= params.box_min) && all(q <= params.box_max))) {
        atomicAdd(&stats[STAT_OUTSIDE], 1u);
    }
    if (key < DRAINED_KEY && in_breach(q)) {
        atomicAdd(&stats[STAT_BREACHED], 1u);
    }
    keys[i] = key;
    values[i] = i;
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn reorder(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = invocation(gid);
    if (i >= params.n_fluid) {
        return;
    }
    let src = values[i];
    var mark = 0.0;
    var u = unpack3(v_new[src]);
    if (keys[i] == FLYING_KEY) {
        mark = FLYING;
    } else if (keys[i] >= DRAINED_KEY) {
        mark = LOST;
        u = vec3<f32>(0.0);
    }
    x[i] = vec4<f32>(unpack3(x_new[src]), mark);
    v[i] = pack3(u);
    p[i] = p_next[values[i]];
    id[i] = id_unsorted[values[i]];
}
