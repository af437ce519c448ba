//! Prescribed motion of an obstacle (`[obstacle.motion]`): a sine (the piston and flap wave
//! makers) or key frames, linear between them. A motion is a rigid pose per instant, a
//! translation `offset(t)` and a rotation by `angle(t)` about `axis` through the pivot
//! (the obstacle's centre unless given), applied to the obstacle as it was built:
//! `x(t) = pivot + offset(t) + R(angle(t)) (x_0 - pivot)`.
//!
//! The solver places the moving samples at the pose of the step's start and gives them the
//! step's mean velocity `(x(t + dt) - x(t)) / dt`, which enters the pressure equation's
//! source term and the wall friction (`crate::passes`): the density the solve predicts is
//! the one the fluid has when the wall has moved on, exactly for key frames.

use super::Scene;
use glam::{Quat, Vec3};
use serde::{Deserialize, Serialize};

/// `[obstacle.motion]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Motion {
    /// `"sine"` or `"keyframes"`.
    #[serde(rename = "type")]
    pub kind: MotionKind,
    /// A sine's translation amplitude, m (half the stroke): `offset = amplitude sin(phi(t))`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub amplitude: Option<[f32; 3]>,
    /// A sine's rotation amplitude, degrees: `angle = angle sin(phi(t))`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub angle: Option<f32>,
    /// A sine's frequency, Hz: `phi(t) = 2 pi frequency (t - start) + phase`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frequency: Option<f32>,
    /// A sine's phase, degrees (default 0).
    #[serde(default)]
    pub phase: f32,
    /// When a sine starts, s (default 0); before it the obstacle holds its pose at `start`.
    #[serde(default)]
    pub start: f32,
    /// A sine's ramp, s (default 0): the amplitude grows linearly from 0 over this time
    /// after `start` (a wave maker's soft start).
    #[serde(default)]
    pub ramp: f32,
    /// Key frames' times, s, strictly increasing; the pose holds before the first and
    /// after the last.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub times: Option<Vec<f32>>,
    /// Key frames' translations, m, one per time (default none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub offsets: Option<Vec<[f32; 3]>>,
    /// Key frames' rotation angles, degrees, one per time (default none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub angles: Option<Vec<f32>>,
    /// The rotation's axis (default z, the only one a 2D scene may have).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub axis: Option<[f32; 3]>,
    /// The rotation's pivot, m (default the obstacle's box centre).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pivot: Option<[f32; 3]>,
}

/// The kinds of [`Motion`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MotionKind {
    Sine,
    Keyframes,
}

/// A rigid pose: `x = pivot + offset + rotation (x_0 - pivot)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    pub offset: Vec3,
    pub rotation: Quat,
    pub pivot: Vec3,
}

impl Pose {
    /// Where the point `x0` of the obstacle as built is in this pose.
    #[inline]
    pub fn apply(&self, x0: Vec3) -> Vec3 {
        self.pivot + self.offset + self.rotation * (x0 - self.pivot)
    }
}

/// A [`Motion`] in the scene's units (scaled lengths, radians), ready to evaluate.
#[derive(Clone, Debug, PartialEq)]
pub struct Path {
    motion: Motion,
    scale: f32,
    pivot: Vec3,
    axis: Vec3,
}

impl Path {
    /// The path of `motion` for an obstacle whose box (scaled) has centre `centre`.
    pub fn new(motion: &Motion, scale: f32, centre: Vec3) -> Self {
        let pivot = motion.pivot.map_or(centre, |p| Vec3::from(p) * scale);
        let axis = motion.axis.map_or(Vec3::Z, Vec3::from).try_normalize().unwrap_or(Vec3::Z);
        Self { motion: motion.clone(), scale, pivot, axis }
    }

    /// The pose at time `t` (s).
    pub fn pose(&self, t: f64) -> Pose {
        let (offset, angle_deg) = self.offset_angle(t);
        Pose { offset: offset * self.scale, rotation: Quat::from_axis_angle(self.axis, angle_deg.to_radians()), pivot: self.pivot }
    }

    /// The velocity at `t` of the obstacle's point now at `x`, m/s: the translation's rate
    /// plus `omega x (x - (pivot + offset))` (a key frame's segment rate, the one after a
    /// key frame at one; a sine's derivative with its ramp).
    pub fn velocity(&self, t: f64, x: Vec3) -> Vec3 {
        let m = &self.motion;
        let (rate, angle_rate) = match m.kind {
            MotionKind::Sine => {
                let f = m.frequency.unwrap_or(0.0) as f64;
                let since = t - m.start as f64;
                if since < 0.0 {
                    (Vec3::ZERO, 0.0)
                } else {
                    let w = 2.0 * std::f64::consts::PI * f;
                    let phi = w * since + (m.phase as f64).to_radians();
                    let (ramp, ramp_rate) =
                        if m.ramp > 0.0 && since < m.ramp as f64 { (since / m.ramp as f64, 1.0 / m.ramp as f64) } else { (1.0, 0.0) };
                    let ds = ramp_rate * phi.sin() + ramp * w * phi.cos();
                    let a = m.amplitude.map_or(Vec3::ZERO, Vec3::from);
                    ((a.as_dvec3() * ds).as_vec3(), (m.angle.unwrap_or(0.0) as f64 * ds) as f32)
                }
            }
            MotionKind::Keyframes => {
                let times = m.times.as_deref().unwrap_or(&[]);
                let k = times.partition_point(|&tk| (tk as f64) <= t);
                if k == 0 || k == times.len() {
                    (Vec3::ZERO, 0.0)
                } else {
                    let span = times[k] - times[k - 1];
                    let offset = |j: usize| m.offsets.as_ref().map_or(Vec3::ZERO, |o| Vec3::from(o[j]));
                    let angle = |j: usize| m.angles.as_ref().map_or(0.0, |a| a[j]);
                    ((offset(k) - offset(k - 1)) / span, (angle(k) - angle(k - 1)) / span)
                }
            }
        };
        let pose = self.pose(t);
        let omega = self.axis * angle_rate.to_radians();
        rate * self.scale + omega.cross(x - pose.pivot - pose.offset)
    }

    /// The translation (file units) and angle (degrees) at `t`, computed in f64.
    fn offset_angle(&self, t: f64) -> (Vec3, f32) {
        let m = &self.motion;
        match m.kind {
            MotionKind::Sine => {
                let f = m.frequency.unwrap_or(0.0) as f64;
                let since = (t - m.start as f64).max(0.0);
                let ramp = if m.ramp > 0.0 { (since / m.ramp as f64).min(1.0) } else { 1.0 };
                let s = ramp * (2.0 * std::f64::consts::PI * f * since + (m.phase as f64).to_radians()).sin();
                let a = m.amplitude.map_or(Vec3::ZERO, Vec3::from);
                ((a.as_dvec3() * s).as_vec3(), (m.angle.unwrap_or(0.0) as f64 * s) as f32)
            }
            MotionKind::Keyframes => {
                let times = m.times.as_deref().unwrap_or(&[]);
                let offset = |k: usize| m.offsets.as_ref().map_or(Vec3::ZERO, |o| Vec3::from(o[k]));
                let angle = |k: usize| m.angles.as_ref().map_or(0.0, |a| a[k]);
                let k = times.partition_point(|&tk| (tk as f64) <= t);
                if k == 0 {
                    return (offset(0), angle(0));
                }
                if k == times.len() {
                    return (offset(k - 1), angle(k - 1));
                }
                let (t0, t1) = (times[k - 1] as f64, times[k] as f64);
                let u = ((t - t0) / (t1 - t0)) as f32;
                (offset(k - 1).lerp(offset(k), u), angle(k - 1) + u * (angle(k) - angle(k - 1)))
            }
        }
    }

    /// What is wrong with this motion in `scene`, if anything (`k`: the obstacle's index).
    fn check(&self, scene: &Scene, k: usize) -> Result<(), String> {
        let m = &self.motion;
        let planar = scene.is_planar();
        let finite3 = |v: &[f32; 3]| v.iter().all(|c| c.is_finite());
        let what = format!("obstacle {k}: motion");
        let axis = m.axis.unwrap_or([0.0, 0.0, 1.0]);
        if !finite3(&axis) || Vec3::from(axis).length() < 1e-6 {
            return Err(format!("{what}.axis must be a finite, non-zero vector"));
        }
        if planar && m.axis.is_some() {
            return Err(format!("{what}.axis does not apply in a 2D scene (its rotation is in the x-y plane)"));
        }
        if m.pivot.is_some_and(|p| !finite3(&p)) {
            return Err(format!("{what}.pivot must be finite"));
        }
        let in_plane = |v: &[f32; 3]| !planar || v[2] == 0.0;
        match m.kind {
            MotionKind::Sine => {
                if m.times.is_some() || m.offsets.is_some() || m.angles.is_some() {
                    return Err(format!("{what}: times, offsets and angles belong to type = \"keyframes\", not \"sine\""));
                }
                let f = m.frequency.ok_or(format!("{what}: a sine needs frequency (Hz)"))?;
                if !(f.is_finite() && f > 0.0) {
                    return Err(format!("{what}.frequency must be a positive number of Hz, not {f}"));
                }
                if m.amplitude.is_none() && m.angle.is_none() {
                    return Err(format!("{what}: a sine needs amplitude (m) or angle (degrees)"));
                }
                if m.amplitude.is_some_and(|a| !finite3(&a) || !in_plane(&a)) {
                    return Err(format!("{what}.amplitude must be finite{}", if planar { " with no z in a 2D scene" } else { "" }));
                }
                if m.angle.is_some_and(|a| !a.is_finite()) || !m.phase.is_finite() {
                    return Err(format!("{what}: angle and phase must be finite"));
                }
                if !(m.start.is_finite() && m.start >= 0.0 && m.ramp.is_finite() && m.ramp >= 0.0) {
                    return Err(format!("{what}: start and ramp must be finite and not negative"));
                }
            }
            MotionKind::Keyframes => {
                if m.amplitude.is_some() || m.angle.is_some() || m.frequency.is_some() || m.start != 0.0 || m.ramp != 0.0 || m.phase != 0.0
                {
                    return Err(format!("{what}: amplitude, angle, frequency, phase, start and ramp belong to type = \"sine\""));
                }
                let times = m.times.as_deref().ok_or(format!("{what}: key frames need times (s)"))?;
                if times.is_empty() || times.iter().any(|t| !t.is_finite()) || times.windows(2).any(|w| w[1] <= w[0]) {
                    return Err(format!("{what}.times must be finite and strictly increasing, at least one"));
                }
                if m.offsets.is_none() && m.angles.is_none() {
                    return Err(format!("{what}: key frames need offsets (m) or angles (degrees)"));
                }
                if let Some(o) = &m.offsets {
                    if o.len() != times.len() {
                        return Err(format!("{what}: {} offsets for {} times", o.len(), times.len()));
                    }
                    if let Some(j) = o.iter().position(|v| !finite3(v) || !in_plane(v)) {
                        return Err(format!("{what}.offsets[{j}] must be finite{}", if planar { " with no z in a 2D scene" } else { "" }));
                    }
                }
                if let Some(a) = &m.angles {
                    if a.len() != times.len() {
                        return Err(format!("{what}: {} angles for {} times", a.len(), times.len()));
                    }
                    if a.iter().any(|v| !v.is_finite()) {
                        return Err(format!("{what}.angles must be finite"));
                    }
                }
            }
        }
        Ok(())
    }

    /// The times at which [`Self::check_reach`] looks at the pose: the key frames, and 64
    /// points a period of a sine over its first period after the ramp.
    fn probe_times(&self) -> Vec<f64> {
        let m = &self.motion;
        match m.kind {
            MotionKind::Keyframes => m.times.iter().flatten().map(|&t| t as f64).collect(),
            MotionKind::Sine => {
                let (start, period) = ((m.start + m.ramp) as f64, 1.0 / m.frequency.unwrap_or(1.0) as f64);
                (0..=64).map(|i| start + period * i as f64 / 64.0).collect()
            }
        }
    }
}

impl Scene {
    /// The path of obstacle `k`, if it moves.
    pub fn path_of(&self, k: usize) -> Option<Path> {
        let o = &self.obstacles[k];
        let (lo, hi) = self.extent(o.min, o.max);
        o.motion.as_ref().map(|m| Path::new(m, self.simulation.scale, 0.5 * (lo + hi)))
    }

    /// Whether any obstacle moves (on a path or as a body).
    pub fn has_moving_parts(&self) -> bool {
        self.obstacles.iter().any(|o| o.moves())
    }

    /// What is wrong with the obstacles' motions, if anything: a motion's own keys, its
    /// box's corners leaving the domain and its walls on the way, a boundary model other
    /// than mirrored (its boundary pressures are not moved with the wall yet). (A pressure
    /// probe on a moving obstacle is refused with the probes.)
    pub(super) fn check_motions(&self) -> Result<(), String> {
        for k in (0..self.obstacles.len()).filter(|&k| self.obstacles[k].motion.is_some()) {
            let path = self.path_of(k).expect("moves");
            path.check(self, k)?;
            if self.solver.boundary_pressure == crate::BoundaryPressure::Solved {
                return Err(format!(
                    "obstacle {k} moves: moving obstacles need solver.boundary_pressure = \"mirrored\" or \"extrapolated\" \
                     (the solved boundary pressure does not follow a moving wall yet)"
                ));
            }
            let o = &self.obstacles[k];
            let (lo, hi) = self.extent(o.min, o.max);
            let (dmin, dmax) = self.domain_box();
            let wall = self.domain.wall_layers as f32 * self.simulation.spacing;
            let (reach_lo, reach_hi) = (dmin - Vec3::splat(wall), dmax + Vec3::new(wall, 0.0, wall));
            for t in path.probe_times() {
                let pose = path.pose(t);
                for c in 0..8 {
                    let corner = Vec3::new([lo.x, hi.x][c & 1], [lo.y, hi.y][c >> 1 & 1], [lo.z, hi.z][c >> 2 & 1]);
                    let at = pose.apply(corner);
                    if !(at.cmpge(reach_lo).all() && at.cmple(reach_hi).all()) {
                        return Err(format!(
                            "obstacle {k}'s motion takes its corner {} to {} at t = {t:.3} s, outside the domain and its walls",
                            self.show(&corner.to_array()),
                            self.show(&at.to_array())
                        ));
                    }
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sine() -> Motion {
        Motion {
            kind: MotionKind::Sine,
            amplitude: Some([0.1, 0.0, 0.0]),
            angle: None,
            frequency: Some(0.5),
            phase: 0.0,
            start: 1.0,
            ramp: 0.0,
            times: None,
            offsets: None,
            angles: None,
            axis: None,
            pivot: None,
        }
    }

    #[test]
    fn a_sine_holds_before_its_start_and_swings_after() {
        let p = Path::new(&sine(), 2.0, Vec3::ZERO);
        assert_eq!(p.pose(0.5).offset, Vec3::ZERO);
        // A quarter period after the start: the full amplitude, scaled.
        assert!((p.pose(1.5).offset.x - 0.2).abs() < 1e-6);
        assert!((p.pose(2.5).offset.x + 0.2).abs() < 1e-6);
    }

    /// The velocity is the pose's rate: a central difference of the position of a point,
    /// for a sine with translation, rotation and a ramp, and for key frames.
    #[test]
    fn the_velocity_is_the_rate_of_the_pose() {
        let m = Motion { angle: Some(20.0), ramp: 0.5, pivot: Some([0.1, 0.2, 0.0]), ..sine() };
        let p = Path::new(&m, 1.5, Vec3::ZERO);
        let x0 = Vec3::new(0.4, -0.3, 0.0);
        for t in [0.5, 1.2, 1.7, 2.9] {
            let h = 1e-4;
            let diff = (p.pose(t + h).apply(x0) - p.pose(t - h).apply(x0)) / (2.0 * h as f32);
            let v = p.velocity(t, p.pose(t).apply(x0));
            assert!((v - diff).length() < 2e-3 * diff.length().max(0.1), "t {t}: {v} against {diff}");
        }
    }

    #[test]
    fn key_frames_are_linear_between_and_held_outside() {
        let m = Motion {
            kind: MotionKind::Keyframes,
            amplitude: None,
            frequency: None,
            times: Some(vec![1.0, 3.0]),
            offsets: Some(vec![[0.0, 0.0, 0.0], [1.0, 2.0, 0.0]]),
            angles: Some(vec![0.0, 90.0]),
            pivot: Some([1.0, 0.0, 0.0]),
            ..sine()
        };
        let p = Path::new(&m, 1.0, Vec3::ZERO);
        assert_eq!(p.pose(0.0).offset, Vec3::ZERO);
        assert!(p.pose(2.0).offset.abs_diff_eq(Vec3::new(0.5, 1.0, 0.0), 1e-6));
        assert!(p.pose(9.0).offset.abs_diff_eq(Vec3::new(1.0, 2.0, 0.0), 1e-6));
        // A quarter turn about z through (1, 0, 0), then the offset: (2, 0) -> (1, 1) + (1, 2).
        assert!(p.pose(3.0).apply(Vec3::new(2.0, 0.0, 0.0)).abs_diff_eq(Vec3::new(2.0, 3.0, 0.0), 1e-5));
    }
}
