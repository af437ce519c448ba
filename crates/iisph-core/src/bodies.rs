//! Rigid bodies coupled both ways with the fluid (Akinci et al. 2012, "Versatile rigid-fluid
//! coupling for incompressible SPH"), integrated by rapier (rapier2d for 2D scenes,
//! rapier3d for 3D): contacts between bodies, with the container's walls and floor and with
//! the still obstacles are rapier's.
//!
//! A body (`[obstacle.body]`, `crate::scene::BodySpec`) is a moving obstacle whose pose
//! comes from here rather than from a path. Each step, on every backend:
//!
//! 1. its boundary particles are placed at the body's pose at the step's start and given
//!    its rigid velocity there, `v + omega x (x - c)` (in the source term and the wall
//!    friction, as an obstacle on a path);
//! 2. after the pressure solve the fluid's force on each of its particles is the reaction to
//!    the terms the fluid's integration takes from it (`crate::passes::moving_forces`; on
//!    the GPU its twin `moving_forces.wgsl`, read back), summed in a fixed order on the
//!    host into a force and a torque about the centre of mass;
//! 3. rapier advances the body over the step with that force, its weight and its contacts
//!    (semi-implicit Euler); the next step's placement reads the new pose.
//!
//! A rejected step is retaken from the state [`Bodies::keep`] kept. A checkpoint holds each
//! body's pose and velocities; rapier's contact caches are not kept, so a resume is bitwise
//! only while no body touches another or a wall.

use crate::scene::{Pose, Scene, Shape, Solid};
use glam::{DVec3, Quat, Vec3};

/// The fluid's force on a body over a step: pressure and friction apart, each with its
/// torque about the body's centre of mass. N and N m (2D: per metre of depth).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Wrench {
    pub pressure: DVec3,
    pub friction: DVec3,
    pub pressure_torque: DVec3,
    pub friction_torque: DVec3,
}

/// A body's state: where it is and how it moves.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyState {
    /// The scene's index of its obstacle.
    pub obstacle: usize,
    /// Its centre of mass, m.
    pub centre: Vec3,
    /// Its rotation from the obstacle as built.
    pub rotation: Quat,
    /// The velocity of its centre of mass, m/s, and its angular velocity, rad/s.
    pub velocity: Vec3,
    pub omega: Vec3,
    /// Its mass, kg (2D: kg/m).
    pub mass: f32,
    /// The fluid's force on it in the last step taken.
    pub wrench: Wrench,
    /// The fluid's force on it averaged over the steps since [`Bodies::mark`] (each
    /// weighted by its length: the impulse over the time), the last step's before any.
    /// One step's force scatters widely, and a short step's (a frame's last) reads low:
    /// this mean is what `bodies.csv` and Python report.
    pub mean: Wrench,
}

/// The `bodies.csv` columns after `time` for `scene`'s bodies, obstacle by obstacle
/// (`obstacle.N.` and): the centre of mass `x y [z]`; the rotation, `angle` in degrees in
/// 2D, the quaternion `qw qx qy qz` in 3D; the velocity `vx vy [vz]`; the angular velocity
/// in degrees/s, `wz` in 2D, `wx wy wz` in 3D; the fluid's force `fx fy [fz]` (pressure and
/// friction together, N; 2D N/m) and its torque about the centre of mass `tz` or `tx ty tz`,
/// both averaged over the steps since the last row ([`BodyState::mean`]).
pub fn columns(scene: &Scene) -> Vec<String> {
    let planar = scene.is_planar();
    let (xyz, rot, w): (&[&str], &[&str], &[&str]) =
        if planar { (&["x", "y"], &["angle"], &["z"]) } else { (&["x", "y", "z"], &["qw", "qx", "qy", "qz"], &["x", "y", "z"]) };
    let mut out = Vec::new();
    for k in (0..scene.obstacles.len()).filter(|&k| scene.obstacles[k].body.is_some()) {
        let mut col = |s: String| out.push(format!("obstacle.{k}.{s}"));
        xyz.iter().for_each(|a| col(a.to_string()));
        rot.iter().for_each(|a| col(a.to_string()));
        xyz.iter().for_each(|a| col(format!("v{a}")));
        w.iter().for_each(|a| col(format!("w{a}")));
        xyz.iter().for_each(|a| col(format!("f{a}")));
        w.iter().for_each(|a| col(format!("t{a}")));
    }
    out
}

impl Wrench {
    fn scaled(&self, s: f64) -> Self {
        Self {
            pressure: self.pressure * s,
            friction: self.friction * s,
            pressure_torque: self.pressure_torque * s,
            friction_torque: self.friction_torque * s,
        }
    }

    fn add(&mut self, o: &Self) {
        self.pressure += o.pressure;
        self.friction += o.friction;
        self.pressure_torque += o.pressure_torque;
        self.friction_torque += o.friction_torque;
    }
}

impl BodyState {
    /// Its [`columns`]' values.
    pub fn values(&self, planar: bool) -> Vec<f64> {
        let d = |v: Vec3| if planar { vec![v.x as f64, v.y as f64] } else { v.as_dvec3().to_array().to_vec() };
        let a = |v: Vec3| if planar { vec![v.z.to_degrees() as f64] } else { v.as_dvec3().to_array().map(f64::to_degrees).to_vec() };
        let q = self.rotation;
        let rotation = if planar {
            let (axis, angle) = q.to_axis_angle();
            vec![(angle * axis.z.signum()).to_degrees() as f64]
        } else {
            vec![q.w as f64, q.x as f64, q.y as f64, q.z as f64]
        };
        let w = &self.mean;
        let (f, t) = (w.pressure + w.friction, w.pressure_torque + w.friction_torque);
        let t = if planar { vec![t.z] } else { t.to_array().to_vec() };
        [d(self.centre), rotation, d(self.velocity), a(self.omega), d(f.as_vec3()), t].concat()
    }

    /// The velocity of the body's point at `x`, m/s: `v + omega x (x - c)`.
    pub fn velocity_at(&self, x: Vec3) -> Vec3 {
        self.velocity + self.omega.cross(x - self.centre)
    }
}

/// How a body's collider is shaped, about its pivot (the obstacle's box centre as built).
#[derive(Clone, Debug)]
enum Form {
    Cuboid(Vec3),
    Ball(f32),
    /// Half height, radius, axis (0, 1, 2).
    Cylinder(f32, f32, usize),
    /// The convex hull of these points (a mesh's vertices, a polygon's corners).
    Hull(Vec<Vec3>),
    /// A closed triangle mesh (static obstacles only: a body takes its hull).
    Triangles(Vec<Vec3>, Vec<[u32; 3]>),
    /// A closed polygon's corners in order (2D static obstacles only).
    Loop(Vec<Vec3>),
}

/// The form of `solid`'s collider about its centre, for a body (`dynamic`: convex hulls for
/// meshes and polygons) or a still obstacle (their own triangles or edges).
fn form(solid: &Solid, dynamic: bool) -> Form {
    let c = solid.centre();
    match solid.shape {
        Shape::Box => Form::Cuboid(0.5 * (solid.hi - solid.lo)),
        Shape::Sphere => Form::Ball(solid.radius()),
        Shape::Cylinder => Form::Cylinder(0.5 * (solid.hi - solid.lo)[solid.axis], solid.radius(), solid.axis),
        Shape::Mesh => {
            let tris: Vec<[DVec3; 3]> = solid.mesh.map(|m| m.placed(solid.lo, solid.hi).collect()).unwrap_or_default();
            let points: Vec<Vec3> = tris.iter().flatten().map(|p| p.as_vec3() - c).collect();
            if dynamic {
                Form::Hull(points)
            } else {
                let index = (0..tris.len() as u32).map(|t| [3 * t, 3 * t + 1, 3 * t + 2]).collect();
                Form::Triangles(points, index)
            }
        }
        Shape::Polygon => {
            let corners: Vec<Vec3> =
                solid.polygon.map(|p| p.placed(solid.lo, solid.hi).map(|[a, _]| a.as_vec3() - c).collect()).unwrap_or_default();
            if dynamic {
                Form::Hull(corners)
            } else {
                Form::Loop(corners)
            }
        }
    }
}

/// The rapier world of one dimension. Both are written once, here, over the prelude of
/// rapier2d or rapier3d and the few conversions that differ.
macro_rules! rapier_world {
    () => {
        use super::{BodyState, Form, Wrench};
        use glam::{Quat, Vec3};

        /// Everything rapier keeps between steps (cloned to keep a state for a retake).
        #[derive(Clone)]
        pub struct World {
            bodies: RigidBodySet,
            colliders: ColliderSet,
            islands: IslandManager,
            broad: BroadPhaseBvh,
            narrow: NarrowPhase,
            impulse: ImpulseJointSet,
            multibody: MultibodyJointSet,
            ccd: CCDSolver,
            gravity: Vector<Real>,
            handles: Vec<RigidBodyHandle>,
            /// Every collider's contact skin, m ([`super::SKIN`]).
            skin: Real,
        }

        impl World {
            pub fn new(gravity: Vec3, skin: Real) -> Self {
                Self {
                    bodies: RigidBodySet::new(),
                    colliders: ColliderSet::new(),
                    islands: IslandManager::new(),
                    broad: BroadPhaseBvh::new(),
                    narrow: NarrowPhase::new(),
                    impulse: ImpulseJointSet::new(),
                    multibody: MultibodyJointSet::new(),
                    ccd: CCDSolver::new(),
                    gravity: vec(gravity),
                    handles: Vec::new(),
                    skin,
                }
            }

            /// A still half-space: the points `x` with `(x - at) . normal >= 0` are free.
            pub fn add_wall(&mut self, at: Vec3, normal: Vec3) {
                let c = ColliderBuilder::halfspace(Unit::new_normalize(vec(normal))).translation(vec(at)).contact_skin(self.skin);
                self.colliders.insert(c);
            }

            /// A still obstacle of `form` centred at `centre`.
            pub fn add_still(&mut self, form: &Form, centre: Vec3) {
                if let Some(c) = collider(form) {
                    self.colliders.insert(c.translation(vec(centre)).contact_skin(self.skin));
                }
            }

            /// A body of `form` about `pivot`, with a density or a mass, its start's rotation
            /// and velocities. Never asleep: the fluid's forces reach it every step.
            pub fn add_body(&mut self, form: &Form, pivot: Vec3, density: Option<f32>, mass: Option<f32>, start: (Quat, Vec3, Vec3)) {
                let (rotation, v, omega) = start;
                let body = RigidBodyBuilder::dynamic()
                    .pose(isometry(pivot, rotation))
                    .linvel(vec(v))
                    .angvel(angular(omega))
                    .can_sleep(false)
                    .build();
                let handle = self.bodies.insert(body);
                let c = collider(form).expect("a body's form has a collider").contact_skin(self.skin);
                let c = match (density, mass) {
                    (_, Some(m)) => c.mass(m),
                    (Some(d), _) => c.density(d),
                    _ => c,
                };
                self.colliders.insert_with_parent(c, handle, &mut self.bodies);
                self.handles.push(handle);
            }

            /// Advances the world by `dt` with the fluid's force and torque on each body.
            pub fn step(&mut self, dt: f32, wrenches: &[Wrench]) {
                for (h, w) in self.handles.iter().zip(wrenches) {
                    let b = &mut self.bodies[*h];
                    b.reset_forces(false);
                    b.reset_torques(false);
                    b.add_force(vec((w.pressure + w.friction).as_vec3()), true);
                    b.add_torque(torque((w.pressure_torque + w.friction_torque).as_vec3()), true);
                }
                let params = IntegrationParameters { dt, ..IntegrationParameters::default() };
                PhysicsPipeline::new().step(
                    &self.gravity,
                    &params,
                    &mut self.islands,
                    &mut self.broad,
                    &mut self.narrow,
                    &mut self.bodies,
                    &mut self.colliders,
                    &mut self.impulse,
                    &mut self.multibody,
                    &mut self.ccd,
                    &(),
                    &(),
                );
            }

            /// Body `k`'s pose (translation of its pivot and rotation), centre of mass,
            /// velocities and mass.
            pub fn state(&self, k: usize) -> (Vec3, BodyState) {
                let b = &self.bodies[self.handles[k]];
                let (t, q) = unisometry(b.position());
                let s = BodyState {
                    obstacle: 0,
                    centre: unvec(&b.center_of_mass().coords),
                    rotation: q,
                    velocity: unvec(b.linvel()),
                    omega: unangular(b.angvel()),
                    mass: b.mass(),
                    wrench: Wrench::default(),
                    mean: Wrench::default(),
                };
                (t, s)
            }

            /// Puts body `k` at a pose with velocities (a checkpoint's).
            pub fn set_state(&mut self, k: usize, translation: Vec3, rotation: Quat, v: Vec3, omega: Vec3) {
                let b = &mut self.bodies[self.handles[k]];
                b.set_position(isometry(translation, rotation), true);
                b.set_linvel(vec(v), true);
                b.set_angvel(angular(omega), true);
            }
        }
    };
}

/// rapier2d: bodies in the x-y plane, turning about z.
mod planar {
    use rapier2d::na::Unit;
    use rapier2d::prelude::*;

    fn vec(v: Vec3) -> Vector<Real> {
        vector![v.x, v.y]
    }
    fn unvec(v: &Vector<Real>) -> Vec3 {
        Vec3::new(v.x, v.y, 0.0)
    }
    fn angular(omega: Vec3) -> Real {
        omega.z
    }
    fn unangular(w: Real) -> Vec3 {
        Vec3::new(0.0, 0.0, w)
    }
    fn torque(t: Vec3) -> Real {
        t.z
    }
    fn isometry(t: Vec3, q: Quat) -> Isometry<Real> {
        let (axis, angle) = q.to_axis_angle();
        Isometry::new(vec(t), angle * axis.z.signum())
    }
    fn unisometry(p: &Isometry<Real>) -> (Vec3, Quat) {
        (unvec(&p.translation.vector), Quat::from_rotation_z(p.rotation.angle()))
    }
    fn points(p: &[Vec3]) -> Vec<Point<Real>> {
        p.iter().map(|v| point![v.x, v.y]).collect()
    }
    fn collider(form: &Form) -> Option<ColliderBuilder> {
        match form {
            Form::Cuboid(h) => Some(ColliderBuilder::cuboid(h.x, h.y)),
            Form::Ball(r) => Some(ColliderBuilder::ball(*r)),
            Form::Hull(p) => ColliderBuilder::convex_hull(&points(p)),
            Form::Loop(p) => {
                let n = p.len() as u32;
                Some(ColliderBuilder::polyline(points(p), Some((0..n).map(|i| [i, (i + 1) % n]).collect())))
            }
            Form::Cylinder(..) | Form::Triangles(..) => None,
        }
    }

    rapier_world!();
}

/// rapier3d.
mod spatial {
    use rapier3d::na::{Quaternion, Unit, UnitQuaternion};
    use rapier3d::prelude::*;

    fn vec(v: Vec3) -> Vector<Real> {
        vector![v.x, v.y, v.z]
    }
    fn unvec(v: &Vector<Real>) -> Vec3 {
        Vec3::new(v.x, v.y, v.z)
    }
    fn angular(omega: Vec3) -> Vector<Real> {
        vec(omega)
    }
    fn unangular(w: &Vector<Real>) -> Vec3 {
        unvec(w)
    }
    fn torque(t: Vec3) -> Vector<Real> {
        vec(t)
    }
    fn isometry(t: Vec3, q: Quat) -> Isometry<Real> {
        let r = UnitQuaternion::from_quaternion(Quaternion::new(q.w, q.x, q.y, q.z));
        Isometry::from_parts(Translation::from(vec(t)), r)
    }
    fn unisometry(p: &Isometry<Real>) -> (Vec3, Quat) {
        let q = p.rotation.quaternion();
        (unvec(&p.translation.vector), Quat::from_xyzw(q.i, q.j, q.k, q.w))
    }
    fn points(p: &[Vec3]) -> Vec<Point<Real>> {
        p.iter().map(|v| point![v.x, v.y, v.z]).collect()
    }
    fn collider(form: &Form) -> Option<ColliderBuilder> {
        let quarter = std::f32::consts::FRAC_PI_2;
        match form {
            Form::Cuboid(h) => Some(ColliderBuilder::cuboid(h.x, h.y, h.z)),
            Form::Ball(r) => Some(ColliderBuilder::ball(*r)),
            // rapier's cylinder stands along y: turned onto x or z.
            Form::Cylinder(hh, r, axis) => {
                let turn = match axis {
                    0 => vector![0.0, 0.0, quarter],
                    2 => vector![quarter, 0.0, 0.0],
                    _ => vector![0.0, 0.0, 0.0],
                };
                Some(ColliderBuilder::cylinder(*hh, *r).rotation(turn))
            }
            Form::Hull(p) => ColliderBuilder::convex_hull(&points(p)),
            Form::Triangles(p, t) => ColliderBuilder::trimesh(points(p), t.clone()).ok(),
            Form::Loop(_) => None,
        }
    }

    rapier_world!();
}

/// Every collider's contact skin, in spacings: rapier keeps two colliders this far apart
/// each, so a body stops a spacing short of a wall, an obstacle or another body, which
/// leaves room for one layer of water between their boundary particles (flush, the two
/// layers of samples would face each other half a spacing apart, with no room for the
/// water caught between them).
const SKIN: f32 = 0.5;

#[derive(Clone)]
enum World {
    Planar(planar::World),
    Spatial(spatial::World),
}

macro_rules! on_world {
    ($w:expr, $v:ident => $e:expr) => {
        match $w {
            World::Planar($v) => $e,
            World::Spatial($v) => $e,
        }
    };
}

/// The bodies of a scene: rapier's world now and as last kept, and what ties each body to
/// its obstacle.
#[derive(Clone)]
pub struct Bodies {
    now: World,
    kept: World,
    /// Per body: the scene's index of its obstacle and its pivot (the box centre as built,
    /// the origin of rapier's body frame).
    obstacles: Vec<usize>,
    pivots: Vec<Vec3>,
    /// The fluid's force on each body in the last attempted step, and as last kept.
    wrench: Vec<Wrench>,
    kept_wrench: Vec<Wrench>,
    /// The impulse on each body since [`Bodies::mark`] and the time it is over, s; as
    /// last kept.
    impulse: (Vec<Wrench>, f64),
    kept_impulse: (Vec<Wrench>, f64),
}

impl std::fmt::Debug for Bodies {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Bodies").field("obstacles", &self.obstacles).field("wrench", &self.wrench).finish()
    }
}

impl Bodies {
    /// The bodies of `scene` (None without any), in obstacle order, with the container's
    /// floor and walls and the still obstacles to collide with.
    pub fn new(scene: &Scene) -> Option<Self> {
        if !scene.has_bodies() {
            return None;
        }
        let g = Vec3::from(scene.simulation.gravity);
        let skin = SKIN * scene.simulation.spacing;
        let mut now =
            if scene.is_planar() { World::Planar(planar::World::new(g, skin)) } else { World::Spatial(spatial::World::new(g, skin)) };
        // The walls' faces: the fluid's side of their first layer (the snapped domain).
        let (lo, hi, _) = scene.snapped_domain();
        let mut walls = vec![(lo, Vec3::Y), (lo, Vec3::X), (hi, -Vec3::X)];
        if !scene.is_planar() {
            walls.extend([(lo, Vec3::Z), (hi, -Vec3::Z)]);
        }
        let (mut obstacles, mut pivots) = (Vec::new(), Vec::new());
        for (at, normal) in walls {
            on_world!(&mut now, w => w.add_wall(at, normal));
        }
        for (k, o) in scene.obstacles.iter().enumerate() {
            let solid = scene.solid(o);
            match (&o.body, &o.motion) {
                (None, None) => on_world!(&mut now, w => w.add_still(&form(&solid, false), solid.centre())),
                (Some(b), _) => {
                    let start = (b.rotation(), Vec3::from(b.velocity) * scene.simulation.scale, b.omega());
                    let f = form(&solid, true);
                    on_world!(&mut now, w => w.add_body(&f, solid.centre(), b.density, b.mass, start));
                    obstacles.push(k);
                    pivots.push(solid.centre());
                }
                // Obstacles on a path are not rapier's: they push a body through the water only.
                (None, Some(_)) => {}
            }
        }
        let n = obstacles.len();
        Some(Self {
            kept: now.clone(),
            now,
            obstacles,
            pivots,
            wrench: vec![Wrench::default(); n],
            kept_wrench: vec![Wrench::default(); n],
            impulse: (vec![Wrench::default(); n], 0.0),
            kept_impulse: (vec![Wrench::default(); n], 0.0),
        })
    }

    /// The scene's index of each body's obstacle.
    pub fn obstacles(&self) -> &[usize] {
        &self.obstacles
    }

    /// Body `k`'s pose: where its obstacle as built is now.
    pub fn pose(&self, k: usize) -> Pose {
        let (t, s) = on_world!(&self.now, w => w.state(k));
        Pose { offset: t - self.pivots[k], rotation: s.rotation, pivot: self.pivots[k] }
    }

    /// Every body's state now, with the fluid's force in the last step.
    pub fn states(&self) -> Vec<BodyState> {
        (0..self.obstacles.len())
            .map(|k| {
                let (_, s) = on_world!(&self.now, w => w.state(k));
                let (impulse, span) = &self.impulse;
                let mean = if *span > 0.0 { impulse[k].scaled(1.0 / span) } else { self.wrench[k] };
                BodyState { obstacle: self.obstacles[k], wrench: self.wrench[k], mean, ..s }
            })
            .collect()
    }

    /// Each body's centre of mass now (what the torques are about).
    pub fn centres(&self) -> Vec<Vec3> {
        (0..self.obstacles.len()).map(|k| on_world!(&self.now, w => w.state(k)).1.centre).collect()
    }

    /// The fluid's force on each body from the forces on the moving particles (placed at
    /// `x`, of the bodies `body`, `passes::moving_forces`), summed in their order in f64,
    /// the torques about each body's centre of mass.
    pub fn wrenches(&self, x: &[Vec3], body: &[Option<u32>], forces: &[[Vec3; 2]]) -> Vec<Wrench> {
        let centres = self.centres();
        let mut out = vec![Wrench::default(); centres.len()];
        for ((&xb, b), &[p, f]) in x.iter().zip(body).zip(forces) {
            let Some(k) = *b else { continue };
            let (w, arm) = (&mut out[k as usize], (xb - centres[k as usize]).as_dvec3());
            let (p, f) = (p.as_dvec3(), f.as_dvec3());
            w.pressure += p;
            w.friction += f;
            w.pressure_torque += arm.cross(p);
            w.friction_torque += arm.cross(f);
        }
        out
    }

    /// Advances the bodies over a step of `dt` under the fluid's forces `wrench`.
    pub fn advance(&mut self, dt: f32, wrench: Vec<Wrench>) {
        on_world!(&mut self.now, w => w.step(dt, &wrench));
        for (sum, w) in self.impulse.0.iter_mut().zip(&wrench) {
            sum.add(&w.scaled(dt as f64));
        }
        self.impulse.1 += dt as f64;
        self.wrench = wrench;
    }

    /// Starts the mean force ([`BodyState::mean`]) over again from the state now (kept
    /// with it: call it after an accepted step).
    pub fn mark(&mut self) {
        for s in self.impulse.0.iter_mut().chain(self.kept_impulse.0.iter_mut()) {
            *s = Wrench::default();
        }
        (self.impulse.1, self.kept_impulse.1) = (0.0, 0.0);
    }

    /// Keeps the state a retake goes back to.
    pub fn keep(&mut self) {
        self.kept = self.now.clone();
        self.kept_wrench.clone_from(&self.wrench);
        self.kept_impulse.clone_from(&self.impulse);
    }

    /// Goes back to the kept state.
    pub fn restore(&mut self) {
        self.now = self.kept.clone();
        self.wrench.clone_from(&self.kept_wrench);
        self.impulse.clone_from(&self.kept_impulse);
    }

    /// Each body's pose and velocities, for a checkpoint: translation of the pivot,
    /// rotation, velocity, angular velocity.
    pub fn save(&self) -> Vec<crate::checkpoint::BodySave> {
        (0..self.obstacles.len())
            .map(|k| {
                let (t, s) = on_world!(&self.now, w => w.state(k));
                (t, s.rotation, s.velocity, s.omega)
            })
            .collect()
    }

    /// Puts the bodies where `saved` has them (a checkpoint's [`Bodies::save`]).
    pub fn load(&mut self, saved: &[crate::checkpoint::BodySave]) {
        for (k, &(t, q, v, w)) in saved.iter().enumerate() {
            on_world!(&mut self.now, world => world.set_state(k, t, q, v, w));
        }
        self.keep();
    }
}
