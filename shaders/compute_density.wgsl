// requires: common.wgsl
// `compute_density` (passes.rs): rho_i = m sum_j W_ij + sum_b psi_b W_ib, walking the 27
// cells around x_i in z, y, x order, as the CPU's neighbour lists are ordered.

@group(0) @binding(0) var<uniform> params: Params;
// The per-axis key tables of grid.rs, concatenated: x (dims.x), then y, then z.
@group(0) @binding(1) var<storage, read> spread: array<u32>;
@group(0) @binding(2) var<storage, read> x: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> fluid_start: array<u32>;
@group(0) @binding(4) var<storage, read> fluid_end: array<u32>;
// Boundary positions with psi_b in w.
@group(0) @binding(5) var<storage, read> boundary: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read> boundary_start: array<u32>;
@group(0) @binding(7) var<storage, read> boundary_end: array<u32>;
@group(0) @binding(8) var<storage, read_write> rho: array<f32>;

@compute @workgroup_size(256)
fn compute_density(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = invocation(gid);
    if (i >= params.n_fluid) {
        return;
    }
    let xi = x[i].xyz;
    let c = cell_coords(xi);
    let dims = vec3<i32>(params.dims);
    let lo = max(c - vec3<i32>(1), vec3<i32>(0));
    let hi = min(c + vec3<i32>(1), dims - vec3<i32>(1));
    var fluid = 0.0;
    var solid = 0.0;
    for (var z = lo.z; z <= hi.z; z = z + 1) {
        let kz = spread[u32(dims.x + dims.y + z)];
        for (var y = lo.y; y <= hi.y; y = y + 1) {
            let kyz = kz | spread[u32(dims.x + y)];
            for (var xc = lo.x; xc <= hi.x; xc = xc + 1) {
                let k = kyz | spread[u32(xc)];
                for (var j = fluid_start[k]; j < fluid_end[k]; j = j + 1u) {
                    let r = xi - x[j].xyz;
                    if (dot(r, r) < params.h2) {
                        fluid = fluid + kernel_w(length(r));
                    }
                }
                for (var b = boundary_start[k]; b < boundary_end[k]; b = b + 1u) {
                    let bb = boundary[b];
                    let r = xi - bb.xyz;
                    if (dot(r, r) < params.h2) {
                        solid = solid + bb.w * kernel_w(length(r));
                    }
                }
            }
        }
    }
    rho[i] = params.mass * fluid + solid;
}
