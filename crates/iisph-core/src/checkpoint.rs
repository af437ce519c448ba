//! Checkpoints: the whole state of a run in one versioned binary file, written atomically.
//!
//! Layout (little-endian):
//!
//! | bytes | field |
//! |-------|-------|
//! | 8     | magic `IISPHCKP` |
//! | 4     | format version ([`VERSION`]) |
//! | 8     | payload length |
//! | ...   | payload |
//! | 8     | FNV-1a 64 of the payload |
//!
//! The payload holds the scene (TOML, with every override already applied), the step
//! counter, the simulated time and current time step, the solver's current stopping target, and the particles in the solver's
//! *internal* order (ids, positions, velocities, pressures): the order decides how ties
//! between particles in one cell sort, and so the order of every neighbour sum, so keeping
//! it is what makes a resumed seq or rayon run bitwise equal to an uninterrupted one. The
//! pressures are the warm start of the next solve. Version 3 adds, after them, the rigid
//! bodies (a count, then per body the translation of its pivot, its rotation as a
//! quaternion x y z w, its velocity and angular velocity: 13 f32); version 2 files, which
//! have none, are still read. Version 4 adds, after the solver target, the length of the
//! last accepted step and the fraction of the compression it removed (the next step's
//! warm start depends on them: [`crate::timestep::warm_start`]); version 2 and 3 files
//! read them as a full step of the current length.
//!
//! Writing goes to `<file>.tmp` in the same folder, is flushed to disk, and is renamed over
//! `<file>`: a crash leaves the previous checkpoint or the new one, never a torn file.

use crate::{Error, Scene};
use glam::Vec3;
use std::io::Write;
use std::path::Path;

pub const MAGIC: &[u8; 8] = b"IISPHCKP";
pub const VERSION: u32 = 4;
/// A rigid body's saved state: translation, rotation, velocity, angular velocity
/// (`crate::bodies::Bodies::save`).
pub type BodySave = (Vec3, glam::Quat, Vec3, Vec3);

/// A run's state.
#[derive(Clone, Debug, PartialEq)]
pub struct Checkpoint {
    pub scene: Scene,
    pub step: u64,
    /// Simulated time, s, and the time step the next step starts from.
    pub time: f64,
    pub dt: f32,
    /// The pressure loop's stopping target at the time of the checkpoint.
    pub solver_target: f32,
    /// Particle ids (scene order index) in the solver's internal order; x, v, p follow it.
    pub id: Vec<u32>,
    pub x: Vec<Vec3>,
    pub v: Vec<Vec3>,
    pub p: Vec<f32>,
    /// The rigid bodies, in obstacle order (none without any).
    pub bodies: Vec<BodySave>,
    /// The last accepted step's length, s, and its relaxation (both 0 before the first).
    pub last_dt: f32,
    pub last_relax: f32,
}

fn fnv(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| (h ^ b as u64).wrapping_mul(0x0100_0000_01b3))
}

/// Reads little-endian values off a byte slice; every read is bounds-checked.
struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], String> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.bytes.len()).ok_or_else(|| format!("truncated in {what}"))?;
        let s = &self.bytes[self.at..end];
        self.at = end;
        Ok(s)
    }
    fn u32(&mut self, what: &str) -> Result<u32, String> {
        Ok(u32::from_le_bytes(self.take(4, what)?.try_into().expect("4 bytes")))
    }
    fn u64(&mut self, what: &str) -> Result<u64, String> {
        Ok(u64::from_le_bytes(self.take(8, what)?.try_into().expect("8 bytes")))
    }
    fn f32s(&mut self, n: usize, what: &str) -> Result<Vec<f32>, String> {
        let bytes = self.take(n.checked_mul(4).ok_or_else(|| format!("{what}: size overflows"))?, what)?;
        Ok(bytes.chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes"))).collect())
    }
}

fn vec3s(f: Vec<f32>) -> Vec<Vec3> {
    f.chunks_exact(3).map(|c| Vec3::new(c[0], c[1], c[2])).collect()
}

impl Checkpoint {
    /// The file's bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        let scene = self.scene.to_toml();
        let n = self.id.len();
        let mut p = Vec::with_capacity(scene.len() + 40 + 32 * n);
        p.extend((scene.len() as u32).to_le_bytes());
        p.extend(scene.as_bytes());
        p.extend(self.step.to_le_bytes());
        p.extend(self.time.to_le_bytes());
        p.extend(self.dt.to_le_bytes());
        p.extend(self.solver_target.to_le_bytes());
        p.extend(self.last_dt.to_le_bytes());
        p.extend(self.last_relax.to_le_bytes());
        p.extend((n as u32).to_le_bytes());
        self.id.iter().for_each(|i| p.extend(i.to_le_bytes()));
        for a in [&self.x, &self.v] {
            a.iter().flat_map(|q| q.to_array()).for_each(|c| p.extend(c.to_le_bytes()));
        }
        self.p.iter().for_each(|c| p.extend(c.to_le_bytes()));
        p.extend((self.bodies.len() as u32).to_le_bytes());
        for (t, q, v, w) in &self.bodies {
            let all = [t.to_array(), [q.x, q.y, q.z], v.to_array(), w.to_array()].concat();
            all.iter().chain([q.w].iter()).for_each(|c| p.extend(c.to_le_bytes()));
        }
        Self::seal(&p)
    }

    /// A file around `payload`: magic, version, length, the payload, its checksum. Public
    /// for the fuzzer's payload target, which reaches the body parser with it.
    #[doc(hidden)]
    pub fn seal(payload: &[u8]) -> Vec<u8> {
        let mut out = Vec::with_capacity(payload.len() + 28);
        out.extend(MAGIC);
        out.extend(VERSION.to_le_bytes());
        out.extend((payload.len() as u64).to_le_bytes());
        out.extend(payload);
        out.extend(fnv(payload).to_le_bytes());
        out
    }

    /// Parses a checkpoint; `origin` names it in errors. Refuses foreign, truncated,
    /// corrupt (checksum) and inconsistent files with one line saying which.
    pub fn from_bytes(origin: &str, bytes: &[u8]) -> Result<Self, Error> {
        Self::parse(bytes).map_err(|e| Error::Scene(format!("{origin}: not a usable iisph checkpoint: {e}")))
    }

    fn parse(bytes: &[u8]) -> Result<Self, String> {
        if bytes.len() < 8 || &bytes[..8] != MAGIC {
            return Err("it does not start with IISPHCKP (not a checkpoint)".into());
        }
        let mut r = Reader { bytes, at: 8 };
        let version = r.u32("the header")?;
        if !(2..=VERSION).contains(&version) {
            return Err(format!("format version {version}, this build reads versions 2 to {VERSION}"));
        }
        let len = r.u64("the header")?;
        let len = usize::try_from(len).map_err(|_| "payload length overflows".to_string())?;
        let payload = r.take(len, "the payload")?;
        let sum = r.u64("the checksum")?;
        if r.at != bytes.len() {
            return Err(format!("{} bytes after the checksum", bytes.len() - r.at));
        }
        if fnv(payload) != sum {
            return Err("checksum mismatch (the file is corrupt)".into());
        }
        let mut r = Reader { bytes: payload, at: 0 };
        let scene_len = r.u32("the scene")? as usize;
        let text = std::str::from_utf8(r.take(scene_len, "the scene")?).map_err(|_| "the scene is not UTF-8".to_string())?;
        // Parsed and validated as a scene file is (an empty name becomes "checkpoint").
        let scene = Scene::from_toml("checkpoint", text, &[]).map_err(|e| format!("its scene is invalid: {e}"))?;
        let step = r.u64("the step")?;
        let time = f64::from_bits(r.u64("the time")?);
        let dt = f32::from_bits(r.u32("the time step")?);
        if !(time.is_finite() && time >= 0.0 && dt.is_finite() && dt > 0.0) {
            return Err(format!("time {time} s or time step {dt} s is not valid"));
        }
        let solver_target = f32::from_bits(r.u32("the solver target")?);
        let (last_dt, last_relax) =
            if version >= 4 { (f32::from_bits(r.u32("the last step")?), f32::from_bits(r.u32("the last step")?)) } else { (dt, 1.0) };
        if !(last_dt.is_finite() && last_dt >= 0.0 && (0.0..=1.0).contains(&last_relax)) {
            return Err(format!("last step {last_dt} s (relaxation {last_relax}) is not valid"));
        }
        let n = r.u32("the particle count")? as usize;
        if n.checked_mul(32).is_none_or(|b| b > payload.len()) {
            return Err(format!("it claims {n} particles, more than its {} bytes hold", payload.len()));
        }
        let id: Vec<u32> = (0..n).map(|_| r.u32("the ids")).collect::<Result<_, _>>()?;
        let x = vec3s(r.f32s(3 * n, "the positions")?);
        let v = vec3s(r.f32s(3 * n, "the velocities")?);
        let p = r.f32s(n, "the pressures")?;
        let mut bodies = Vec::new();
        if version >= 3 {
            let count = r.u32("the body count")? as usize;
            if count > scene.obstacles.len() {
                return Err(format!("it claims {count} bodies, more than its scene's {} obstacles", scene.obstacles.len()));
            }
            for _ in 0..count {
                let c = r.f32s(13, "the bodies")?;
                if !c.iter().all(|v| v.is_finite()) {
                    return Err("it holds a non-finite body state".into());
                }
                let q = glam::Quat::from_xyzw(c[3], c[4], c[5], c[12]);
                bodies.push((Vec3::new(c[0], c[1], c[2]), q, Vec3::new(c[6], c[7], c[8]), Vec3::new(c[9], c[10], c[11])));
            }
        }
        if r.at != payload.len() {
            return Err(format!("{} unexplained bytes in the payload", payload.len() - r.at));
        }
        let scene_bodies = scene.obstacles.iter().filter(|o| o.body.is_some()).count();
        if bodies.len() != scene_bodies {
            return Err(format!("it holds {} rigid bodies but its scene has {scene_bodies}", bodies.len()));
        }
        let mut seen = vec![false; n];
        for &i in &id {
            if (i as usize) >= n || std::mem::replace(&mut seen[i as usize], true) {
                return Err(format!("particle id {i} is out of range or repeated"));
            }
        }
        if !(x.iter().chain(&v).all(|q| q.is_finite()) && p.iter().all(|q| q.is_finite() && *q >= 0.0)) {
            return Err("it holds non-finite positions, velocities or pressures".into());
        }
        if !(solver_target.is_finite() && solver_target > 0.0) {
            return Err(format!("solver target {solver_target} is not a positive number"));
        }
        Ok(Self { scene, step, time, dt, solver_target, id, x, v, p, bodies, last_dt, last_relax })
    }

    /// Writes atomically: `<path>.tmp`, synced, then renamed over `path`.
    pub fn write(&self, path: &Path) -> Result<(), Error> {
        let mut tmp = path.as_os_str().to_owned();
        tmp.push(".tmp");
        let tmp = std::path::PathBuf::from(tmp);
        let mut f = std::fs::File::create(&tmp).map_err(|e| Error::io(&tmp, e))?;
        f.write_all(&self.to_bytes()).and_then(|_| f.sync_all()).map_err(|e| Error::io(&tmp, e))?;
        drop(f);
        std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
    }

    pub fn read(path: &Path) -> Result<Self, Error> {
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        Self::from_bytes(&path.display().to_string(), &bytes)
    }

    /// Positions, velocities and pressures in scene order.
    pub fn in_scene_order(&self) -> (Vec<Vec3>, Vec<Vec3>, Vec<f32>) {
        let n = self.id.len();
        let (mut x, mut v, mut p) = (vec![Vec3::ZERO; n], vec![Vec3::ZERO; n], vec![0.0; n]);
        for (k, &i) in self.id.iter().enumerate() {
            x[i as usize] = self.x[k];
            v[i as usize] = self.v[k];
            p[i as usize] = self.p[k];
        }
        (x, v, p)
    }
}
