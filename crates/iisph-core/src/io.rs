//! Particle output: binary little-endian PLY that ParaView and Blender open, and the
//! state hash that tells whether two runs ended in the same state.

use crate::Error;
use glam::Vec3;
use std::io::{BufWriter, Write};
use std::path::Path;

/// Positions, velocities, densities and pressures of the fluid, in scene order. A
/// read-back of some of them ([`Wanted`]) leaves the others empty.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Fields {
    pub x: Vec<Vec3>,
    pub v: Vec<Vec3>,
    pub rho: Vec<f32>,
    pub p: Vec<f32>,
}

/// Which of the fluid's [`Fields`] a read-back brings (a GPU solver copies only those).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Wanted {
    pub x: bool,
    pub v: bool,
    pub rho: bool,
    pub p: bool,
}

impl Wanted {
    pub const ALL: Self = Self { x: true, v: true, rho: true, p: true };
    pub const NONE: Self = Self { x: false, v: false, rho: false, p: false };
    pub const X: Self = Self { x: true, ..Self::NONE };
    pub const V: Self = Self { v: true, ..Self::NONE };
    pub const RHO: Self = Self { rho: true, ..Self::NONE };
    pub const P: Self = Self { p: true, ..Self::NONE };

    /// These fields and `o`'s.
    pub const fn and(self, o: Self) -> Self {
        Self { x: self.x || o.x, v: self.v || o.v, rho: self.rho || o.rho, p: self.p || o.p }
    }
}

impl Fields {
    /// Keeps the particles `live` marks (scene order), in order, and returns their ids;
    /// every field that was read is cut alike.
    pub fn keep(&mut self, live: &[bool]) -> Vec<u32> {
        let id: Vec<u32> = (0..live.len() as u32).filter(|&i| live[i as usize]).collect();
        fn cut<T: Copy>(a: &mut Vec<T>, id: &[u32]) {
            if !a.is_empty() {
                *a = id.iter().map(|&i| a[i as usize]).collect();
            }
        }
        cut(&mut self.x, &id);
        cut(&mut self.v, &id);
        cut(&mut self.rho, &id);
        cut(&mut self.p, &id);
        id
    }
}

/// Fluid particles in scene order (index = particle id, unless `id` names them), from
/// any backend.
pub struct Particles<'a> {
    pub scene: &'a str,
    pub step: u64,
    pub time: f64,
    /// Each particle's id where the arrays hold only some (the live ones of a scene with
    /// emitters or drains); `None`: the index.
    pub id: Option<&'a [u32]>,
    pub x: &'a [Vec3],
    pub v: &'a [Vec3],
    pub density: &'a [f32],
    pub pressure: &'a [f32],
}

/// `text` made safe for a PLY `comment` line: a header line ends at a newline, so every
/// control character (newline, CR, tab, ...) becomes a space.
fn ply_comment_text(text: &str) -> String {
    text.chars().map(|c| if c.is_control() { ' ' } else { c }).collect()
}

/// `text` made safe inside an XML comment `<!-- ... -->`: one line (control characters
/// become spaces), no `--` (XML forbids it in a comment, and `-->` would end it), and
/// `&`, `<`, `>` escaped so no reader that scans for markup trips on the name.
fn xml_comment_text(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '-' if out.ends_with('-') => out.push_str(" -"),
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            c if c.is_control() => out.push(' '),
            c => out.push(c),
        }
    }
    out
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
        ply_comment_text(p.scene),
        p.step,
        p.time,
        p.x.len()
    );
    w.write_all(header.as_bytes()).map_err(io)?;
    let mut record = Vec::with_capacity(36);
    for i in 0..p.x.len() {
        record.clear();
        record.extend_from_slice(&p.id.map_or(i as u32, |id| id[i]).to_le_bytes());
        for c in p.x[i].to_array().into_iter().chain(p.v[i].to_array()).chain([p.density[i], p.pressure[i]]) {
            record.extend_from_slice(&c.to_le_bytes());
        }
        w.write_all(&record).map_err(io)?;
    }
    w.flush().map_err(io)
}

/// Writes the particles as a VTK XML unstructured grid (`.vtu`, ParaView): one vertex
/// cell per particle, point data `id` (uint32), `velocity` (3 x float32), `density` and
/// `pressure` (float32), all in one raw appended block (little-endian, UInt64 sizes).
pub fn write_vtu(path: &Path, p: &Particles) -> Result<(), Error> {
    let io = |e| Error::io(path, e);
    let n = p.x.len();
    let mut blocks: Vec<(&str, &str, u32, Vec<u8>)> = Vec::new();
    let f32s = |it: &mut dyn Iterator<Item = f32>| it.flat_map(|c| c.to_le_bytes()).collect::<Vec<u8>>();
    blocks.push(("Points", "Float32", 3, f32s(&mut p.x.iter().flat_map(|q| q.to_array()))));
    blocks.push(("connectivity", "Int64", 1, (0..n as i64).flat_map(|i| i.to_le_bytes()).collect()));
    blocks.push(("offsets", "Int64", 1, (1..=n as i64).flat_map(|i| i.to_le_bytes()).collect()));
    blocks.push(("types", "UInt8", 1, vec![1u8; n]));
    blocks.push(("id", "UInt32", 1, (0..n).flat_map(|i| p.id.map_or(i as u32, |id| id[i]).to_le_bytes()).collect()));
    blocks.push(("velocity", "Float32", 3, f32s(&mut p.v.iter().flat_map(|q| q.to_array()))));
    blocks.push(("density", "Float32", 1, f32s(&mut p.density.iter().copied())));
    blocks.push(("pressure", "Float32", 1, f32s(&mut p.pressure.iter().copied())));
    let mut offset = 0usize;
    let mut arrays = Vec::new();
    for (name, ty, comps, data) in &blocks {
        arrays.push(format!(r#"<DataArray type="{ty}" Name="{name}" NumberOfComponents="{comps}" format="appended" offset="{offset}"/>"#));
        offset += 8 + data.len();
    }
    let header = format!(
        r#"<?xml version="1.0"?>
<!-- iisph scene {} step {} time {:.6} -->
<VTKFile type="UnstructuredGrid" version="1.0" byte_order="LittleEndian" header_type="UInt64">
<UnstructuredGrid>
<Piece NumberOfPoints="{n}" NumberOfCells="{n}">
<Points>{}</Points>
<Cells>{}{}{}</Cells>
<PointData Scalars="density" Vectors="velocity">{}{}{}{}</PointData>
</Piece>
</UnstructuredGrid>
<AppendedData encoding="raw">
_"#,
        xml_comment_text(p.scene),
        p.step,
        p.time,
        arrays[0],
        arrays[1],
        arrays[2],
        arrays[3],
        arrays[4],
        arrays[5],
        arrays[6],
        arrays[7]
    );
    let mut w = BufWriter::new(std::fs::File::create(path).map_err(io)?);
    w.write_all(header.as_bytes()).map_err(io)?;
    for (_, _, _, data) in &blocks {
        w.write_all(&(data.len() as u64).to_le_bytes()).map_err(io)?;
        w.write_all(data).map_err(io)?;
    }
    w.write_all(b"\n</AppendedData>\n</VTKFile>\n").map_err(io)?;
    w.flush().map_err(io)
}

/// Writes a ParaView `.pvd` collection of (time, file) pairs, so a run's `.vtu` files
/// open as one animation. Written to a temporary file and renamed, so an interrupted run
/// leaves a valid series of the frames it finished.
pub fn write_pvd(path: &Path, frames: &[(f64, String)]) -> Result<(), Error> {
    let mut text = String::from("<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"1.0\">\n<Collection>\n");
    for (t, file) in frames {
        text += &format!("<DataSet timestep=\"{t:.6}\" part=\"0\" file=\"{file}\"/>\n");
    }
    text += "</Collection>\n</VTKFile>\n";
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    std::fs::write(&tmp, text).map_err(|e| Error::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A scene name with a newline and `-->` (from `--set name=...`) corrupted both
    /// headers: the PLY comment ended early and the VTU's XML comment closed mid-name.
    #[test]
    fn issue_scene_name_cannot_break_ply_or_vtu_headers() {
        let name = "a\nb-->c\r--d";
        let (x, rho) = (vec![Vec3::new(0.1, 0.2, 0.3), Vec3::new(0.4, 0.5, 0.6)], vec![1000.0f32, 1001.0]);
        let p = Particles { scene: name, step: 3, time: 0.5, id: None, x: &x, v: &x, density: &rho, pressure: &rho };
        let dir = std::env::temp_dir().join(format!("iisph-io-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();

        let ply = dir.join("a.ply");
        write_ply(&ply, &p).unwrap();
        let bytes = std::fs::read(&ply).unwrap();
        let end = bytes.windows(11).position(|w| w == b"end_header\n").expect("end_header") + 11;
        let header = std::str::from_utf8(&bytes[..end]).unwrap();
        let lines: Vec<&str> = header.lines().collect();
        assert_eq!(lines[0], "ply");
        for line in &lines[1..] {
            let word = line.split(' ').next().unwrap();
            assert!(["format", "comment", "element", "property", "end_header"].contains(&word), "header line {line:?}");
        }
        assert_eq!(lines.iter().filter(|l| l.starts_with("comment")).count(), 1);
        assert_eq!(bytes.len() - end, 2 * 36, "the body follows the header exactly");

        let vtu = dir.join("a.vtu");
        write_vtu(&vtu, &p).unwrap();
        let bytes = std::fs::read(&vtu).unwrap();
        let text = String::from_utf8_lossy(&bytes);
        let open = text.find("<!--").expect("a comment");
        let close = open + text[open..].find("-->").expect("the comment ends");
        let comment = &text[open + 4..close];
        assert!(!comment.contains("--"), "`--` inside the comment: {comment:?}");
        assert!(!comment.contains('\n') && !comment.contains('\r'), "a line break inside the comment: {comment:?}");
        assert!(comment.contains("step 3"), "the comment ends where it should: {comment:?}");
        assert!(text[close..].starts_with("-->\n<VTKFile"), "{:?}", &text[close..close + 20]);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
