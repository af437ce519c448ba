//! The SPH smoothing kernel: the cubic spline in 3D or 2D, with its exact gradient.
//!
//! One kernel serves density, the IISPH pressure terms and the viscosity term. IISPH's
//! discretisation (Ihmsen et al. 2014, eqs. 8-13) differentiates the density sum, so the
//! gradient in `d_ii`, `a_ii`, the pressure iterations and the pressure force must be the
//! gradient of the very kernel that gave the density. The thesis (section 4.2) instead
//! pairs a cubic spline for density with a "spiky" gradient whose printed form (4.2),
//! `-8*3465/(512 pi R^5) * ((1-d^2)/R^2)^3`, is neither dimensionally consistent nor the
//! gradient of any kernel it uses; we follow Ihmsen et al. and do not copy it.
//!
//! Convention: `h` is the *support radius* (W = 0 for r >= h), `q = r / h`:
//!
//! ```text
//! W(q) = 8/(pi h^3) * (6 q^3 - 6 q^2 + 1)   0 <= q <= 1/2
//!        8/(pi h^3) * 2 (1 - q)^3           1/2 < q <= 1
//! ```
//!
//! This is Monaghan's M4 spline `1/(pi h_M^3)` with `h_M = h/2`; mixing the two
//! conventions is a factor-8 error that real codes have shipped, so the tests integrate W
//! over the ball and sum it over a lattice. In 2D (`simulation.dimensions = 2`) the same
//! polynomial is normalised over the disc: `40/(7 pi h^2)` (M4's `10/(7 pi h_M^2)`), and
//! the tests integrate it over the disc and sum it over the square lattice.

use glam::Vec3;

/// Below this squared distance, relative to h^2, two particles count as coincident and
/// their kernel gradient as zero (its direction is undefined). The GPU's kernel reads it
/// from the shader prelude.
pub const COINCIDENT: f32 = 1e-18;

/// The cubic spline kernel for one support radius, with its constants precomputed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CubicSpline {
    /// Support radius h in metres.
    pub h: f32,
    h2: f32,
    inv_h: f32,
    /// 8 / (pi h^3), units 1/m^3 (2D: 40 / (7 pi h^2), 1/m^2).
    sigma: f32,
    /// 6 sigma / h: gradient factor, units 1/m^4 (2D: 1/m^3).
    grad_sigma: f32,
}

impl CubicSpline {
    /// A 3D kernel with support radius `h` (metres, > 0).
    pub fn new(h: f32) -> Self {
        Self::with_dimensions(h, 3)
    }

    /// The kernel with support radius `h` normalised in `dimensions` (2 or 3) dimensions.
    pub fn with_dimensions(h: f32, dimensions: u32) -> Self {
        let pi = std::f32::consts::PI;
        let sigma = match dimensions {
            2 => 40.0 / (7.0 * pi * h * h),
            3 => 8.0 / (pi * h * h * h),
            d => panic!("the cubic spline is defined here in 2 or 3 dimensions, not {d}"),
        };
        Self { h, h2: h * h, inv_h: 1.0 / h, sigma, grad_sigma: 6.0 * sigma / h }
    }

    /// Squared support radius, for the neighbour test `|r|^2 < h^2`.
    #[inline]
    pub fn h2(&self) -> f32 {
        self.h2
    }

    /// The normalisation 8 / (pi h^3), 1/m^3 (2D: 40 / (7 pi h^2)).
    pub fn sigma(&self) -> f32 {
        self.sigma
    }

    /// The gradient factor 6 sigma / h (3D: 48 / (pi h^4)).
    pub fn grad_sigma(&self) -> f32 {
        self.grad_sigma
    }

    /// W(r) in 1/m^3.
    #[inline]
    pub fn w(&self, r: f32) -> f32 {
        let q = r * self.inv_h;
        if q <= 0.5 {
            self.sigma * (6.0 * q * q * (q - 1.0) + 1.0)
        } else if q <= 1.0 {
            let t = 1.0 - q;
            self.sigma * 2.0 * t * t * t
        } else {
            0.0
        }
    }

    /// W(0), the self contribution of the density sum.
    #[inline]
    pub fn w_zero(&self) -> f32 {
        self.sigma
    }

    /// `spacing^d sum_j W(x_j)` over the points x_j of the cubic (2D: square) lattice of
    /// `spacing` around one of its points, that point included: the density of a particle
    /// inside that lattice over `m / spacing^d` (dimensionless). At h = 2 spacings it is
    /// 1.000862 in 2D and 0.999972 in 3D, not 1: the lattice's quadrature of the kernel's
    /// integral.
    pub fn lattice_sum(&self, spacing: f32, dimensions: u32) -> f32 {
        let reach = (self.h / spacing).ceil() as i32;
        self.slab_sum(spacing, dimensions, -reach..=reach)
    }

    /// `spacing^d sum_j W(x_j)` over the points `(i, k)` (3D: `(i, j, k)`) times `spacing` of
    /// the lattice with `k` in `layers` and the other offsets across the support: a slab of
    /// the lattice, parallel to a wall, seen from its origin. [`Self::lattice_sum`] is the
    /// whole lattice; `passes::wall_calibration` a wall's first layers, `0..=layers - 1`.
    pub fn slab_sum(&self, spacing: f32, dimensions: u32, layers: std::ops::RangeInclusive<i32>) -> f32 {
        let reach = (self.h / spacing).ceil() as i32;
        let depth = if dimensions == 2 { 0 } else { reach };
        let mut sum = 0.0f64;
        for k in layers {
            for j in -depth..=depth {
                for i in -reach..=reach {
                    // In 2D j = 0: (i, 0, k) is as far from the origin as the plane's (i, k).
                    let r = Vec3::new(i as f32, j as f32, k as f32) * spacing;
                    sum += self.w(r.length()) as f64;
                }
            }
        }
        (sum * (spacing as f64).powi(dimensions as i32)) as f32
    }

    /// The gradient of W with respect to x_i, for `r = x_i - x_j`, in 1/m^4.
    /// Antisymmetric: `grad_w(-r) = -grad_w(r)`; zero at r = 0 and for |r| >= h.
    #[inline]
    pub fn grad_w(&self, r: Vec3) -> Vec3 {
        let c = self.grad_coef(r);
        if c == 0.0 {
            Vec3::ZERO
        } else {
            r * c
        }
    }

    /// The scalar c with `grad_w(r) = c r` (1/m^5): what a neighbour list stores per pair
    /// so the passes skip the square root and the division.
    #[inline]
    pub fn grad_coef(&self, r: Vec3) -> f32 {
        self.grad_coef_d2(r.length_squared())
    }

    /// [`CubicSpline::grad_coef`] from the squared distance `d2 = |r|^2`.
    #[inline]
    pub fn grad_coef_d2(&self, d2: f32) -> f32 {
        // Both branches computed and one selected (no jumps, so a loop over pairs
        // vectorises); the value is the same as branching.
        let d = d2.sqrt();
        let q = d * self.inv_h;
        let t = 1.0 - q;
        let f = if q <= 0.5 { q * (3.0 * q - 2.0) } else { -t * t };
        let c = self.grad_sigma * f / d;
        if d2 >= self.h2 || d2 <= COINCIDENT * self.h2 {
            0.0
        } else {
            c
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The lattice sum at h = 2 spacings against its closed form: the point itself, the
    /// nearest ring at q = 1/2 and the diagonals (2D: 4 of each at q = 1/2 and 1/sqrt 2; 3D:
    /// 6 at 1/2, 12 at 1/sqrt 2, 8 at sqrt 3 / 2), the next ring at q = 1 adding nothing.
    #[test]
    fn lattice_sum_at_two_spacings() {
        let far = |q: f64| 2.0 * (1.0 - q).powi(3);
        let near = |q: f64| 6.0 * q * q * (q - 1.0) + 1.0;
        let two = 40.0 / (7.0 * std::f64::consts::PI * 4.0) * (1.0 + 4.0 * near(0.5) + 4.0 * far(0.5f64.sqrt()));
        let three = (1.0 + 6.0 * near(0.5) + 12.0 * far(0.5f64.sqrt()) + 8.0 * far(0.75f64.sqrt())) / std::f64::consts::PI;
        for (d, expected) in [(2, two), (3, three)] {
            let got = CubicSpline::with_dimensions(0.2, d).lattice_sum(0.1, d) as f64;
            assert!((got - expected).abs() < 2e-6, "{d}D: {got} against {expected}");
        }
        assert!((two - 1.000862).abs() < 1e-6 && (three - 0.999972).abs() < 1e-6, "{two} {three}");
    }

    /// The integral of W over the ball of radius h is 1 (radial quadrature in f64).
    #[test]
    fn kernel_integrates_to_one() {
        let k = CubicSpline::new(0.18);
        let n = 20_000;
        let dr = k.h as f64 / n as f64;
        let integral: f64 = (0..n)
            .map(|i| {
                let r = (i as f64 + 0.5) * dr;
                4.0 * std::f64::consts::PI * r * r * k.w(r as f32) as f64 * dr
            })
            .sum();
        assert!((integral - 1.0).abs() < 1e-5, "integral of W = {integral}");
    }

    /// The 2D kernel integrates to 1 over the disc of radius h.
    #[test]
    fn kernel_2d_integrates_to_one() {
        let k = CubicSpline::with_dimensions(0.18, 2);
        let n = 20_000;
        let dr = k.h as f64 / n as f64;
        let integral: f64 = (0..n)
            .map(|i| {
                let r = (i as f64 + 0.5) * dr;
                2.0 * std::f64::consts::PI * r * k.w(r as f32) as f64 * dr
            })
            .sum();
        assert!((integral - 1.0).abs() < 1e-5, "integral of W = {integral}");
    }

    /// The gradient is the derivative of W (central differences) and antisymmetric, in 3D
    /// and in the plane.
    #[test]
    fn gradient_is_derivative_and_antisymmetric() {
        gradient_check(CubicSpline::new(0.18), Vec3::new(0.3, -0.5, 0.81).normalize());
        gradient_check(CubicSpline::with_dimensions(0.18, 2), Vec3::new(0.6, -0.8, 0.0));
    }

    fn gradient_check(k: CubicSpline, dir: Vec3) {
        for i in 1..40 {
            let r = k.h * i as f32 / 40.0;
            let g = k.grad_w(dir * r);
            let eps = 1e-4 * k.h;
            let dw = (k.w(r + eps) - k.w(r - eps)) / (2.0 * eps);
            assert!((g.dot(dir) - dw).abs() <= 2e-3 * k.grad_sigma, "r = {r}: {} vs {dw}", g.dot(dir));
            assert!(g.cross(dir).length() <= 1e-3 * g.length() + 1e-6, "gradient not radial");
            assert_eq!(k.grad_w(-dir * r), -g, "gradient not antisymmetric at r = {r}");
        }
        assert_eq!(k.grad_w(Vec3::ZERO), Vec3::ZERO);
        assert_eq!(k.grad_w(Vec3::X * k.h), Vec3::ZERO);
        assert_eq!(k.w(k.h * 1.01), 0.0);
    }

    /// On a cubic lattice of spacing h/2, the sum of V W is 1 to within 1e-4
    /// (about 0.99997, as the reference notes predict), and the sum of V grad W is zero.
    #[test]
    fn lattice_sum_is_one() {
        let s = 0.09_f32;
        let k = CubicSpline::new(2.0 * s);
        let v = s * s * s;
        let mut sum = 0.0f64;
        let mut grad = Vec3::ZERO;
        for x in -3..=3 {
            for y in -3..=3 {
                for z in -3..=3 {
                    let r = Vec3::new(x as f32, y as f32, z as f32) * s;
                    sum += (v * k.w(r.length())) as f64;
                    grad += v * k.grad_w(r);
                }
            }
        }
        assert!((sum - 0.99997).abs() < 1e-4, "lattice sum = {sum}");
        assert!((k.lattice_sum(s, 3) as f64 - sum).abs() < 1e-6);
        assert!(grad.length() < 1e-5, "lattice gradient sum = {grad}");
    }

    /// On the square lattice of spacing h/2, the 2D kernel's sum of A W (A = spacing^2) is
    /// 1.00086 (computed in f64 beside this test: the 2D lattice's error is larger than
    /// the 3D one's, 3e-5), held to 2e-4 of that, and the sum of A grad W is zero.
    #[test]
    fn lattice_sum_2d_is_one() {
        let s = 0.09_f32;
        let k = CubicSpline::with_dimensions(2.0 * s, 2);
        let a = s * s;
        let mut sum = 0.0f64;
        let mut grad = Vec3::ZERO;
        for x in -3..=3 {
            for y in -3..=3 {
                let r = Vec3::new(x as f32, y as f32, 0.0) * s;
                sum += (a * k.w(r.length())) as f64;
                grad += a * k.grad_w(r);
            }
        }
        assert!((sum - 1.00086).abs() < 2e-4, "lattice sum = {sum}");
        assert!((k.lattice_sum(s, 2) as f64 - sum).abs() < 1e-6);
        assert!(grad.length() < 1e-5, "lattice gradient sum = {grad}");
    }
}
