//! Particle output: binary little-endian PLY that ParaView and Blender open.

use crate::{Error, Simulation};
use std::io::{BufWriter, Write};
use std::path::Path;

/// Writes the fluid particles of `sim` in scene order with properties
/// `id x y z vx vy vz density pressure` (id: uint32, the rest float32).
pub fn write_ply(sim: &Simulation, path: &Path) -> Result<(), Error> {
    let (x, v, rho, p) = (sim.positions(), sim.velocities(), sim.densities(), sim.pressures());
    let io = |e| Error::io(path, e);
    let file = std::fs::File::create(path).map_err(io)?;
    let mut w = BufWriter::new(file);
    let header = format!(
        "ply\nformat binary_little_endian 1.0\ncomment iisph scene {} step {} time {:.6}\n\
         element vertex {}\nproperty uint id\nproperty float x\nproperty float y\nproperty float z\n\
         property float vx\nproperty float vy\nproperty float vz\nproperty float density\n\
         property float pressure\nend_header\n",
        sim.scene().name,
        sim.steps(),
        sim.time(),
        x.len()
    );
    w.write_all(header.as_bytes()).map_err(io)?;
    let mut record = Vec::with_capacity(36);
    for i in 0..x.len() {
        record.clear();
        record.extend_from_slice(&(i as u32).to_le_bytes());
        for c in x[i].to_array().into_iter().chain(v[i].to_array()).chain([rho[i], p[i]]) {
            record.extend_from_slice(&c.to_le_bytes());
        }
        w.write_all(&record).map_err(io)?;
    }
    w.flush().map_err(io)
}
