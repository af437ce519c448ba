//! Particle output: binary little-endian PLY that ParaView and Blender open, and the
//! state hash that tells whether two runs ended in the same state.

use crate::Error;
use glam::Vec3;
use std::io::{BufWriter, Write};
use std::path::Path;

/// Fluid particles in scene order (index = particle id), from any backend.
pub struct Particles<'a> {
    pub scene: &'a str,
    pub step: u64,
    pub time: f64,
    pub x: &'a [Vec3],
    pub v: &'a [Vec3],
    pub density: &'a [f32],
    pub pressure: &'a [f32],
}

/// Writes the particles with properties `id x y z vx vy vz density pressure`
/// (id: uint32, the rest float32).
pub fn write_ply(path: &Path, p: &Particles) -> Result<(), Error> {
    let io = |e| Error::io(path, e);
    let file = std::fs::File::create(path).map_err(io)?;
    let mut w = BufWriter::new(file);
    let header = format!(
        "ply\nformat binary_little_endian 1.0\ncomment iisph scene {} step {} time {:.6}\n\
         element vertex {}\nproperty uint id\nproperty float x\nproperty float y\nproperty float z\n\
         property float vx\nproperty float vy\nproperty float vz\nproperty float density\n\
         property float pressure\nend_header\n",
        p.scene,
        p.step,
        p.time,
        p.x.len()
    );
    w.write_all(header.as_bytes()).map_err(io)?;
    let mut record = Vec::with_capacity(36);
    for i in 0..p.x.len() {
        record.clear();
        record.extend_from_slice(&(i as u32).to_le_bytes());
        for c in p.x[i].to_array().into_iter().chain(p.v[i].to_array()).chain([p.density[i], p.pressure[i]]) {
            record.extend_from_slice(&c.to_le_bytes());
        }
        w.write_all(&record).map_err(io)?;
    }
    w.flush().map_err(io)
}

/// FNV-1a 64 hash of positions and velocities in scene order (little-endian f32 bits),
/// as 16 hex digits: two runs with equal hashes ended in the same state, bit for bit.
pub fn state_hash(x: &[Vec3], v: &[Vec3]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for (x, v) in x.iter().zip(v) {
        for c in x.to_array().into_iter().chain(v.to_array()) {
            for b in c.to_le_bytes() {
                h ^= b as u64;
                h = h.wrapping_mul(0x0100_0000_01b3);
            }
        }
    }
    format!("{h:016x}")
}
