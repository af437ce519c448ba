// requires: common.wgsl
// The neighbour walk of every pass that sums over neighbours (grid.rs
// `for_each_neighbour`), written once: the 27 cells around x_i (z slowest, x fastest, as
// the CPU's neighbour lists are ordered), in each cell its fluid particles j with
// |x_i - x_j| < h, then its boundary particles b within h.
//
// WGSL has no closures, so a pass that asks for this file (`// requires: neighbours.wgsl`)
// defines what is done with each neighbour:
//   struct Sums { ... }   what the pass's sums need of particle i, and the sums
//   fn fluid_neighbour(s: ptr<function, Sums>, j: u32, r: vec3<f32>)
//   fn boundary_neighbour(s: ptr<function, Sums>, b: u32, r: vec3<f32>)
// with r = x_i - x_j (or x_i - x_b), and calls walk_neighbours(x_i, &sums), or
// walk_fluid(x_i, &sums) where it sums over fluid neighbours only (its
// boundary_neighbour is then never called, but must exist).

// Bindings 2 to 8 of every walking pass: fluid positions in key-sorted order (w: 0 in the
// grid, FLYING, LOST) and their cell ranges; boundary positions with psi_b = rho0 V_b in w,
// the still ones key-sorted with their cell ranges, then the moving ones (`moving`).
@group(0) @binding(2) var<storage, read> x: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> fluid_start: array<u32>;
@group(0) @binding(4) var<storage, read> fluid_end: array<u32>;
@group(0) @binding(5) var<storage, read> boundary: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read> boundary_start: array<u32>;
@group(0) @binding(7) var<storage, read> boundary_end: array<u32>;
// The moving boundary particles (buffers.rs `moving`): [count, still count, the box they
// reach (lo xyz, hi xyz as f32 bits)], then their cell keys in order; they are
// boundary[still .. still + count]. A count of 0 where nothing moves.
@group(0) @binding(8) var<storage, read> moving: array<u32>;

// Outside the grid (flying or lost): no neighbours, skipped by the walking passes.
fn escaped(i: u32) -> bool {
    return x[i].w != 0.0;
}

fn walk_cell_fluid(s: ptr<function, Sums>, k: u32, xi: vec3<f32>) {
    for (var j = fluid_start[k]; j < fluid_end[k]; j = j + 1u) {
        let r = xi - x[j].xyz;
        if (dot(r, r) < params.h2) {
            fluid_neighbour(s, j, r);
        }
    }
}

fn walk_cell_boundary(s: ptr<function, Sums>, k: u32, xi: vec3<f32>) {
    for (var b = boundary_start[k]; b < boundary_end[k]; b = b + 1u) {
        let r = xi - boundary[b].xyz;
        if (dot(r, r) < params.h2) {
            boundary_neighbour(s, b, r);
        }
    }
}

// Key of neighbour cell `c` (0..27) of the cell `c0`, or INVALID_KEY outside the grid.
fn neighbour_cell(c0: vec3<i32>, c: u32) -> u32 {
    return cell_key(c0 + vec3<i32>(i32(c % 3u) - 1, i32(c / 3u % 3u) - 1, i32(c / 9u) - 1));
}

// The moving boundary neighbours of xi, after the still ones (the CPU's lists hold them
// so): nothing unless xi is in the box they reach; in each of the cells first..last
// around c0, the run of its key in `moving`'s keys, found by binary search.
fn walk_moving(s: ptr<function, Sums>, xi: vec3<f32>, c0: vec3<i32>, first: u32, last: u32) {
    let m = moving[0];
    if (m == 0u) {
        return;
    }
    let lo = vec3<f32>(bitcast<f32>(moving[2]), bitcast<f32>(moving[3]), bitcast<f32>(moving[4]));
    let hi = vec3<f32>(bitcast<f32>(moving[5]), bitcast<f32>(moving[6]), bitcast<f32>(moving[7]));
    if (any(xi < lo) || any(xi > hi)) {
        return;
    }
    let still = moving[1];
    for (var c = first; c < last; c = c + 1u) {
        let k = neighbour_cell(c0, c);
        if (k == INVALID_KEY) {
            continue;
        }
        var a = 0u;
        var z = m;
        while (a < z) {
            let mid = (a + z) / 2u;
            if (moving[MOVING_HEADER + mid] < k) {
                a = mid + 1u;
            } else {
                z = mid;
            }
        }
        for (var j = a; j < m && moving[MOVING_HEADER + j] == k; j = j + 1u) {
            let b = still + j;
            let r = xi - boundary[b].xyz;
            if (dot(r, r) < params.h2) {
                boundary_neighbour(s, b, r);
            }
        }
    }
}

// The 27 cells around xi: in each, its fluid neighbours, then (with `boundary_too`) its
// still boundary neighbours; then the moving ones. Each caller passes a constant, which
// the compiler folds. A grid one cell deep (a 2D scene) walks its middle layer only,
// cells 9 to 17.
fn walk(xi: vec3<f32>, s: ptr<function, Sums>, boundary_too: bool) {
    let c0 = cell_coords(xi);
    let planar = params.dims.z == 1u;
    let first = select(0u, 9u, planar);
    let last = select(27u, 18u, planar);
    for (var c = first; c < last; c = c + 1u) {
        let k = neighbour_cell(c0, c);
        if (k != INVALID_KEY) {
            walk_cell_fluid(s, k, xi);
            if (boundary_too) {
                walk_cell_boundary(s, k, xi);
            }
        }
    }
    if (boundary_too) {
        walk_moving(s, xi, c0, first, last);
    }
}

// Every fluid and boundary neighbour of a particle at xi, cell by cell.
fn walk_neighbours(xi: vec3<f32>, s: ptr<function, Sums>) {
    walk(xi, s, true);
}

// Every fluid neighbour of a particle at xi.
fn walk_fluid(xi: vec3<f32>, s: ptr<function, Sums>) {
    walk(xi, s, false);
}
