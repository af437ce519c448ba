// requires: neighbours.wgsl
// `moving_forces` (passes.rs), for rigid bodies: the fluid's force on each moving boundary
// particle, pressure and friction apart, the reactions to the terms the fluid's
// integration takes from it (`wall_reaction`): m psi_b p_f / rho_f^2 gradW_fb and, where
// the wall has friction, -m 2 (d + 2) / rho_f nu_b psi_b ((v_f - v_b) . r) / (|r|^2 + eps)
// gradW_fb, r = x_f - x_b, summed over the fluid around it in the walk's order. After the
// pressure loop, before integrate (v, rho and p are the step's). Dispatched like the fluid
// passes: each thread takes the moving particles m, m + threads, ...; the host reads
// the result back and sums it per body.

@group(0) @binding(9) var<storage, read> v: array<Packed3>;
@group(0) @binding(10) var<storage, read> rho: array<f32>;
@group(0) @binding(11) var<storage, read> p: array<f32>;
@group(0) @binding(12) var<storage, read> boundary_friction: array<f32>;
@group(0) @binding(13) var<storage, read> boundary_v: array<vec4<f32>>;
// Per moving particle: (pressure force, 0), (friction force, 0), N (2D: N/m).
@group(0) @binding(14) var<storage, read_write> moving_force: array<vec4<f32>>;

struct Sums {
    vb: vec3<f32>,
    psi: f32,
    nu: f32,
    pressure: vec3<f32>,
    friction: vec3<f32>,
}

// r = x_b - x_f (the walk's, from the boundary particle).
fn fluid_neighbour(s: ptr<function, Sums>, j: u32, r: vec3<f32>) {
    let rf = -r;
    let g = kernel_grad_w(rf);
    let rho_f = rho[j];
    (*s).pressure = (*s).pressure + params.mass * (*s).psi * (p[j] / (rho_f * rho_f)) * g;
    if ((*s).nu > 0.0) {
        let eps = VISCOSITY_SOFTENING * params.h2;
        let drag = (*s).nu * (*s).psi * dot(unpack3(v[j]) - (*s).vb, rf) / (dot(rf, rf) + eps) * g;
        (*s).friction = (*s).friction - params.mass * params.friction_coef / rho_f * drag;
    }
}

// Not called: the sum is over fluid neighbours only (walk_fluid).
fn boundary_neighbour(s: ptr<function, Sums>, b: u32, r: vec3<f32>) {}

@compute @workgroup_size(WORKGROUP_SIZE)
fn moving_forces(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let threads = groups.x * groups.y * WORKGROUP_SIZE;
    let still = moving[1];
    for (var m = invocation(gid); m < moving[0]; m = m + threads) {
        let b = still + m;
        var s = Sums(boundary_v[m].xyz, boundary[b].w, boundary_friction[b], vec3<f32>(0.0), vec3<f32>(0.0));
        walk_fluid(boundary[b].xyz, &s);
        moving_force[2u * m] = vec4<f32>(s.pressure, 0.0);
        moving_force[2u * m + 1u] = vec4<f32>(s.friction, 0.0);
    }
}
