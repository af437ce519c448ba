//! Checking a scene before anything is built: every value, the geometry, the probes, the
//! particle counts and the memory they need.

use super::*;

impl Scene {
    /// Checks every value and the geometry; names the first problem found.
    pub fn validate(&self) -> Result<(), Error> {
        let bad = |m: String| Error::Scene(format!("scene `{}`: {m}", self.name));
        self.check_simulation().and_then(|_| self.check_solver()).and_then(|_| self.check_domain()).map_err(bad)?;
        // The walls before the blocks: a domain too large for the lattice's u32 counts or
        // for f32 rounding would otherwise leave the blocks "outside the domain".
        let walls = self.wall_estimate();
        if walls > MAX_PARTICLES {
            return Err(bad(self.too_many(self.fluid_estimate(), walls)));
        }
        self.check_fluids()
            .and_then(|_| self.check_obstacles())
            .and_then(|_| self.check_motions())
            .and_then(|_| (0..self.obstacles.len()).try_for_each(|k| self.check_body(k)))
            .and_then(|_| self.check_flow())
            .map_err(bad)?;
        let fluid = self.capacity_estimate();
        if fluid.saturating_add(walls) > MAX_PARTICLES {
            return Err(bad(self.too_many(fluid, walls)));
        }
        self.check_camera().map_err(bad)?;
        // The grid must be buildable.
        self.grid_geometry()?;
        self.validate_probes().map_or(Ok(()), |m| Err(bad(m)))
    }

    /// `[simulation]`: the numbers, the time steps and the end time.
    fn check_simulation(&self) -> Result<(), String> {
        let sim = &self.simulation;
        if !(2..=3).contains(&sim.dimensions) {
            return Err(format!("simulation.dimensions must be 2 or 3, got {}", sim.dimensions));
        }
        let positive = [
            ("simulation.spacing", sim.spacing),
            ("simulation.time_step", sim.time_step),
            ("simulation.scale", sim.scale),
            ("simulation.rest_density", sim.rest_density),
        ];
        for (key, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{key} must be a positive number, got {v}"));
            }
        }
        for (key, nu) in [("artificial_viscosity", sim.artificial_viscosity), ("laminar_viscosity", sim.laminar_viscosity)] {
            if !(nu.is_finite() && nu >= 0.0) {
                return Err(format!("simulation.{key} must be zero or positive, got {nu}"));
            }
        }
        if !(sim.cfl > 0.0 && sim.cfl <= 1.0) {
            return Err(format!("simulation.cfl must be in (0, 1], got {}", sim.cfl));
        }
        // min_time_step bounds only the adaptive step: a fixed time_step below its default
        // (1e-4 s) is a valid scene.
        if sim.adaptive_time_step && !(sim.min_time_step > 0.0 && sim.min_time_step <= sim.time_step) {
            return Err(format!(
                "simulation.min_time_step must be positive and at most simulation.time_step ({}), got {}",
                sim.time_step, sim.min_time_step
            ));
        }
        if sim.frames == 0 || sim.steps_per_frame == 0 {
            return Err("simulation.frames and simulation.steps_per_frame must be at least 1".into());
        }
        if let Some(max) = sim.max_time_step {
            let frame = self.frame_interval() as f32;
            if !(max.is_finite() && max >= sim.time_step && max <= frame * (1.0 + 1e-6)) {
                return Err(format!(
                    "simulation.max_time_step must be at least simulation.time_step ({}) and at most a frame \
                     (steps_per_frame * time_step = {frame} s), got {max}",
                    sim.time_step
                ));
            }
        }
        if sim.max_retakes > 20 {
            return Err(format!(
                "simulation.max_retakes must be at most 20 (a step of a millionth of the wanted one), got {}",
                sim.max_retakes
            ));
        }
        if let Some(v) = sim.speed_limit {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("simulation.speed_limit must be a positive speed in m/s, got {v}"));
            }
        }
        if let Some(t) = sim.end_time {
            if !(t.is_finite() && t > 0.0) {
                return Err(format!("simulation.end_time must be a positive number of seconds, got {t}"));
            }
            if t / self.frame_interval() > u32::MAX as f64 {
                return Err(format!("simulation.end_time {t} s is more than {} frames of {} s", u32::MAX, self.frame_interval()));
            }
        }
        if sim.gravity.iter().any(|g| !g.is_finite()) {
            return Err(format!("simulation.gravity must be finite, got {}", self.show(&sim.gravity)));
        }
        Ok(())
    }

    /// `[solver]`.
    fn check_solver(&self) -> Result<(), String> {
        let sol = &self.solver;
        if !(sol.eta > 0.0 && sol.eta < 1.0) {
            return Err(format!("solver.eta is a fraction in (0, 1) (0.001 = 0.1 %), got {}", sol.eta));
        }
        if sol.min_iterations == 0 || sol.max_iterations < sol.min_iterations {
            return Err(format!(
                "solver.min_iterations ({}) must be at least 1 and at most solver.max_iterations ({})",
                sol.min_iterations, sol.max_iterations
            ));
        }
        if !(sol.omega > 0.0 && sol.omega <= 1.0) {
            return Err(format!("solver.omega must be in (0, 1], got {}", sol.omega));
        }
        if !(0.0..=1.0).contains(&sol.warm_start) {
            return Err(format!("solver.warm_start is the fraction of the last pressure kept, in [0, 1], got {}", sol.warm_start));
        }
        if sol.boundary_pressure != BoundaryPressure::Mirrored && sol.method == Method::Wcsph {
            return Err(format!(
                "solver.boundary_pressure = \"{}\" needs solver.method = \"iisph\" (WCSPH solves no pressure equation)",
                sol.boundary_pressure.name()
            ));
        }
        if let Some(c) = sol.speed_of_sound {
            if !(c.is_finite() && c > 0.0) {
                return Err(format!("solver.speed_of_sound must be a positive number, got {c}"));
            }
        }
        if !(sol.tait_exponent.is_finite() && sol.tait_exponent >= 1.0) {
            return Err(format!("solver.tait_exponent must be at least 1, got {}", sol.tait_exponent));
        }
        Ok(())
    }

    /// `[domain]` and the walls' and obstacles' friction: a box of at least two spacings.
    fn check_domain(&self) -> Result<(), String> {
        let sim = &self.simulation;
        let d = &self.domain;
        if !(all_finite(&d.min) && all_finite(&d.max)) || self.axes().any(|a| d.max[a] <= d.min[a]) {
            return Err(format!("domain.max {} must exceed domain.min {} on every axis", self.show(&d.max), self.show(&d.min)));
        }
        let frictions = std::iter::once(("domain.friction".to_string(), d.friction))
            .chain(self.obstacles.iter().enumerate().map(|(k, o)| (format!("obstacle.{k}.friction"), o.friction)));
        for (key, f) in frictions {
            if !(f.is_finite() && f >= 0.0) {
                return Err(format!("{key} must be zero or positive (m^2/s), got {f}"));
            }
        }
        if !(1..=4).contains(&d.wall_layers) {
            return Err(format!("domain.wall_layers must be 1 to 4, got {}", d.wall_layers));
        }
        if !(1..=4).contains(&d.wall_sampling) {
            return Err(format!("domain.wall_sampling must be 1 to 4 boundary particles per spacing, got {}", d.wall_sampling));
        }
        let (_, _, dn) = self.snapped_domain();
        if self.axes().any(|a| dn[a] < 2) {
            return Err(format!(
                "simulation.spacing {} m is too coarse for the domain (extent {:?} m at scale {}): \
                 it needs at least 2 spacings along every axis",
                sim.spacing,
                &(self.scaled(d.max) - self.scaled(d.min)).to_array()[self.axes()],
                sim.scale
            ));
        }
        Ok(())
    }

    /// The message for more particles than [`MAX_PARTICLES`].
    fn too_many(&self, fluid: u64, walls: u64) -> String {
        let sim = &self.simulation;
        format!(
            "{} fluid and {} wall particles at simulation.scale = {} and simulation.spacing = {} m \
             exceed the limit of {MAX_PARTICLES}: raise simulation.spacing or lower simulation.scale",
            count_text(fluid),
            count_text(walls),
            sim.scale,
            sim.spacing
        )
    }

    /// Whether the box `min`..`max` lies in the snapped domain, within a thousandth of a
    /// spacing.
    fn inside_domain(&self, min: Vec3, max: Vec3) -> bool {
        let (dmin, dmax, _) = self.snapped_domain();
        let tol = 1e-3 * self.simulation.spacing;
        min.cmpge(dmin - tol).all() && max.cmple(dmax + tol).all()
    }

    /// The `[[fluid]]` blocks: at least one, each finite, in the domain, at least a spacing
    /// thick, slow enough for the first step, overlapping no other block and no obstacle.
    fn check_fluids(&self) -> Result<(), String> {
        let (sim, d) = (&self.simulation, &self.domain);
        let inside = |min: Vec3, max: Vec3| self.inside_domain(min, max);
        if self.fluids.is_empty() && self.emitters.is_empty() {
            return Err("no fluid: add at least one [[fluid]] block or [[emitter]]".into());
        }
        for (i, f) in self.fluids.iter().enumerate() {
            let (min, max) = self.extent(f.min, f.max);
            if !(all_finite(&f.min) && all_finite(&f.max) && all_finite(&f.velocity)) {
                return Err(format!("fluid block {i} has a non-finite coordinate or velocity"));
            }
            if (0..3).any(|a| max[a] <= min[a]) {
                return Err(format!("fluid block {i}: max {} must exceed min {} on every axis", self.show(&f.max), self.show(&f.min)));
            }
            let speed = f.velocity.iter().map(|&c| (c as f64).powi(2)).sum::<f64>().sqrt() as f32;
            if speed * sim.time_step > self.support_radius() {
                return Err(format!(
                    "fluid block {i}: its speed {speed:e} m/s moves a particle more than the support radius ({} m) in one time step \
                     of {} s: lower the velocity or simulation.time_step",
                    self.support_radius(),
                    sim.time_step
                ));
            }
            if !inside(min, max) {
                return Err(format!(
                    "fluid block {i} [{}, {}] lies outside the domain [{}, {}]",
                    self.show(&f.min),
                    self.show(&f.max),
                    self.show(&d.min),
                    self.show(&d.max)
                ));
            }
            let n = self.block_counts(min, max);
            if n.contains(&0) {
                return Err(format!("fluid block {i} is thinner than one spacing ({} m) along some axis", sim.spacing));
            }
            for (k, g) in self.fluids.iter().enumerate().take(i) {
                let (gmin, gmax) = self.extent(g.min, g.max);
                if boxes_overlap(min, max, gmin, gmax) {
                    return Err(format!("fluid blocks {k} and {i} overlap"));
                }
            }
            // A curved obstacle may sit in a block (Scene::build leaves its inside out), but
            // not hold all of it.
            let s = sim.spacing;
            let corners = (0..8).map(|c| Vec3::new([min.x, max.x][c & 1], [min.y, max.y][(c >> 1) & 1], [min.z, max.z][c >> 2]));
            if let Some(k) = self.obstacles.iter().position(|o| {
                let solid = self.solid(o);
                solid.is_curved() && corners.clone().all(|x| solid.holds(x, 0.5 * s))
            }) {
                return Err(format!("fluid block {i} lies inside obstacle {k}: none of its water would be left"));
            }
            // A box obstacle may not overlap a block at all.
            for (k, o) in self.obstacles.iter().enumerate().filter(|(_, o)| o.shape.is_box()) {
                let (omin, omax) = self.extent(o.min, o.max);
                if boxes_overlap(min, max, omin, omax) {
                    return Err(format!("fluid block {i} overlaps obstacle {k}: fluid must start outside box obstacles"));
                }
            }
        }
        Ok(())
    }

    /// The `[[obstacle]]` boxes: finite, in the domain, at least a spacing thick; their
    /// shapes (`Scene::check_shape`).
    fn check_obstacles(&self) -> Result<(), String> {
        let sim = &self.simulation;
        let inside = |min: Vec3, max: Vec3| self.inside_domain(min, max);
        for (k, o) in self.obstacles.iter().enumerate() {
            let (min, max) = self.extent(o.min, o.max);
            if !(all_finite(&o.min) && all_finite(&o.max)) || (0..3).any(|a| max[a] <= min[a]) {
                return Err(format!("obstacle {k}: max {} must exceed min {} on every axis", self.show(&o.max), self.show(&o.min)));
            }
            if !inside(min, max) {
                return Err(format!("obstacle {k} [{}, {}] lies outside the domain", self.show(&o.min), self.show(&o.max)));
            }
            if ((max - min) / sim.spacing).min_element() < 1.0 - 1e-3 {
                return Err(format!("obstacle {k} is thinner than one spacing ({} m)", sim.spacing));
            }
            self.check_shape(k, o)?;
        }
        Ok(())
    }

    /// `[camera]`.
    fn check_camera(&self) -> Result<(), String> {
        let c = &self.camera;
        if !(all_finite(&c.eye) && all_finite(&c.target) && all_finite(&c.up))
            || (!self.is_planar() && Vec3::from(c.eye) == Vec3::from(c.target))
            || !(c.fov_deg > 1.0 && c.fov_deg < 179.0)
        {
            return Err("camera: eye and target must differ (in 3D) and fov_deg must be in (1, 179)".into());
        }
        Ok(())
    }

    /// The first problem of the `[[probe]]` sections, as a message.
    fn validate_probes(&self) -> Option<String> {
        for (k, p) in self.probes.iter().enumerate() {
            if let Err(m) = self.check_probe_name(k, p) {
                return Some(m);
            }
            if let Err(m) = self.check_probe(p) {
                return Some(format!("probe `{}` ({}): {m}", p.name, p.kind.name()));
            }
        }
        None
    }

    /// Probe `k`'s name: a column name, unique, and no column of a force probe.
    fn check_probe_name(&self, k: usize, p: &ProbeSpec) -> Result<(), String> {
        let name = &p.name;
        let ok_name = !name.is_empty() && name != "time" && name.chars().all(|c| c.is_ascii_alphanumeric() || "_-.".contains(c));
        if !ok_name {
            return Err(format!("probe {k}: name `{name}` must be letters, digits, `_`, `-` or `.` (and not `time`)"));
        }
        if self.probes[..k].iter().any(|q| &q.name == name) {
            return Err(format!("probe `{name}`: two probes have this name"));
        }
        if let Some(q) = self.probes.iter().find(|q| q.kind == ProbeKind::Force && q.name != *name && self.probe_columns(q).contains(name))
        {
            return Err(format!("probe `{name}`: its name is a column of force probe `{}`", q.name));
        }
        Ok(())
    }

    /// Probe `p`'s keys for its kind, and where it is.
    fn check_probe(&self, p: &ProbeSpec) -> Result<(), String> {
        let s = self.simulation.spacing;
        if let Some(i) = p.interval {
            if !(i.is_finite() && i > 0.0) {
                return Err(format!("interval must be a positive number of seconds, got {i}"));
            }
        }
        if p.position.is_some_and(|q| q.iter().any(|c| !c.is_finite())) || p.size.is_some_and(|z| !z.is_finite()) {
            return Err("position and size must be finite".into());
        }
        let wanted: &[&str] = match p.kind {
            ProbeKind::Level => &["position"],
            ProbeKind::Pressure => &["position", "size"],
            ProbeKind::Front => &[],
            ProbeKind::Force => &["target"],
            ProbeKind::Kinetic => &[],
        };
        let given = [
            ("position", p.position.is_some()),
            ("size", p.size.is_some()),
            ("axis", p.axis.is_some()),
            ("target", p.target.is_some()),
            ("average", p.average.is_some()),
            ("min", p.min.is_some()),
            ("max", p.max.is_some()),
        ];
        for (key, given) in given {
            let optional = match key {
                "axis" => p.kind == ProbeKind::Front,
                "average" => matches!(p.kind, ProbeKind::Pressure | ProbeKind::Force),
                "min" | "max" => p.kind == ProbeKind::Force,
                _ => false,
            };
            let wants = wanted.contains(&key) || optional;
            if given && !wants {
                return Err(format!("{key} does not apply to this kind of probe"));
            }
            if !given && wanted.contains(&key) {
                return Err(format!("needs a {key}"));
            }
        }
        match p.kind {
            ProbeKind::Level => {
                let (min, max) = self.domain_box();
                let q = self.probe_position(p);
                let outside = q.x < min.x || q.x > max.x || (!self.is_planar() && (q.z < min.z || q.z > max.z));
                if outside {
                    return Err(format!("position {} is outside the domain (horizontally)", self.show(&p.position.unwrap_or_default())));
                }
            }
            ProbeKind::Pressure => {
                if p.size.unwrap_or(0.0) * self.simulation.scale < s {
                    return Err(format!("size must be at least one spacing ({s} m)"));
                }
                self.probe_face(p)?;
                let q = self.probe_position(p);
                let on = |o: &super::Obstacle| {
                    let (lo, hi) = self.extent(o.min, o.max);
                    q.cmpge(lo - Vec3::splat(s)).all() && q.cmple(hi + Vec3::splat(s)).all()
                };
                if let Some(k) = self.obstacles.iter().position(|o| o.moves() && on(o)) {
                    return Err(format!("the sensor is on obstacle {k}, which moves: pressure on a moving obstacle is not measured yet"));
                }
            }
            ProbeKind::Force => {
                if let Ok(super::ForceTarget::Part(super::BoundaryPart::Obstacle(k))) = self.force_target(p) {
                    if self.obstacles[k].body.is_some() {
                        return Err(format!("obstacle {k} is a body: the force on it is written to bodies.csv, not probed"));
                    }
                }
                let target = self.force_target(p)?;
                match (p.min, p.max) {
                    (None, None) => {}
                    (Some(lo), Some(hi)) => {
                        let dims = if self.is_planar() { 2 } else { 3 };
                        if (0..dims).any(|k| !(lo[k].is_finite() && hi[k].is_finite() && lo[k] < hi[k])) {
                            return Err(format!("min {} must be below max {} on every axis", self.show(&lo), self.show(&hi)));
                        }
                        if let super::ForceTarget::Part(super::BoundaryPart::Obstacle(k)) = target {
                            if self.obstacles[k].moves() {
                                return Err(format!("obstacle {k} moves: a region of a moving obstacle is not probed yet"));
                            }
                        }
                    }
                    _ => return Err("give both min and max (the region's box), or neither".into()),
                }
            }
            ProbeKind::Kinetic => {}
            ProbeKind::Front => {
                let axes: &[&str] = if self.is_planar() { &["x", "y"] } else { &["x", "y", "z"] };
                if let Some(a) = &p.axis {
                    if !axes.contains(&a.as_str()) {
                        return Err(format!("axis must be one of {}, got `{a}`", axes.join(", ")));
                    }
                }
            }
        }
        Ok(())
    }

    /// The domain's wall particles, without building them (saturating: a count past u64 is
    /// past any limit).
    pub fn wall_estimate(&self) -> u64 {
        // In u128, where three u32 factors cannot overflow: the old u64 version saturated
        // both the outer and the inner box at u64::MAX and reported 0 walls.
        let (_, _, dn) = self.snapped_domain();
        if dn.contains(&u32::MAX) {
            // The f32 -> u32 conversion saturated: the true count is larger still.
            return u64::MAX;
        }
        let w = self.wall_lattice();
        let count = |lo: [i64; 3], hi: [i64; 3]| (0..3).map(|a| (hi[a] - lo[a] + 1).max(0) as u128).product::<u128>();
        saturate(count(w.lo, w.hi) - count(w.inner_lo, w.inner_hi))
    }

    /// The fluid and wall particles the scene makes, without building them (saturating;
    /// obstacle shells not counted).
    pub fn particle_estimate(&self) -> u64 {
        self.capacity_estimate().saturating_add(self.wall_estimate())
    }

    /// The fluid particles the scene makes, without building them (saturating).
    pub fn fluid_estimate(&self) -> u64 {
        self.fluids.iter().fold(0u64, |t, f| {
            let (min, max) = self.extent(f.min, f.max);
            let n = self.block_counts(min, max);
            if n.contains(&u32::MAX) {
                return u64::MAX;
            }
            let n = n.map(|c| c as u128);
            t.saturating_add(saturate(n[0] * n[1] * n[2]))
        })
    }

    /// The fluid particles the arrays hold: the blocks' and every one the emitters will
    /// deliver ([`super::Flow::capacity`]); the emitters' keys must have been checked.
    pub fn capacity_estimate(&self) -> u64 {
        self.fluid_estimate().saturating_add(self.emitted_estimate())
    }

    /// An upper-ish estimate of the CPU solver's peak memory, bytes, from the particle
    /// counts without building them: [`CPU_BYTES_PER_FLUID`] per fluid particle, 16 per
    /// wall particle (position and psi), 16 per cell key (fluid and boundary start and end
    /// tables) and [`CPU_BYTES_FIXED`] for the rest.
    pub fn cpu_memory_estimate(&self, key_count: u64) -> u64 {
        CPU_BYTES_PER_FLUID
            .saturating_mul(self.capacity_estimate())
            .saturating_add(16u64.saturating_mul(self.wall_estimate()))
            .saturating_add(16u64.saturating_mul(key_count))
            .saturating_add(CPU_BYTES_FIXED)
    }

    /// Refuses, before anything is allocated, a scene whose CPU solver needs more memory
    /// than the machine has available ([`available_memory`]), so that it fails with a
    /// sentence instead of an abort in the allocator. Where the available memory cannot be
    /// read, nothing is checked.
    pub fn check_cpu_memory(&self) -> Result<(), Error> {
        self.check_memory_against(available_memory())
    }

    /// [`Scene::check_cpu_memory`] against `available` bytes (None: no check).
    pub fn check_memory_against(&self, available: Option<u64>) -> Result<(), Error> {
        let Some(available) = available else { return Ok(()) };
        let keys = self.grid_geometry()?.key_count as u64;
        let need = self.cpu_memory_estimate(keys);
        if need <= available {
            return Ok(());
        }
        Err(Error::Scene(format!(
            "scene `{}` needs about {} MiB of memory ({} fluid, {} wall particles) but the machine has {} MiB available: \
             raise simulation.spacing or lower simulation.scale",
            self.name,
            need.div_ceil(1 << 20),
            count_text(self.capacity_estimate()),
            count_text(self.wall_estimate()),
            available >> 20
        )))
    }

    /// One line per fluid block, obstacle and the domain whose size is not a whole number
    /// of spacings, saying what is built instead: a fluid block is cut to the whole
    /// spacings that fit ([`Scene::build`]), an obstacle rounded to the nearest, the domain
    /// grown to the next (its walls move out). Empty when every size fits.
    pub fn geometry_warnings(&self) -> Vec<String> {
        let s = self.simulation.spacing;
        let fix = format!("make its size a multiple of simulation.spacing = {s} m");
        let axes = self.axes();
        let size = |e: [f64; 3]| e[axes.clone()].iter().map(|&v| metres(v)).collect::<Vec<_>>().join(" x ");
        let mut out = Vec::new();
        // (what, asked extent, lattice counts, "less"/"more" noun)
        let mut check = |what: String, asked: Vec3, n: [u32; 3], stuff: &str| {
            let built = n.map(|c| c as f64 * s as f64);
            let asked = asked.to_array().map(|a| a as f64);
            // Whole spacings to the lattice's own 1e-3 tolerance (block_counts, snapped_domain).
            if (0..3).all(|a| (asked[a] - built[a]).abs() <= 1e-3 * s as f64) {
                return;
            }
            let change = 100.0 * (built.iter().product::<f64>() / asked.iter().product::<f64>() - 1.0);
            let (more, pct) = if change < 0.0 { ("less", -change) } else { ("more", change) };
            let counts = n[axes.clone()].iter().map(|c| c.to_string()).collect::<Vec<_>>().join(" x ");
            out.push(format!(
                "{what}: {} m is built as {} m ({counts} spacings), {pct:.2} % {more} {stuff}: {fix}",
                size(asked),
                size(built)
            ));
        };
        for (i, f) in self.fluids.iter().enumerate() {
            let (min, max) = self.extent(f.min, f.max);
            check(format!("fluid block {i}"), max - min, self.block_counts(min, max), "water");
        }
        // A curved obstacle is sampled on its own surface, at its size.
        for (k, o) in self.obstacles.iter().enumerate().filter(|(_, o)| o.shape.is_box()) {
            let (min, max) = self.extent(o.min, o.max);
            let e = max - min;
            let n = (e / s).to_array().map(|v| (v.round() as u32).max(1));
            check(format!("obstacle {k}"), e, n, "volume");
        }
        let (_, _, dn) = self.snapped_domain();
        let (min, max) = self.extent(self.domain.min, self.domain.max);
        check("domain".into(), max - min, dn, "volume");
        // An emitter's sizes are built as whole spacings: its flow changes with them (a
        // disc's as the radius squared).
        for (k, e) in self.emitters.iter().enumerate() {
            let height = e.height.filter(|_| !self.is_planar());
            for (key, len, power) in [("width", e.width, 1), ("height", height, 1), ("radius", e.radius, 2)] {
                let Some(len) = len.map(|l| l * self.simulation.scale) else { continue };
                // Rounded as `Scene::emitter` builds it, in f32.
                let (asked, n) = (len as f64, (len / s).round().max(1.0) as f64);
                let built = n * s as f64;
                if (asked - built).abs() > 1e-3 * s as f64 {
                    let change = 100.0 * ((built / asked).powi(power) - 1.0);
                    let (more, pct) = if change < 0.0 { ("less", -change) } else { ("more", change) };
                    out.push(format!(
                        "emitter {k}: {key} {} m is built as {} m ({n} spacings), {pct:.2} % {more} flow: {fix}",
                        metres(asked),
                        metres(built)
                    ));
                }
            }
        }
        out
    }
}

/// CPU bytes per fluid particle at the solver's peak, for [`Scene::check_cpu_memory`]
/// (`Simulation::memory_bytes` counts the lasting part, `memory_by_array` each array):
/// eleven particle arrays (x, v, d_ii, s, v_adv as 12-byte vectors; p, id, rho, a_ii,
/// rho_adv, p_next as 4-byte words; the sort keys live in v_adv's buffer: 84 B), the kept
/// last accepted state of the step checks (x, v, p, id: 32 B, [`crate::timestep`]); the fluid
/// neighbour list (a start word and, per pair, an index and a gradient coefficient: 8 B
/// times about 31-35 neighbours at h = 2 spacings: 250-290 B), built in place (no
/// per-step copies since session 6); the boundary list and cell ranges: about 400 B, and
/// 700 B leaves room for compressed flows (more neighbours) and the allocator.
/// Measured in session 5 (before the in-place lists): 462 MB peak resident for
/// breaking_dam at scale 3 (675 000 fluid, 205 000 wall particles, rayon, 30 frames),
/// 680 B per fluid particle.
pub const CPU_BYTES_PER_FLUID: u64 = 700;

/// CPU bytes besides the particle and grid arrays (the program, thread stacks, the small
/// tables), for [`Scene::check_cpu_memory`]; measured about 7 MB, so this is generous.
pub const CPU_BYTES_FIXED: u64 = 64 << 20;

/// Memory this process may still allocate, bytes: `MemAvailable` of /proc/meminfo,
/// lowered to the cgroup v2 limit's headroom where one is set (a container). None where
/// neither can be read (not Linux).
pub fn available_memory() -> Option<u64> {
    let meminfo = std::fs::read_to_string("/proc/meminfo").ok()?;
    let available = parse_mem_available(&meminfo)?;
    let read = |p: &str| std::fs::read_to_string(p).ok().and_then(|t| t.trim().parse::<u64>().ok());
    let cgroup = match (read("/sys/fs/cgroup/memory.max"), read("/sys/fs/cgroup/memory.current")) {
        (Some(max), Some(current)) => Some(max.saturating_sub(current)),
        _ => None,
    };
    Some(cgroup.map_or(available, |c| c.min(available)))
}

/// The `MemAvailable:` line of /proc/meminfo text, in bytes.
pub(super) fn parse_mem_available(meminfo: &str) -> Option<u64> {
    let line = meminfo.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let mut words = line.split_whitespace().skip(1);
    let value: u64 = words.next()?.parse().ok()?;
    match words.next() {
        Some("kB") => Some(value.saturating_mul(1024)),
        None => Some(value),
        Some(_) => None,
    }
}

/// A length in metres for a message: six significant digits, trailing zeros dropped (so
/// an f32 `1.2249999` reads `1.225`).
fn metres(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return v.to_string();
    }
    let decimals = (5 - v.abs().log10().floor() as i32).max(0) as usize;
    let t = format!("{v:.decimals$}");
    if t.contains('.') {
        t.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        t
    }
}

/// A count as u64, u64::MAX standing for "more than fits".
fn saturate(n: u128) -> u64 {
    u64::try_from(n).unwrap_or(u64::MAX)
}

/// A particle count for a message: exact below 10^10, then rounded; a saturated count
/// reads as what it is, a lower bound, never as the number u64::MAX.
pub(super) fn count_text(n: u64) -> String {
    if n == u64::MAX {
        format!("more than {:.1e}", u64::MAX as f64)
    } else if n >= 10_000_000_000 {
        format!("about {:.1e}", n as f64)
    } else {
        n.to_string()
    }
}

/// Whether every component is finite.
fn all_finite(v: &[f32; 3]) -> bool {
    v.iter().all(|x| x.is_finite())
}

fn boxes_overlap(amin: Vec3, amax: Vec3, bmin: Vec3, bmax: Vec3) -> bool {
    amin.cmplt(bmax).all() && bmin.cmplt(amax).all()
}
