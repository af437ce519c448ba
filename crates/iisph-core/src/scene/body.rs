//! Rigid bodies (`[obstacle.body]`): an obstacle of any shape that the water moves and that
//! moves the water, coupled both ways (Akinci et al. 2012) and integrated by rapier
//! (`crate::bodies`). The obstacle's box, shape and friction are the body's; this table adds
//! what the dynamics need: its mass (a density or a mass), the pose it starts in (a rotation
//! of the obstacle as built about its centre) and the velocity it starts with.

use super::{Scene, Shape};
use glam::{Quat, Vec3};
use serde::{Deserialize, Serialize};

/// `[obstacle.body]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodySpec {
    /// The body's density, kg/m^3 (2D: kg/m^3 of its area times the 1 m depth the fluid's
    /// forces are per); exactly one of `density` and `mass`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub density: Option<f32>,
    /// The body's mass, kg (2D: kg per metre of depth).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mass: Option<f32>,
    /// The velocity it starts with, m/s (default at rest).
    #[serde(default)]
    pub velocity: [f32; 3],
    /// The angular velocity it starts with, degrees/s about `axis`.
    #[serde(default)]
    pub angular_velocity: f32,
    /// The angle it starts turned by, degrees, about `axis` through its centre (the
    /// obstacle's box is where it is built before the turn).
    #[serde(default)]
    pub angle: f32,
    /// The axis of `angle` and `angular_velocity` (default z, the only one a 2D scene may
    /// have).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub axis: Option<[f32; 3]>,
}

impl BodySpec {
    fn unit_axis(&self) -> Vec3 {
        self.axis.map_or(Vec3::Z, Vec3::from).try_normalize().unwrap_or(Vec3::Z)
    }

    /// The rotation it starts in.
    pub fn rotation(&self) -> Quat {
        Quat::from_axis_angle(self.unit_axis(), self.angle.to_radians())
    }

    /// The angular velocity it starts with, rad/s.
    pub fn omega(&self) -> Vec3 {
        self.unit_axis() * self.angular_velocity.to_radians()
    }
}

impl Scene {
    /// What is wrong with obstacle `k`'s body, if anything: a mass and a density both or
    /// neither, one that is not positive, a z part or an axis in 2D, non-finite numbers, a
    /// body that also has a prescribed motion, a boundary model other than mirrored.
    pub(super) fn check_body(&self, k: usize) -> Result<(), String> {
        let o = &self.obstacles[k];
        let Some(b) = &o.body else { return Ok(()) };
        let what = format!("obstacle {k}: body");
        if o.motion.is_some() {
            return Err(format!("obstacle {k} has both a motion and a body: a body moves by the forces on it, not on a path"));
        }
        match (b.density, b.mass) {
            (Some(_), Some(_)) | (None, None) => {
                return Err(format!("{what} needs exactly one of density (kg/m^3) and mass (kg)"));
            }
            (Some(v), None) | (None, Some(v)) if !(v.is_finite() && v > 0.0) => {
                return Err(format!("{what}: its density or mass must be a positive number, not {v}"));
            }
            _ => {}
        }
        let finite = |v: &[f32; 3]| v.iter().all(|c| c.is_finite());
        if !finite(&b.velocity) || !b.angular_velocity.is_finite() || !b.angle.is_finite() {
            return Err(format!("{what}: velocity, angular_velocity and angle must be finite"));
        }
        if let Some(a) = b.axis {
            if !finite(&a) || Vec3::from(a).length() < 1e-6 {
                return Err(format!("{what}.axis must be a finite, non-zero vector"));
            }
        }
        if self.is_planar() {
            if b.axis.is_some() {
                return Err(format!("{what}.axis does not apply in a 2D scene (its rotation is in the x-y plane)"));
            }
            if b.velocity[2] != 0.0 {
                return Err(format!("{what}.velocity has no z in a 2D scene"));
            }
        }
        if o.shape == Shape::Mesh && self.solid(o).mesh.is_none() {
            return Err(format!("{what}: its mesh could not be read"));
        }
        if self.solver.boundary_pressure == crate::BoundaryPressure::Solved {
            return Err(format!(
                "obstacle {k} is a body: bodies need solver.boundary_pressure = \"mirrored\" or \"extrapolated\" (the \
                 solved boundary pressure does not follow a moving wall yet)"
            ));
        }
        Ok(())
    }

    /// Whether any obstacle is a rigid body.
    pub fn has_bodies(&self) -> bool {
        self.obstacles.iter().any(|o| o.body.is_some())
    }
}
