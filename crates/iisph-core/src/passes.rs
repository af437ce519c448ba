//! The solver passes, one function per pass, named after Ihmsen et al. 2014 and shared by
//! the sequential and rayon paths (the [`Exec`] argument picks the loop). Each pass reads
//! the particle arrays of the *key-sorted* order and writes one or two output arrays;
//! nothing a pass reads is written by it, so every particle's result depends only on its
//! inputs and the two paths are bitwise equal.
//!
//! Notation: `i` a fluid particle, `j` a fluid neighbour, `b` a boundary neighbour,
//! `r = x_i - x_j`, `gradW = grad_i W(r)`, `m` the fluid particle mass, `psi_b = rho0 V_b`
//! the Akinci et al. 2012 boundary mass, `dt` the time step. Pressures are in Pa,
//! densities in kg/m^3, displacement factors `d` in m^4 s^2 / kg... folded so that
//! `d_ii p_i + sum_j d_ij p_j` is the displacement in metres that pressure causes over `dt`.

use crate::exec::{Exec, Reduce, SumMax};
use crate::grid::{CellRanges, GridGeometry, NeighbourList};
use crate::kernel::CubicSpline;
use crate::scene::Pose;
use crate::{BoundaryPressure, Scene};
use glam::Vec3;

/// The viscosity's softening of `|r|^2` in `(v_ij . r) / (|r|^2 + 0.01 h^2)`, relative
/// to h^2 ([`predict_advection`]). The numbers of this block are handed to the GPU's
/// shaders by their prelude (iisph-gpu's wgsl.rs), not written again there.
pub const VISCOSITY_SOFTENING: f32 = 0.01;
/// `2 (d + 2)` of the viscosity term in d dimensions (10 in 3D, 8 in 2D).
pub fn viscosity_factor(dimensions: u32) -> f32 {
    2.0 * (dimensions as f32 + 2.0)
}
/// The relaxed Jacobi update needs a_ii below this (a_ii is negative where a particle has
/// neighbours; at zero it has none and its pressure is 0).
pub const A_II_LIMIT: f32 = -1e-30;

/// Constants every pass reads.
#[derive(Clone, Copy, Debug)]
pub struct Params {
    pub kernel: CubicSpline,
    /// Fluid particle mass, kg.
    pub mass: f32,
    /// Rest density rho0, kg/m^3.
    pub rest_density: f32,
    /// Time step, s.
    pub dt: f32,
    pub gravity: Vec3,
    /// Kinematic viscosity nu, m^2/s: the scene's artificial plus its laminar viscosity.
    pub viscosity: f32,
    /// `2 (d + 2)` of the viscosity term ([`viscosity_factor`]).
    pub viscosity_factor: f32,
    /// Whether a wall has friction (the boundary viscosity term is summed).
    pub wall_friction: bool,
    /// Relaxed Jacobi weight.
    pub omega: f32,
    /// The fraction of the last step's pressure the solve starts from (`solver.warm_start`).
    pub warm_start: f32,
    /// WCSPH Tait stiffness B = rho0 c^2 / gamma, Pa.
    pub tait_stiffness: f32,
    /// WCSPH Tait exponent gamma.
    pub tait_exponent: f32,
    /// The fraction of a particle's existing compression `rho_i - rho0` the step's pressure
    /// solve removes (in `rho_adv`, [`compute_aii`]): 1 for a step of the length the
    /// controller wants, `dt / wanted` for a shorter one (a frame's last steps, a retaken
    /// step). IISPH removes the existing compression within the step, so the pressure
    /// impulse that does it scales as compression / dt: a step ten times shorter would
    /// kick ten times harder (the frame-end slivers of 1e-7 s that threw particles at
    /// 6 000 m/s). Removing the fraction `dt / wanted` keeps the correction's rate, and the
    /// kick, independent of how the steps are cut. Our addition to Ihmsen et al. 2014.
    pub relax: f32,
    /// Where the boundary's pressure comes from (`solver.boundary_pressure`): mirrored, or
    /// each boundary sample's own, solved ([`compute_boundary_aii`]) or extrapolated
    /// ([`extrapolate_boundary_pressure`]), whose `p_b / rho0^2` the pressure terms add.
    pub boundary_pressure: BoundaryPressure,
}

impl Params {
    /// The constants of `scene` (the time step is `simulation.time_step`, which the step
    /// loop replaces by the step it takes): the one mapping from a scene to the solver's
    /// constants, used by the CPU solver, the GPU solver (`GpuParams`) and the tests.
    pub fn from_scene(scene: &Scene) -> Self {
        let sim = &scene.simulation;
        let c = scene.speed_of_sound();
        Params {
            kernel: scene.kernel(),
            mass: scene.particle_mass(),
            rest_density: sim.rest_density,
            dt: sim.time_step,
            gravity: Vec3::from(sim.gravity),
            viscosity: sim.artificial_viscosity + sim.laminar_viscosity,
            viscosity_factor: viscosity_factor(sim.dimensions),
            wall_friction: scene.has_friction(),
            omega: scene.solver.omega,
            warm_start: scene.solver.warm_start,
            tait_stiffness: sim.rest_density * c * c / scene.solver.tait_exponent,
            tait_exponent: scene.solver.tait_exponent,
            relax: 1.0,
            boundary_pressure: scene.solver.boundary_pressure,
        }
    }

    /// Whether the boundary samples have pressures of their own (solved or extrapolated).
    pub fn own_boundary_pressure(&self) -> bool {
        self.boundary_pressure != BoundaryPressure::Mirrored
    }
}

/// Where the neighbours are: the per-step neighbour lists of the fluid particles among
/// the fluid and among the static boundary.
pub struct Neighbourhood<'a> {
    pub fluid: &'a NeighbourList,
    pub boundary: &'a NeighbourList,
    pub boundary_x: &'a [Vec3],
    /// psi_b = rho0 V_b, kg.
    pub boundary_psi: &'a [f32],
    /// nu_b, the wall friction of each boundary particle, m^2/s (read only where
    /// `Params::wall_friction`).
    pub boundary_friction: &'a [f32],
    /// p_b, each boundary particle's own pressure, Pa (read only where
    /// `Params::own_boundary_pressure`).
    pub boundary_p: &'a [f32],
    /// v_b, each boundary particle's velocity over the step, m/s (`Boundary::v`; empty
    /// where nothing moves: every v_b is then 0).
    pub boundary_v: &'a [Vec3],
}

/// `f(j, x_q - x_j, grad W(x_q - x_j))` over row `q` of `list`, whose indices point into
/// `set`: the gradients from the list's per-pair coefficients (`grad W = c r`), the values
/// `grad_w` gives, up to the sign of a zero component.
#[inline(always)]
fn row_pairs(list: &NeighbourList, q: usize, xq: Vec3, set: &[Vec3], mut f: impl FnMut(usize, Vec3, Vec3)) {
    let (index, coef) = list.row(q);
    for (&j, &c) in index.iter().zip(coef) {
        let r = xq - set[j as usize];
        f(j as usize, r, r * c);
    }
}

impl Neighbourhood<'_> {
    /// `f(j, x_i - x_j)` for the fluid neighbours of `i` (including `i` itself, r = 0).
    #[inline(always)]
    pub fn fluid(&self, x: &[Vec3], i: usize, mut f: impl FnMut(usize, Vec3)) {
        let xi = x[i];
        for &j in self.fluid.of(i) {
            f(j as usize, xi - x[j as usize]);
        }
    }

    /// `f(psi_b, x_i - x_b)` for the boundary neighbours of `i`.
    #[inline(always)]
    pub fn boundary(&self, x: &[Vec3], i: usize, mut f: impl FnMut(f32, Vec3)) {
        let xi = x[i];
        for &b in self.boundary.of(i) {
            f(self.boundary_psi[b as usize], xi - self.boundary_x[b as usize]);
        }
    }

    /// `f(j, x_i - x_j, gradW_ij)` for the fluid neighbours of `i` (itself included, with a
    /// zero gradient), from the list's per-pair coefficients: the values `grad_w` gives,
    /// up to the sign of a zero component.
    #[inline(always)]
    pub fn fluid_grad(&self, x: &[Vec3], i: usize, f: impl FnMut(usize, Vec3, Vec3)) {
        row_pairs(self.fluid, i, x[i], x, f);
    }

    /// `f(b, x_i - x_b, gradW_ib)` for the boundary neighbours of `i` (as
    /// [`Self::fluid_grad`]).
    #[inline(always)]
    pub fn boundary_pairs(&self, x: &[Vec3], i: usize, f: impl FnMut(usize, Vec3, Vec3)) {
        row_pairs(self.boundary, i, x[i], self.boundary_x, f);
    }

    /// `v - v_b`, the velocity `v` relative to boundary particle `b` (`v` itself where
    /// nothing moves).
    #[inline(always)]
    pub fn relative_to(&self, b: usize, v: Vec3) -> Vec3 {
        if self.boundary_v.is_empty() {
            v
        } else {
            v - self.boundary_v[b]
        }
    }

    /// `f(psi_b, gradW_ib)` for the boundary neighbours of `i`.
    #[inline(always)]
    pub fn boundary_grad(&self, x: &[Vec3], i: usize, mut f: impl FnMut(f32, Vec3)) {
        self.boundary_pairs(x, i, |b, _, g| f(self.boundary_psi[b], g));
    }
}

/// Per-particle measured compression `max(rho_i / rho0 - 1, 0)`, summed and maximised.
pub type DensityError = SumMax;

/// `compute_density`: rho_i = m sum_j W_ij + sum_b psi_b W_ib (kg/m^3), the SPH density
/// sum (thesis Algorithm 1 line 3, with Akinci boundary terms). Returns the measured
/// density error over the particles.
pub fn compute_density(exec: Exec, k: &Params, nb: &Neighbourhood, x: &[Vec3], rho: &mut [f32]) -> DensityError {
    let w = &k.kernel;
    exec.fill_reduce(rho, |i| {
        let mut fluid = 0.0f32;
        nb.fluid(x, i, |_, r| fluid += w.w(r.length()));
        let mut boundary = 0.0f32;
        nb.boundary(x, i, |psi, r| boundary += psi * w.w(r.length()));
        let rho_i = k.mass * fluid + boundary;
        (rho_i, SumMax::of((rho_i / k.rest_density - 1.0).max(0.0)))
    })
}

/// Viscous acceleration of `i` (m/s^2): the SPH Laplacian of Monaghan (2005) as used by
/// SPlisHSPlasH, `a = 2 (d + 2) nu sum_j (m / rho_ij) (v_ij . r) / (|r|^2 + 0.01 h^2) gradW`,
/// d = 3, with the pair density `rho_ij = (rho_i + rho_j) / 2` (SPlisHSPlasH uses rho_j,
/// which breaks momentum conservation where densities differ). For a divergence-free field
/// it approximates `nu laplacian(v)` (tested), and it conserves momentum exactly.
///
/// Wall friction, where a wall has it: the boundary viscosity of Akinci et al. 2012 in the
/// form SPlisHSPlasH gives it (`Viscosity_Standard`), the same Laplacian against the
/// boundary with the wall's own viscosity nu_b and its mass psi_b over rho_i:
/// `a += 2 (d + 2) sum_b nu_b (psi_b / rho_i) ((v_i - v_b) . r) / (|r|^2 + 0.01 h^2) gradW_ib`
/// (v_b = 0 but on a moving obstacle, which so drags the water).
/// Without it (friction 0, the default) walls are slip.
#[inline(always)]
fn viscous_acceleration(k: &Params, nb: &Neighbourhood, x: &[Vec3], v: &[Vec3], rho: &[f32], i: usize) -> Vec3 {
    let vi = v[i];
    let eps = VISCOSITY_SOFTENING * k.kernel.h2();
    let mut visc = Vec3::ZERO;
    if k.viscosity != 0.0 {
        let mut a = Vec3::ZERO;
        nb.fluid_grad(x, i, |j, r, g| {
            let vij = vi - v[j];
            let rho_ij = 0.5 * (rho[i] + rho[j]);
            a += (k.mass / rho_ij) * vij.dot(r) / (r.length_squared() + eps) * g;
        });
        visc = k.viscosity_factor * k.viscosity * a;
    }
    if k.wall_friction {
        let mut a = Vec3::ZERO;
        nb.boundary_pairs(x, i, |b, r, g| a += wall_drag(nb.boundary_friction[b], nb.boundary_psi[b], nb.relative_to(b, vi), r, g, eps));
        visc += k.viscosity_factor / rho[i] * a;
    }
    visc
}

/// One boundary pair's part of the wall friction term, `nu_b psi_b (v_i . r) / (|r|^2 + eps)
/// gradW_ib` (the fluid particle's acceleration from it is `2 (d + 2) / rho_i` times this;
/// the probes take its reaction, `crate::probes`).
#[inline(always)]
pub(crate) fn wall_drag(nu: f32, psi: f32, v: Vec3, r: Vec3, g: Vec3, eps: f32) -> Vec3 {
    nu * psi * v.dot(r) / (r.length_squared() + eps) * g
}

/// The force fluid particle i exerts on boundary particle b, pressure and friction apart:
/// the reactions to the terms i's integration takes from b, `m psi_b (p_i / rho_i^2 +
/// p_b / rho0^2) gradW_ib` ([`pressure_acceleration`]; `p_term` is the bracket) and, where
/// the wall has friction `nu_b`, `-m 2 (d + 2) / rho_i` times the pair's [`wall_drag`] of
/// `v` (i's velocity relative to the wall's). `r = x_i - x_b`, `g = gradW(r)`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn wall_reaction(k: &Params, psi: f32, nu: f32, p_term: f32, rho: f32, v: Vec3, r: Vec3, g: Vec3) -> (Vec3, Vec3) {
    let pressure = k.mass * psi * p_term * g;
    if nu <= 0.0 {
        return (pressure, Vec3::ZERO);
    }
    let eps = VISCOSITY_SOFTENING * k.kernel.h2();
    (pressure, -k.mass * k.viscosity_factor / rho * wall_drag(nu, psi, v, r, g, eps))
}

/// The force the fluid exerts on each moving boundary particle (in the boundary's order
/// from [`MovingBoundary::start`]), pressure and friction apart ([`wall_reaction`]), from
/// the state the step integrates: positions `x` (key-sorted, `ranges` their cells; the
/// flying and lost are in none), velocities `v`, densities `rho` and `p_rho2 = p / rho^2`.
/// The sums over the fluid run in the walk's fixed order, so both paths agree bitwise.
#[allow(clippy::too_many_arguments)]
pub fn moving_forces(
    exec: Exec,
    k: &Params,
    grid: &GridGeometry,
    ranges: &CellRanges,
    x: &[Vec3],
    v: &[Vec3],
    rho: &[f32],
    p_rho2: &[f32],
    b: &Boundary,
    out: &mut [[Vec3; 2]],
) {
    let start = b.still();
    exec.fill(out, |m| {
        let j = start + m;
        let (xb, vb, psi, nu) = (b.x[j], b.v[j], b.psi[j], b.friction[j]);
        let (mut pressure, mut friction) = (Vec3::ZERO, Vec3::ZERO);
        grid.for_each_neighbour(ranges, x, xb, k.kernel.h2(), |i, r_bi| {
            let r = -r_bi;
            let (p, f) = wall_reaction(k, psi, nu, p_rho2[i], rho[i], v[i] - vb, r, k.kernel.grad_w(r));
            pressure += p;
            friction += f;
        });
        [pressure, friction]
    });
}

/// Pressure acceleration of `i` (m/s^2), momentum-conserving between fluid particles
/// (thesis eq. 4.12): `-m sum_j (p_i / rho_i^2 + p_j / rho_j^2) gradW - sum_b psi_b p_i / rho_i^2 gradW_ib`.
/// The boundary term mirrors p_b = p_i with weight 1, which is the term that `d_ii`
/// carries, so the force integrated is the one the linear system solved for. Where the
/// boundary samples have pressures of their own the pair term is the symmetric one, `psi_b (p_i / rho_i^2 + p_b / rho0^2)`:
/// the part in p_i is the same (so is d_ii), the part in p_b is new
/// ([`boundary_displacement`]).
#[inline(always)]
pub(crate) fn pressure_acceleration(k: &Params, nb: &Neighbourhood, x: &[Vec3], p_rho2: &[f32], i: usize) -> Vec3 {
    let pi_rho2 = p_rho2[i];
    let mut fluid = Vec3::ZERO;
    nb.fluid_grad(x, i, |j, _, g| fluid += (pi_rho2 + p_rho2[j]) * g);
    let mut boundary = Vec3::ZERO;
    nb.boundary_grad(x, i, |psi, g| boundary += psi * g);
    let own = if k.own_boundary_pressure() { boundary_push(k, nb, x, i) } else { Vec3::ZERO };
    -(k.mass * fluid + pi_rho2 * boundary + own)
}

/// `sum_b psi_b p_b / rho0^2 gradW_ib` (m/s^2): the acceleration the boundary samples' own
/// pressures give `i`, negated.
#[inline(always)]
fn boundary_push(k: &Params, nb: &Neighbourhood, x: &[Vec3], i: usize) -> Vec3 {
    let mut acc = Vec3::ZERO;
    nb.boundary_pairs(x, i, |b, _, g| acc += nb.boundary_psi[b] * nb.boundary_p[b] * g);
    acc / (k.rest_density * k.rest_density)
}

/// The displacement over `dt` that the boundary samples' own pressures give `i`,
/// `sum_b d_ib p_b = -dt^2 sum_b psi_b p_b / rho0^2 gradW_ib` (metres; zero for a mirrored
/// boundary). Part of [`compute_sum_dij_pj`]'s `t_i`.
#[inline(always)]
fn boundary_displacement(k: &Params, nb: &Neighbourhood, x: &[Vec3], i: usize) -> Vec3 {
    if k.own_boundary_pressure() {
        -k.dt * k.dt * boundary_push(k, nb, x, i)
    } else {
        Vec3::ZERO
    }
}

/// `predict_advection` (Algorithm 1 lines 4-5): the velocity under non-pressure forces,
/// `v_adv = v + dt (g + a_visc)`, and the displacement factor
/// `d_ii = -dt^2 (m sum_j gradW_ij + sum_b psi_b gradW_ib) / rho_i^2` (m^4 s^2/kg... times
/// Pa gives metres).
#[allow(clippy::too_many_arguments)]
pub fn predict_advection(
    exec: Exec,
    k: &Params,
    nb: &Neighbourhood,
    x: &[Vec3],
    v: &[Vec3],
    rho: &[f32],
    v_adv: &mut [Vec3],
    d_ii: &mut [Vec3],
) {
    exec.fill2(v_adv, d_ii, |i| {
        let va = v[i] + k.dt * (k.gravity + viscous_acceleration(k, nb, x, v, rho, i));
        let mut fluid = Vec3::ZERO;
        nb.fluid_grad(x, i, |_, _, g| fluid += g);
        let mut boundary = Vec3::ZERO;
        nb.boundary_grad(x, i, |psi, g| boundary += psi * g);
        let d = -k.dt * k.dt / (rho[i] * rho[i]) * (k.mass * fluid + boundary);
        (va, d)
    });
}

/// `compute_aii` (Algorithm 1 lines 7 and 9, eq. 4.5): the advected density
/// `rho_adv = rho_i + dt (m sum_j (v_adv_i - v_adv_j) . gradW_ij + sum_b psi_b (v_adv_i - v_b) . gradW_ib)`
/// (v_b = 0 but on a moving obstacle: the compression a wall moving in causes over the
/// step) and the diagonal `a_ii = m sum_j (d_ii - d_ji) . gradW_ij + sum_b psi_b d_ii . gradW_ib`,
/// with `d_ji = -dt^2 m / rho_i^2 gradW_ji` (pressure does not move the boundary: d_bi = 0).
#[allow(clippy::too_many_arguments)]
pub fn compute_aii(
    exec: Exec,
    k: &Params,
    nb: &Neighbourhood,
    x: &[Vec3],
    v_adv: &[Vec3],
    rho: &[f32],
    d_ii: &[Vec3],
    rho_adv: &mut [f32],
    a_ii: &mut [f32],
) {
    let dt2m = k.dt * k.dt * k.mass;
    exec.fill2(rho_adv, a_ii, |i| {
        let (vi, dii) = (v_adv[i], d_ii[i]);
        let dji_scale = dt2m / (rho[i] * rho[i]);
        let (mut div, mut aii) = (0.0f32, 0.0f32);
        nb.fluid_grad(x, i, |j, _, g| {
            div += (vi - v_adv[j]).dot(g);
            // d_ji = -dt^2 m / rho_i^2 gradW_ji = +dt^2 m / rho_i^2 gradW_ij.
            aii += (dii - dji_scale * g).dot(g);
        });
        let (mut bdiv, mut baii) = (0.0f32, 0.0f32);
        nb.boundary_pairs(x, i, |b, _, g| {
            let psi = nb.boundary_psi[b];
            bdiv += psi * nb.relative_to(b, vi).dot(g);
            baii += psi * dii.dot(g);
        });
        // The existing compression kept for later steps (none at relax = 1: the paper's).
        let kept = if k.relax < 1.0 { (1.0 - k.relax) * (rho[i] - k.rest_density).max(0.0) } else { 0.0 };
        (rho[i] - kept + k.dt * (k.mass * div + bdiv), k.mass * aii + baii)
    });
}

/// `p_i / rho_i^2` for every particle, the factor the pressure terms read per pair
/// ([`compute_sum_dij_pj`], [`integrate`], [`integrate_wcsph`]): computed once per
/// particle instead of a division per pair, the same value.
pub fn pressure_over_density2(exec: Exec, rho: &[f32], p: &[f32], out: &mut [f32]) {
    exec.fill(out, |i| p[i] / (rho[i] * rho[i]));
}

/// `compute_sum_dij_pj` (Algorithm 1 line 14), stored fused with the particle's own
/// term: `t_i = sum_j d_ij p_j + d_ii p_i = -dt^2 m sum_j p_j / rho_j^2 gradW_ij + d_ii p_i`
/// (metres), plus the boundary samples' own pressures' `sum_b d_ib p_b` where they have
/// them (`boundary_displacement`): `t_i` is then the whole displacement pressure causes.
/// `compute_pressure` needs `s_j + d_jj p_j` of every neighbour j, so storing the sum once
/// per particle saves reading d_jj, p_j and s_j per pair (36 bytes on the GPU) for
/// one vec4; `s_i` itself is `t_i - d_ii p_i` (the thesis stores s and recomputes d_jj p_j
/// per pair). `p_rho2` is [`pressure_over_density2`] of `p`.
#[allow(clippy::too_many_arguments)]
pub fn compute_sum_dij_pj(
    exec: Exec,
    k: &Params,
    nb: &Neighbourhood,
    x: &[Vec3],
    p_rho2: &[f32],
    d_ii: &[Vec3],
    p: &[f32],
    t: &mut [Vec3],
) {
    let dt2m = k.dt * k.dt * k.mass;
    exec.fill(t, |i| {
        let mut acc = Vec3::ZERO;
        nb.fluid_grad(x, i, |j, _, g| acc += p_rho2[j] * g);
        -dt2m * acc + d_ii[i] * p[i] + boundary_displacement(k, nb, x, i)
    });
}

/// What one Jacobi sweep reports: the predicted compression `max(rho'_i / rho0 - 1, 0)`.
pub type Residual = SumMax;

/// `compute_pressure` (Algorithm 1 line 16, eqs. 4.7-4.10): one relaxed Jacobi update
///
/// ```text
/// sigma_i = m sum_j (s_i - d_jj p_j - (s_j - d_ji p_i)) . gradW_ij + sum_b psi_b s_i . gradW_ib
///         = m sum_j (s_i - t_j + d_ji p_i) . gradW_ij + sum_b psi_b s_i . gradW_ib
/// p_i'    = max(0, (1 - omega) p_i + omega (rho0 - rho_adv_i - sigma_i) / a_ii)
/// ```
///
/// with `t` from [`compute_sum_dij_pj`] and `s_i = t_i - d_ii p_i`, and the density this
/// iterate predicts, `rho'_i = rho_adv_i + a_ii p_i + sigma_i`, whose compression is the
/// solver's error estimate. Particles with a vanishing diagonal (no neighbours) get p = 0.
#[allow(clippy::too_many_arguments)]
pub fn compute_pressure(
    exec: Exec,
    k: &Params,
    nb: &Neighbourhood,
    x: &[Vec3],
    rho: &[f32],
    rho_adv: &[f32],
    d_ii: &[Vec3],
    a_ii: &[f32],
    t: &[Vec3],
    p: &[f32],
    p_next: &mut [f32],
) -> Residual {
    let dt2m = k.dt * k.dt * k.mass;
    exec.fill_reduce(p_next, |i| {
        let pi = p[i];
        let si = t[i] - d_ii[i] * pi;
        let dji_scale = dt2m / (rho[i] * rho[i]) * pi;
        let mut sigma = 0.0f32;
        nb.fluid_grad(x, i, |j, _, g| {
            if j == i {
                return;
            }
            sigma += (si - t[j] + dji_scale * g).dot(g);
        });
        let mut bsigma = 0.0f32;
        nb.boundary_grad(x, i, |psi, g| bsigma += psi * si.dot(g));
        let sigma = k.mass * sigma + bsigma;
        let aii = a_ii[i];
        let predicted = rho_adv[i] + aii * pi + sigma;
        let next =
            if aii < A_II_LIMIT { ((1.0 - k.omega) * pi + k.omega * (k.rest_density - rho_adv[i] - sigma) / aii).max(0.0) } else { 0.0 };
        (next, SumMax::of((predicted / k.rest_density - 1.0).max(0.0)))
    })
}

/// The boundary samples within reach of the fluid this step ("active"; the rest cost
/// nothing) of a boundary whose samples have pressures of their own, each with its fluid
/// neighbours. Gradients in the list are `grad_b W(x_b - x_f) = -gradW_fb`.
pub struct BoundaryRows<'a> {
    /// The fluid neighbours of each active sample.
    pub fluid: &'a NeighbourList,
    /// Position and psi_b of each active sample.
    pub x: &'a [Vec3],
    pub psi: &'a [f32],
    /// A solved boundary's [`RowDensities`] of each active sample (empty for an
    /// extrapolated one, which reads neither).
    pub wall_density: &'a [f32],
    pub rest_density: &'a [f32],
}

impl BoundaryRows<'_> {
    /// `f(f, x_b - x_f, gradW_fb)` for the fluid neighbours of active sample `b`.
    #[inline(always)]
    fn pairs(&self, x: &[Vec3], b: usize, mut f: impl FnMut(usize, Vec3, Vec3)) {
        row_pairs(self.fluid, b, self.x[b], x, |j, r, g| f(j, r, -g));
    }
}

/// `compute_boundary_aii`, the boundary rows' `compute_aii` (Band et al. 2018, in the
/// density-centric form of our fluid rows): each active boundary sample b has the density
/// `rho_b = wall_density_b + m sum_f W_bf` and, as the fluid around it moves, the advected
/// density `rho_adv_b = rho_b + dt m sum_f v_adv_f . gradW_fb` (the boundary does not
/// move), with the same `relax` of its existing compression (over its own rest density,
/// [`RowDensities::rest_density`]) as the fluid's. Its pressure
/// enters the acceleration of each fluid neighbour as `-psi_b p_b / rho0^2 gradW_fb`, so
/// `a_bb = d rho_b / d p_b = -dt^2 m psi_b / rho0^2 sum_f |gradW_fb|^2`. Writes
/// `rho_adv_b` and `a_bb`.
#[allow(clippy::too_many_arguments)]
pub fn compute_boundary_aii(
    exec: Exec,
    k: &Params,
    rows: &BoundaryRows,
    x: &[Vec3],
    v_adv: &[Vec3],
    rho_adv: &mut [f32],
    a_bb: &mut [f32],
) {
    let w = &k.kernel;
    let dt2m = k.dt * k.dt * k.mass / (k.rest_density * k.rest_density);
    exec.fill2(rho_adv, a_bb, |b| {
        let (mut fluid, mut div, mut grad2) = (0.0f32, 0.0f32, 0.0f32);
        rows.pairs(x, b, |f, r, g| {
            fluid += w.w(r.length());
            div += v_adv[f].dot(g);
            grad2 += g.length_squared();
        });
        let rho = rows.wall_density[b] + k.mass * fluid;
        let kept = if k.relax < 1.0 { (1.0 - k.relax) * (rho - rows.rest_density[b]).max(0.0) } else { 0.0 };
        (rho - kept + k.dt * k.mass * div, -dt2m * rows.psi[b] * grad2)
    });
}

/// `compute_boundary_pressure`, the boundary rows' Jacobi update, from the same `t` as the
/// fluid's [`compute_pressure`]: the density the current pressures predict at b is
/// `rho'_b = rho_adv_b + m sum_f t_f . gradW_fb`, of which `a_bb p_b` is b's own part, so
/// `p_b' = max(0, (1 - omega) p_b + omega (rho0_b - rho'_b + a_bb p_b) / a_bb)`, rho0_b the
/// sample's own rest density ([`RowDensities::rest_density`]). `p` and `p_next` are the active
/// samples' pressures. Returns the predicted compression `max(rho'_b / rho0_b - 1, 0)`
/// over the active samples.
#[allow(clippy::too_many_arguments)]
pub fn compute_boundary_pressure(
    exec: Exec,
    k: &Params,
    rows: &BoundaryRows,
    x: &[Vec3],
    t: &[Vec3],
    rho_adv: &[f32],
    a_bb: &[f32],
    p: &[f32],
    p_next: &mut [f32],
) -> Residual {
    exec.fill_reduce(p_next, |b| {
        let mut sum = 0.0f32;
        rows.pairs(x, b, |f, _, g| sum += t[f].dot(g));
        let predicted = rho_adv[b] + k.mass * sum;
        let (pb, abb) = (p[b], a_bb[b]);
        let rest = rows.rest_density[b];
        let next = if abb < A_II_LIMIT { ((1.0 - k.omega) * pb + k.omega * (rest - predicted + abb * pb) / abb).max(0.0) } else { 0.0 };
        (next, SumMax::of((predicted / rest - 1.0).max(0.0)))
    })
}

/// `extrapolate_boundary_pressure` (Adami, Hu and Adams 2012, for a wall at rest): each
/// active boundary sample takes the Shepard mean of the fluid's pressure around it plus the
/// hydrostatic head between them, `p_b = max(0, sum_f (p_f + rho_f g . (x_b - x_f)) W_bf /
/// sum_f W_bf)`, from the current pressure iterate (so the fluid rows see it one iteration
/// late; their diagonal leaves out p_b's dependence on p_i).
pub fn extrapolate_boundary_pressure(exec: Exec, k: &Params, rows: &BoundaryRows, x: &[Vec3], rho: &[f32], p: &[f32], p_b: &mut [f32]) {
    let w = &k.kernel;
    exec.fill(p_b, |b| {
        let (mut sum_w, mut sum_p) = (0.0f32, 0.0f32);
        rows.pairs(x, b, |f, r, _| {
            let wf = w.w(r.length());
            sum_w += wf;
            sum_p += (p[f] + rho[f] * k.gravity.dot(r)) * wf;
        });
        if sum_w > 0.0 {
            (sum_p / sum_w).max(0.0)
        } else {
            0.0
        }
    });
}

/// What integration reports: the fastest particle and the first non-finite one.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Motion {
    /// Largest new speed, m/s, and the (sorted) index of its particle.
    pub max_speed: f32,
    pub fastest: u32,
    /// Lowest sorted index with a non-finite new position or velocity.
    pub non_finite: Option<(u32, &'static str)>,
}

impl Default for Motion {
    fn default() -> Self {
        Self { max_speed: 0.0, fastest: 0, non_finite: None }
    }
}

impl Reduce for Motion {
    fn merge(self, o: Self) -> Self {
        let (max_speed, fastest) = if o.max_speed > self.max_speed { (o.max_speed, o.fastest) } else { (self.max_speed, self.fastest) };
        Self { max_speed, fastest, non_finite: self.non_finite.or(o.non_finite) }
    }
}

impl Motion {
    /// The same motion with its particle indices moved by `by` (for a sub-range).
    pub fn offset(self, by: u32) -> Self {
        Self { fastest: self.fastest + by, non_finite: self.non_finite.map(|(i, f)| (i + by, f)), ..self }
    }
}

/// `integrate` for flying particles (outside the grid, so without neighbours): gravity
/// alone, `v' = v + dt g`, `x' = x + dt v'`. Few particles fly at once: one thread.
pub fn integrate_ballistic(k: &Params, x: &[Vec3], v: &[Vec3], x_new: &mut [Vec3], v_new: &mut [Vec3]) -> Motion {
    let mut m = Motion::default();
    for i in 0..x.len() {
        let vn = v[i] + k.dt * k.gravity;
        let xn = x[i] + k.dt * vn;
        v_new[i] = vn;
        x_new[i] = xn;
        m = m.merge(motion(i, xn, vn));
    }
    m
}

fn motion(i: usize, x: Vec3, v: Vec3) -> Motion {
    let non_finite = if !v.is_finite() {
        Some((i as u32, "velocity"))
    } else if !x.is_finite() {
        Some((i as u32, "position"))
    } else {
        None
    };
    Motion { max_speed: if non_finite.is_none() { v.length() } else { 0.0 }, fastest: i as u32, non_finite }
}

/// `integrate` (Algorithm 1 lines 21-22): symplectic Euler with the pressure acceleration,
/// `v' = v_adv + dt a_p`, `x' = x + dt v'` (`p_rho2`: [`pressure_over_density2`] of the
/// pressure). Writes the new state to separate arrays so the caller keeps the old one if
/// the step failed.
#[allow(clippy::too_many_arguments)]
pub fn integrate(
    exec: Exec,
    k: &Params,
    nb: &Neighbourhood,
    x: &[Vec3],
    v_adv: &[Vec3],
    p_rho2: &[f32],
    x_new: &mut [Vec3],
    v_new: &mut [Vec3],
) -> Motion {
    symplectic_euler(exec, k, x, x_new, v_new, |i| v_adv[i] + k.dt * pressure_acceleration(k, nb, x, p_rho2, i))
}

/// The last half of a symplectic Euler step, shared by [`integrate`] and
/// [`integrate_wcsph`]: `v' = velocity(i)`, `x' = x + dt v'`, and the step's motion.
fn symplectic_euler(
    exec: Exec,
    k: &Params,
    x: &[Vec3],
    x_new: &mut [Vec3],
    v_new: &mut [Vec3],
    velocity: impl Fn(usize) -> Vec3 + Sync,
) -> Motion {
    exec.fill2_reduce(x_new, v_new, |i| {
        let v = velocity(i);
        let xn = x[i] + k.dt * v;
        (xn, v, motion(i, xn, v))
    })
}

/// `compute_pressure_tait` (WCSPH, Becker and Teschner 2007):
/// `p_i = max(0, B ((rho_i / rho0)^gamma - 1))`, clamped at zero against tensile instability.
pub fn compute_pressure_tait(exec: Exec, k: &Params, rho: &[f32], p: &mut [f32]) {
    exec.fill(p, |i| (k.tait_stiffness * ((rho[i] / k.rest_density).powf(k.tait_exponent) - 1.0)).max(0.0));
}

/// `integrate_wcsph`: `v' = v + dt (g + a_visc + a_p)`, `x' = x + dt v'`, with the same
/// viscosity and pressure-force terms as IISPH.
#[allow(clippy::too_many_arguments)]
pub fn integrate_wcsph(
    exec: Exec,
    k: &Params,
    nb: &Neighbourhood,
    x: &[Vec3],
    v: &[Vec3],
    rho: &[f32],
    p_rho2: &[f32],
    x_new: &mut [Vec3],
    v_new: &mut [Vec3],
) -> Motion {
    symplectic_euler(exec, k, x, x_new, v_new, |i| {
        let a = k.gravity + viscous_acceleration(k, nb, x, v, rho, i) + pressure_acceleration(k, nb, x, p_rho2, i);
        v[i] + k.dt * a
    })
}

/// `compute_boundary_volume`: Akinci et al. 2012 boundary masses, calibrated to the wall.
///
/// Akinci's volume `V_b = 1 / sum_k W_bk` (over the boundary neighbours k of b, itself
/// included) lets overlapping or unevenly sampled boundaries contribute the mass of a
/// rest-density fluid, which is why we use it. Taken alone it overestimates the volume of
/// the surface particles of a lattice-sampled wall, which see boundary on one side only:
/// with h = 2 spacings, fluid on the lattice next to a flat two-layer wall comes out 2.6 %
/// too dense (a corner 4.7 %), and the first steps kick it off the wall. We therefore
/// scale by `calibration`, the sum `sum_k W_bk` of a surface particle of an ideal flat wall
/// with the scene's layer count, times the spacing cubed (see [`wall_calibration`]): a flat
/// wall then has `V_b = spacing^3` (2D: spacing^2) exactly and gives the rest density, while edges,
/// corners and overlaps keep Akinci's correction. `psi_b = rho0 V_b`.
#[allow(clippy::too_many_arguments)]
pub fn compute_boundary_volume(
    exec: Exec,
    grid: &GridGeometry,
    ranges: &CellRanges,
    kernel: &CubicSpline,
    rest_density: f32,
    calibration: f32,
    x: &[Vec3],
    psi: &mut [f32],
) {
    exec.fill(psi, |b| {
        let mut sum = 0.0f32;
        grid.for_each_neighbour(ranges, x, x[b], kernel.h2(), |_, r| sum += kernel.w(r.length()));
        rest_density * calibration / sum
    });
}

/// `sum_k W_bk * spacing^d` for a particle in the surface layer of an infinite flat wall
/// of `layers` layers on the cubic (2D: square) lattice of `spacing` (dimensionless; 0.85
/// for two layers at h = 2 spacings in 3D, 0.84 in 2D, where the wall is a line of
/// particles per layer).
pub fn wall_calibration(kernel: &CubicSpline, spacing: f32, layers: u32, dimensions: u32) -> f32 {
    kernel.slab_sum(spacing, dimensions, 0..=layers as i32 - 1)
}

/// The boundary of a scene: its still particles key-sorted once, their cell ranges and
/// their volumes `psi_b = rho0 V_b` ([`compute_boundary_volume`], calibrated by
/// [`wall_calibration`]), then the moving obstacles' particles ([`MovingBoundary`]), placed
/// and re-sorted each step among themselves. Built once, the same way for the CPU solver,
/// the GPU solver (which uploads it) and the tests.
#[derive(Clone, Debug)]
pub struct Boundary {
    /// The still particles (`0..still`), then the moving ones in their current key order.
    pub x: Vec<Vec3>,
    pub psi: Vec<f32>,
    /// nu_b, each particle's wall friction (m^2/s, `Scene::friction_at`).
    pub friction: Vec<f32>,
    /// The still particles' cell ranges.
    pub ranges: CellRanges,
    /// Each particle's velocity over the current step, m/s: empty where nothing moves
    /// (then every v_b is 0).
    pub v: Vec<Vec3>,
    pub moving: Option<MovingBoundary>,
}

/// The particles of the moving obstacles (`scene/motion.rs`): where each was built, its
/// obstacle's path, and the current key order of `Boundary::x[start..]`.
#[derive(Clone, Debug)]
pub struct MovingBoundary {
    /// The first moving particle's index in the boundary's arrays.
    pub start: usize,
    /// Per particle in build order: position as built, its part (index into `drivers`),
    /// psi and friction.
    rest: Vec<Vec3>,
    part: Vec<u32>,
    psi: Vec<f32>,
    friction: Vec<f32>,
    /// What moves each part: its path, or a rigid body of `bodies`.
    drivers: Vec<Driver>,
    /// The rigid bodies (`crate::bodies`), if any part is one.
    pub bodies: Option<crate::bodies::Bodies>,
    /// The scene's index of each path's obstacle.
    obstacles: Vec<u32>,
    /// `x[start + i]` is the particle built `order[i]`-th.
    order: Vec<u32>,
    /// The moving particles' cell keys in order, which the neighbour searches search (no
    /// table over the key space: filling one each step would cost what a still scene's
    /// whole step does at a million particles).
    pub keys: Vec<u32>,
    /// The box of the placed particles, grown by a support radius: no fluid particle
    /// outside it has a moving neighbour.
    pub reach: (Vec3, Vec3),
    /// The time the particles were last placed at, s, and the parts' poses then.
    pub placed_at: f64,
    placed: Vec<Pose>,
}

/// What moves a part of the moving boundary.
#[derive(Clone, Debug)]
enum Driver {
    Path(crate::scene::Path),
    /// The index of a body in [`MovingBoundary::bodies`].
    Body(usize),
}

impl MovingBoundary {
    /// Each part's pose at time `t` (a body's: where it is now).
    fn poses(&self, t: f64) -> Vec<Pose> {
        self.drivers
            .iter()
            .map(|d| match d {
                Driver::Path(p) => p.pose(t),
                Driver::Body(k) => self.bodies.as_ref().expect("a body part has bodies").pose(*k),
            })
            .collect()
    }

    /// The body (index into [`MovingBoundary::bodies`]) of each placed particle, key
    /// order, or None for a particle on a path.
    pub fn body_of_placed(&self) -> Vec<Option<u32>> {
        self.order
            .iter()
            .map(|&j| match self.drivers[self.part[j as usize] as usize] {
                Driver::Body(k) => Some(k as u32),
                Driver::Path(_) => None,
            })
            .collect()
    }
}

impl Boundary {
    /// The still boundary of `scene` from its particle positions (`Scene::build`).
    pub fn new(exec: Exec, scene: &Scene, grid: &GridGeometry, mut x: Vec<Vec3>) -> Self {
        let kernel = scene.kernel();
        let ranges = CellRanges::sort(grid, &mut x);
        let mut psi = vec![0.0; x.len()];
        let calibration = scene_calibration(scene, &kernel);
        compute_boundary_volume(exec, grid, &ranges, &kernel, scene.simulation.rest_density, calibration, &x, &mut psi);
        let friction = x.iter().map(|&b| scene.friction_at(b)).collect();
        Self { x, psi, friction, ranges, v: Vec::new(), moving: None }
    }

    /// The whole boundary of `scene`: the still particles as [`Boundary::new`], then the
    /// moving obstacles' (`setup.moving_x`), each obstacle's volumes from its own particles
    /// alone (they move past the walls and each other: a wall's particles in their sums
    /// would be wrong a step later), placed at time 0.
    pub fn of_setup(exec: Exec, scene: &Scene, grid: &GridGeometry, setup: &crate::scene::Setup) -> Self {
        let mut b = Self::new(exec, scene, grid, setup.boundary_x.clone());
        if setup.moving_x.is_empty() {
            return b;
        }
        let kernel = scene.kernel();
        let calibration = scene_calibration(scene, &kernel);
        let (rest, part) = (&setup.moving_x, &setup.moving_part);
        let mut psi = vec![0.0; rest.len()];
        let mut obstacles: Vec<u32> = part.clone();
        obstacles.dedup();
        for &k in &obstacles {
            let index: Vec<usize> = (0..rest.len()).filter(|&j| part[j] == k).collect();
            let mut own: Vec<Vec3> = index.iter().map(|&j| rest[j]).collect();
            let mut order: Vec<usize> = (0..own.len()).collect();
            order.sort_by_cached_key(|&j| grid.key_of(own[j]));
            own = order.iter().map(|&j| own[j]).collect();
            let mut ranges = CellRanges::new(grid.key_count);
            ranges.build(Exec::Seq, own.len(), |i| grid.key_of(own[i]));
            let mut own_psi = vec![0.0; own.len()];
            compute_boundary_volume(exec, grid, &ranges, &kernel, scene.simulation.rest_density, calibration, &own, &mut own_psi);
            for (slot, &j) in order.iter().enumerate() {
                psi[index[j]] = own_psi[slot];
            }
        }
        let bodies = crate::bodies::Bodies::new(scene);
        let drivers: Vec<_> = obstacles
            .iter()
            .map(|&k| match scene.path_of(k as usize) {
                Some(path) => Driver::Path(path),
                None => Driver::Body(
                    bodies
                        .as_ref()
                        .and_then(|b| b.obstacles().iter().position(|&o| o == k as usize))
                        .expect("a moving obstacle without a path is a body"),
                ),
            })
            .collect();
        let part: Vec<u32> = part.iter().map(|k| obstacles.iter().position(|o| o == k).expect("listed") as u32).collect();
        let friction = rest.iter().map(|&p| scene.friction_at(p)).collect();
        let start = b.x.len();
        let m = rest.len();
        b.x.extend(rest);
        b.psi.extend(&psi);
        b.friction.extend(std::iter::repeat_n(0.0, m));
        b.v = vec![Vec3::ZERO; start + m];
        b.moving = Some(MovingBoundary {
            start,
            rest: rest.clone(),
            part,
            psi,
            friction,
            drivers,
            bodies,
            obstacles,
            order: (0..m as u32).collect(),
            keys: vec![0; m],
            reach: (Vec3::ZERO, Vec3::ZERO),
            placed_at: f64::NAN,
            placed: Vec::new(),
        });
        b.place(exec, grid, 0.0);
        b
    }

    /// Places the moving particles at their parts' poses at time `t` (a path's then, a
    /// body's now) and re-sorts them by cell (their psi and friction with them); their
    /// velocities are zero until [`Self::set_velocities`]. Nothing where nothing moves, or
    /// where they already are.
    pub fn place(&mut self, exec: Exec, grid: &GridGeometry, t: f64) {
        let Some(mv) = &mut self.moving else { return };
        let poses = mv.poses(t);
        if mv.placed_at == t && mv.placed == poses {
            return;
        }
        let m = mv.rest.len();
        let mut at = vec![Vec3::ZERO; m];
        exec.fill(&mut at, |j| poses[mv.part[j] as usize].apply(mv.rest[j]));
        // [key, build index]: distinct, so the unstable sort is deterministic.
        let mut keys = vec![[0u32; 2]; m];
        exec.fill(&mut keys, |j| [grid.key_of(at[j]), j as u32]);
        exec.sort_distinct(&mut keys);
        let start = mv.start;
        for (i, &[_, j]) in keys.iter().enumerate() {
            let j = j as usize;
            self.x[start + i] = at[j];
            self.psi[start + i] = mv.psi[j];
            self.friction[start + i] = mv.friction[j];
            mv.order[i] = j as u32;
        }
        self.v[start..].fill(Vec3::ZERO);
        for (to, k) in mv.keys.iter_mut().zip(&keys) {
            *to = k[0];
        }
        let placed = &self.x[start..];
        let (lo, hi) = placed.iter().fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), &p| (lo.min(p), hi.max(p)));
        mv.reach = (lo - Vec3::splat(grid.cell_size), hi + Vec3::splat(grid.cell_size));
        mv.placed_at = t;
        mv.placed = poses;
    }

    /// The moving particles' velocities over a step of `dt` from where they are placed:
    /// on a path `v_b = (x_b(t + dt) - x_b(t)) / dt` (a key frame's motion exactly; a sine's
    /// mean over the step), on a body its rigid velocity at the step's start.
    pub fn set_velocities(&mut self, dt: f32) {
        let Some(mv) = &self.moving else { return };
        let t = mv.placed_at;
        let poses = mv.poses(t + dt as f64);
        let rigid = mv.bodies.as_ref().map(|b| b.states()).unwrap_or_default();
        for (i, &j) in mv.order.iter().enumerate() {
            let j = j as usize;
            let b = mv.start + i;
            let k = mv.part[j] as usize;
            self.v[b] = match mv.drivers[k] {
                Driver::Path(_) => (poses[k].apply(mv.rest[j]) - self.x[b]) / dt,
                Driver::Body(n) => rigid[n].velocity_at(self.x[b]),
            };
        }
    }

    /// The largest speed of a moving boundary particle over the step, m/s (0 where nothing
    /// moves): part of the step's largest speed, so that the adaptive step follows a fast
    /// wall and the step checks refuse one that moves too far in a step.
    pub fn moving_speed(&self) -> f32 {
        self.v.get(self.still()..).unwrap_or(&[]).iter().fold(0.0, |m, v| m.max(v.length()))
    }

    /// The rigid bodies, if any.
    pub fn bodies(&self) -> Option<&crate::bodies::Bodies> {
        self.moving.as_ref().and_then(|m| m.bodies.as_ref())
    }

    /// The rigid bodies' states now, in obstacle order (none without any).
    pub fn body_states(&self) -> Vec<crate::bodies::BodyState> {
        self.bodies().map_or_else(Vec::new, |b| b.states())
    }

    /// Each rigid body's pose now (obstacle index, pose).
    pub fn body_poses(&self) -> Vec<(usize, Pose)> {
        self.bodies().map_or_else(Vec::new, |b| (0..b.obstacles().len()).map(|k| (b.obstacles()[k], b.pose(k))).collect())
    }

    fn bodies_mut(&mut self) -> Option<&mut crate::bodies::Bodies> {
        self.moving.as_mut().and_then(|m| m.bodies.as_mut())
    }

    /// Whether rigid bodies are among the moving parts.
    pub fn has_bodies(&self) -> bool {
        self.bodies().is_some()
    }

    /// Advances the bodies over a step of `dt` under the fluid's forces on the moving
    /// particles (`forces`, [`moving_forces`]).
    pub fn advance_bodies(&mut self, dt: f32, forces: &[[Vec3; 2]]) {
        let Some(mv) = &mut self.moving else { return };
        let body = mv.body_of_placed();
        let Some(bodies) = &mut mv.bodies else { return };
        let wrench = bodies.wrenches(&self.x[mv.start..], &body, forces);
        bodies.advance(dt, wrench);
    }

    /// Starts the bodies' mean force over again ([`crate::bodies::Bodies::mark`]).
    pub fn mark_bodies(&mut self) {
        if let Some(b) = self.bodies_mut() {
            b.mark();
        }
    }

    /// The bodies' poses and velocities for a checkpoint ([`crate::bodies::Bodies::save`]).
    pub fn save_bodies(&self) -> Vec<crate::checkpoint::BodySave> {
        self.bodies().map_or_else(Vec::new, |b| b.save())
    }

    /// Puts the bodies where a checkpoint has them ([`crate::bodies::Bodies::load`]; the
    /// checkpoint holds one state per body of its scene, `Checkpoint::from_bytes` checks).
    pub fn load_bodies(&mut self, saved: &[crate::checkpoint::BodySave]) {
        if let Some(b) = self.bodies_mut() {
            b.load(saved);
        }
    }

    /// Keeps the bodies' state a retake goes back to ([`crate::bodies::Bodies::keep`]).
    pub fn keep_bodies(&mut self) {
        if let Some(b) = self.bodies_mut() {
            b.keep();
        }
    }

    /// The bodies back to their kept state ([`crate::bodies::Bodies::restore`]).
    pub fn restore_bodies(&mut self) {
        if let Some(b) = self.bodies_mut() {
            b.restore();
        }
    }

    /// The still particles: those whose positions never change.
    pub fn still(&self) -> usize {
        self.moving.as_ref().map_or(self.x.len(), |m| m.start)
    }

    /// The key-sorted sets the fluid's boundary lists are built over: the still particles
    /// with their ranges, then the moving ones by their keys (indices from their start).
    pub fn sets(&self) -> Vec<crate::grid::Set<'_>> {
        use crate::grid::{Cells, Set};
        let n = self.still();
        let mut sets = vec![Set { cells: Cells::Ranges(&self.ranges), x: &self.x[..n], offset: 0 }];
        if let Some(mv) = &self.moving {
            let (lo, hi) = mv.reach;
            sets.push(Set { cells: Cells::Sorted { keys: &mv.keys, lo, hi }, x: &self.x[n..], offset: n as u32 });
        }
        sets
    }
}

/// [`wall_calibration`] for `scene`'s boundary lattice (`Scene::boundary_spacing`), wall
/// layers and dimensions; on a wall finer than the water's lattice (`domain.wall_sampling`
/// over 1) times [`fine_wall_factor`]; over the kernel's lattice sum, as the fluid's
/// particle mass is (`Scene::particle_mass`), so that water beside a flat wall has its
/// rest density as it has inside.
fn scene_calibration(scene: &Scene, kernel: &CubicSpline) -> f32 {
    let (b, r) = scene.boundary_spacing();
    let (s, layers, d) = (scene.simulation.spacing, scene.domain.wall_layers, scene.simulation.dimensions);
    let fine = if r > 1 { fine_wall_factor(kernel, s, r, layers, d) } else { 1.0 };
    wall_calibration(kernel, b, scene.lattice_layers(), d) * fine / kernel.lattice_sum(s, d)
}

/// What a flat wall `layers` spacings thick gives the water beside it, `sum_b W_ib V_b`
/// for a particle half a spacing `s` off it on the water's lattice, with the volumes
/// [`compute_boundary_volume`] gives its layers: on the water's lattice (r = 1) over on
/// the wall's own lattice of `s / r` (`(layers - 1) r + 1` layers, the first half a
/// spacing under the face: `scene::WallLattice`). A wall sampled at `s / r` is closer to the
/// continuum's integral, which is not what the water's own lattice sum is: at h = 2 s in
/// 2D the finer wall (r = 2) gave the first layer 17 % more, which made a tank at rest
/// 2.7 % too dense beside its walls at the start and its first step fail. Scaled by this,
/// the finer wall gives the water beside it the density it has inside, as the water's
/// lattice does (`finer_walls_give_the_water_beside_them_its_rest_density`).
pub fn fine_wall_factor(kernel: &CubicSpline, s: f32, r: u32, layers: u32, dimensions: u32) -> f32 {
    let w = |d: [f64; 3]| kernel.w((d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() as f32) as f64;
    let given = |b: f64, n: i64| {
        let reach = (kernel.h as f64 / b).ceil() as i64 + 1;
        let depth = if dimensions == 2 { 0 } else { reach };
        let lattice = |f: &mut dyn FnMut(i64, i64, i64)| {
            for k in 0..n {
                for j in -depth..=depth {
                    for i in -reach..=reach {
                        f(i, j, k);
                    }
                }
            }
        };
        // Each layer's own sum sum_k W_bk (Akinci's), from its point at the origin.
        let own: Vec<f64> = (0..n)
            .map(|l| {
                let mut t = 0.0;
                lattice(&mut |i, j, k| t += w([i as f64 * b, (k - l) as f64 * b, j as f64 * b]));
                t
            })
            .collect();
        let c = own[0] * b.powi(dimensions as i32);
        // The water particle half a spacing above the wall's plane, the wall's points on
        // the water's lattice refined (`scene::WallLattice`): i b and j b across, its first
        // layer half a spacing under the plane, where the water's lattice puts its own.
        let s = s as f64;
        let mut total = 0.0;
        lattice(&mut |i, j, k| {
            let dz = if dimensions == 2 { 0.0 } else { j as f64 * b };
            total += c / own[k as usize] * w([i as f64 * b, s + k as f64 * b, dz]);
        });
        total
    };
    let layers = layers as i64;
    (given(s as f64, layers) / given(s as f64 / r as f64, (layers - 1) * r as i64 + 1)) as f32
}

/// A moving boundary particle at a time ([`MovingBoundary::at`]).
#[derive(Clone, Copy, Debug)]
pub struct MovingSample {
    pub x: Vec3,
    pub psi: f32,
    pub friction: f32,
    /// Its velocity then, m/s (the path's rate: `crate::scene::Path::velocity`).
    pub v: Vec3,
    /// The scene's index of its obstacle.
    pub obstacle: usize,
}

impl MovingBoundary {
    /// Its particles at time `t`, in build order, where their paths put them (what the
    /// force probes sum over; the solver's placement is the same, key-sorted).
    pub fn at(&self, t: f64) -> Vec<MovingSample> {
        let poses = self.poses(t);
        let rigid = self.bodies.as_ref().map(|b| b.states()).unwrap_or_default();
        (0..self.rest.len())
            .map(|j| {
                let k = self.part[j] as usize;
                let x = poses[k].apply(self.rest[j]);
                let v = match &self.drivers[k] {
                    Driver::Path(p) => p.velocity(t, x),
                    Driver::Body(b) => rigid[*b].velocity_at(x),
                };
                MovingSample { x, psi: self.psi[j], friction: self.friction[j], v, obstacle: self.obstacles[k] as usize }
            })
            .collect()
    }
}

/// What a solved boundary's rows read of every boundary particle besides its position and
/// psi, computed once when the simulation is set up ([`RowDensities::new`]).
#[derive(Clone, Debug, Default)]
pub struct RowDensities {
    /// The boundary's own part of each particle's density, `sum_k psi_k W_bk` (itself
    /// included), kg/m^3: what the rows add the fluid's part to ([`compute_boundary_aii`]).
    pub wall_density: Vec<f32>,
    /// The density each particle would have with fluid at rest on the lattice wherever
    /// there is no boundary within its reach (inside the domain), kg/m^3: the rows hold each
    /// sample at this density, not at rho0. A sample of a flat wall has rho0 here (the
    /// calibration), one in a concave corner less (a quarter of the space around it is
    /// fluid, not half), one on an obstacle's convex edge more. Without it the corner
    /// samples' rows would ask for negative pressure (clamped to 0) and the edge samples'
    /// for pressure in a fluid at rest. Our addition to Band et al. 2018.
    pub rest_density: Vec<f32>,
}

impl RowDensities {
    /// The densities of `boundary`: `rest_density` is `wall_density_b + m sum W(x_b - q)`
    /// over the lattice sites q within reach of b (the boundary's own lattice, on which the
    /// fluid starts) that lie in the domain (above its floor and between its side walls)
    /// and hold no boundary particle.
    pub fn new(exec: Exec, scene: &Scene, grid: &GridGeometry, boundary: &Boundary) -> Self {
        let kernel = scene.kernel();
        let (x, ranges) = (&boundary.x, &boundary.ranges);
        let mut wall = vec![0.0; x.len()];
        exec.fill(&mut wall, |b| {
            let mut sum = 0.0f32;
            grid.for_each_neighbour(ranges, x, x[b], kernel.h2(), |k, r| sum += boundary.psi[k] * kernel.w(r.length()));
            sum
        });
        let rest = lattice_rest_density(exec, scene, grid, boundary, &wall);
        Self { wall_density: wall, rest_density: rest }
    }
}

/// [`RowDensities::rest_density`] from the boundary's own part `wall`.
fn lattice_rest_density(exec: Exec, scene: &Scene, grid: &GridGeometry, boundary: &Boundary, wall: &[f32]) -> Vec<f32> {
    let (x, ranges) = (&boundary.x, &boundary.ranges);
    let kernel = scene.kernel();
    let s = scene.simulation.spacing;
    let reach = (kernel.h / s).ceil() as i32;
    let depth = if scene.is_planar() { 0 } else { reach };
    let (lo, hi) = scene.domain_box();
    let mass = scene.particle_mass();
    let mut rest = vec![0.0; x.len()];
    exec.fill(&mut rest, |b| {
        let mut fluid = 0.0f32;
        for k in -depth..=depth {
            for j in -reach..=reach {
                for i in -reach..=reach {
                    let r = Vec3::new(i as f32, j as f32, k as f32) * s;
                    let q = x[b] + r;
                    let inside = q.x > lo.x && q.x < hi.x && q.y > lo.y && (scene.is_planar() || (q.z > lo.z && q.z < hi.z));
                    if r.length_squared() >= kernel.h2() || !inside || !grid.contains(q) {
                        continue;
                    }
                    let mut taken = false;
                    grid.for_each_neighbour(ranges, x, q, 0.0625 * s * s, |_, _| taken = true);
                    if !taken {
                        fluid += kernel.w(r.length());
                    }
                }
            }
        }
        wall[b] + mass * fluid
    });
    rest
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A cubic lattice with no boundary, key-sorted, and its cell ranges.
    fn lattice(n: i32, s: f32, h: f32) -> (GridGeometry, CellRanges, Vec<Vec3>) {
        let grid = GridGeometry::new(Vec3::ZERO, Vec3::splat(n as f32 * s), h).unwrap();
        let mut x: Vec<Vec3> =
            (0..n * n * n).map(|i| Vec3::new((i % n) as f32, (i / n % n) as f32, (i / (n * n)) as f32) * s + 0.5 * s).collect();
        let ranges = CellRanges::sort(&grid, &mut x);
        (grid, ranges, x)
    }

    /// The neighbourhood of a fluid without boundary (`boundary`: empty rows).
    fn fluid_only<'a>(fluid: &'a NeighbourList, boundary: &'a NeighbourList) -> Neighbourhood<'a> {
        Neighbourhood { fluid, boundary, boundary_x: &[], boundary_psi: &[], boundary_friction: &[], boundary_p: &[], boundary_v: &[] }
    }

    fn params(s: f32, h: f32, viscosity: f32) -> Params {
        Params {
            kernel: CubicSpline::new(h),
            mass: 1000.0 * s * s * s,
            rest_density: 1000.0,
            dt: 1e-3,
            gravity: Vec3::ZERO,
            viscosity,
            viscosity_factor: viscosity_factor(3),
            wall_friction: false,
            omega: 0.5,
            warm_start: 0.5,
            tait_stiffness: 0.0,
            tait_exponent: 7.0,
            relax: 1.0,
            boundary_pressure: BoundaryPressure::Mirrored,
        }
    }

    /// How many times `nu laplacian(v)` the viscosity term gives for the shear wave
    /// v = (sin(k y), 0, 0) (expected acceleration -nu k^2 sin(k y) along x) on a lattice
    /// of spacing `s` with support `h`, over the interior particles; and the largest
    /// spurious cross-flow component relative to the expected amplitude.
    fn shear_gain(h_per_s: f32) -> (f64, f32) {
        let (s, nu) = (0.05f32, 0.01f32);
        let h = h_per_s * s;
        let n = 40;
        let (grid, ranges, x) = lattice(n, s, h);
        let k = 2.0 * std::f32::consts::PI / (20.0 * s);
        let v: Vec<Vec3> = x.iter().map(|p| Vec3::new((k * p.y).sin(), 0.0, 0.0)).collect();
        let rho = vec![1000.0f32; x.len()];
        let mut fluid = NeighbourList::default();
        fluid.build(Exec::Seq, &grid, &ranges, &x, &x, h * h, &CubicSpline::new(h));
        let boundary = NeighbourList::empty(x.len());
        let nb = fluid_only(&fluid, &boundary);
        let p = params(s, h, nu);
        let (mut num, mut den, mut cross) = (0.0f64, 0.0f64, 0.0f32);
        for (i, xi) in x.iter().enumerate() {
            if xi.min_element() < h + s || xi.max_element() > n as f32 * s - h - s {
                continue;
            }
            let a = viscous_acceleration(&p, &nb, &x, &v, &rho, i);
            let expected = -nu * k * k * (k * xi.y).sin();
            num += (a.x * expected) as f64;
            den += (expected * expected) as f64;
            cross = cross.max(a.y.abs().max(a.z.abs()));
        }
        (num / den, cross / (nu * k * k))
    }

    /// The term's nu is the scene's artificial plus its laminar viscosity; 2D scenes get
    /// the 2D factor 2 (d + 2) = 8.
    #[test]
    fn viscosities_add_and_the_factor_follows_the_dimension() {
        let o = |k: &str, v: &str| (k.to_string(), v.to_string());
        let scene =
            Scene::load("hydrostatic_2d", &[o("simulation.artificial_viscosity", "0.001"), o("simulation.laminar_viscosity", "0.25")])
                .unwrap();
        let k = Params::from_scene(&scene);
        assert_eq!((k.viscosity, k.viscosity_factor), (0.251, 8.0));
        assert_eq!(Params::from_scene(&Scene::load("hydrostatic", &[]).unwrap()).viscosity_factor, 10.0);
    }

    /// The viscosity term is the Laplacian. The lattice sum of the term for a long shear
    /// wave, evaluated independently in closed form, is 0.956 nu laplacian(v) at h = 4
    /// spacings (the rest is the 0.01 h^2 softening) and 0.698 at the solver's h = 2
    /// spacings (the kernel's fourth moment is poorly sampled by 2 spacings, so the
    /// effective shear viscosity there is 0.70 nu). Both are pinned within 0.03 (the
    /// finite wavelength, 5 h at h = 4 spacings, takes about 0.02): a wrong sign, factor
    /// or kernel fails here.
    #[test]
    fn viscosity_is_the_laplacian_of_a_shear_wave() {
        let (gain4, cross4) = shear_gain(4.0);
        assert!((gain4 - 0.956).abs() < 0.03, "h = 4s: viscous acceleration is {gain4} x nu laplacian(v)");
        let (gain2, cross2) = shear_gain(2.0);
        assert!((gain2 - 0.698).abs() < 0.03, "h = 2s: viscous acceleration is {gain2} x nu laplacian(v)");
        assert!(cross2.max(cross4) < 1e-3, "spurious cross-flow acceleration");
    }

    /// Viscosity and pressure forces between fluid particles conserve momentum: on a
    /// jittered set with uneven velocities, densities and pressures the sum of the
    /// accelerations (equal masses) vanishes to rounding.
    #[test]
    fn pair_forces_conserve_momentum() {
        let s = 0.05f32;
        let h = 2.0 * s;
        let (grid, _, mut x) = lattice(8, s, h);
        for (i, p) in x.iter_mut().enumerate() {
            let f = |a: f32| ((i as f32 * a).fract() - 0.5) * 0.3 * s;
            *p += Vec3::new(f(0.618_034), f(0.414_214), f(0.732_051));
        }
        let ranges = CellRanges::sort(&grid, &mut x);
        let v: Vec<Vec3> = (0..x.len()).map(|i| Vec3::new((i % 7) as f32, (i % 5) as f32, -((i % 3) as f32))).collect();
        let rho: Vec<f32> = (0..x.len()).map(|i| 950.0 + (i % 11) as f32 * 10.0).collect();
        let pr: Vec<f32> = (0..x.len()).map(|i| 100.0 * (i % 13) as f32).collect();
        let mut p_rho2 = vec![0.0; x.len()];
        pressure_over_density2(Exec::Seq, &rho, &pr, &mut p_rho2);
        let mut fluid = NeighbourList::default();
        fluid.build(Exec::Seq, &grid, &ranges, &x, &x, h * h, &CubicSpline::new(h));
        let boundary = NeighbourList::empty(x.len());
        let nb = fluid_only(&fluid, &boundary);
        let p = params(s, h, 0.01);
        let (mut visc, mut pres, mut scale) = (glam::DVec3::ZERO, glam::DVec3::ZERO, 0.0f64);
        for i in 0..x.len() {
            let av = viscous_acceleration(&p, &nb, &x, &v, &rho, i).as_dvec3();
            let ap = pressure_acceleration(&p, &nb, &x, &p_rho2, i).as_dvec3();
            visc += av;
            pres += ap;
            scale += av.length() + ap.length();
        }
        assert!(visc.length() < 1e-5 * scale, "viscous momentum {visc} (scale {scale})");
        assert!(pres.length() < 1e-5 * scale, "pressure momentum {pres} (scale {scale})");
    }
}
