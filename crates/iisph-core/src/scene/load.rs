//! Reading a scene: TOML text or a bundled scene by name, with `--set` overrides applied
//! before the schema is checked, and a 2D file's two-component vectors lifted to 3D.

use super::{Scene, BUNDLED};
use crate::Error;
use std::path::Path;

/// One line, `file:line:col: message`, from a TOML error.
fn toml_error(origin: &str, text: &str, e: &toml::de::Error) -> Error {
    let msg = e.message().trim().replace('\n', " ");
    match e.span() {
        Some(span) => {
            let before = &text[..span.start.min(text.len())];
            let line = before.matches('\n').count() + 1;
            let col = before.len() - before.rfind('\n').map_or(0, |p| p + 1) + 1;
            Error::Scene(format!("{origin}:{line}:{col}: {msg}"))
        }
        None => Error::Scene(format!("{origin}: {msg}")),
    }
}

/// Sets `path = value` (dotted; numbers index arrays of tables) in a TOML table.
fn apply_override(table: &mut toml::Table, path: &str, value: &str) -> Result<(), String> {
    let parsed: toml::Value = match format!("v = {value}").parse::<toml::Table>() {
        Ok(mut t) => t.remove("v").expect("the key just written"),
        Err(_) => toml::Value::String(value.to_string()),
    };
    let parts: Vec<&str> = path.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err("the key is empty or has an empty part".into());
    }
    let mut root = toml::Value::Table(std::mem::take(table));
    let result = set_path(&mut root, &parts, parsed, "");
    let toml::Value::Table(t) = root else { unreachable!("the root stays a table") };
    *table = t;
    result
}

/// Walks `parts` below `node` (reached by the dotted path `seen`) and sets the value.
fn set_path(node: &mut toml::Value, parts: &[&str], value: toml::Value, seen: &str) -> Result<(), String> {
    let (head, rest) = parts.split_first().expect("at least one part");
    let here = if seen.is_empty() { head.to_string() } else { format!("{seen}.{head}") };
    let child = match node {
        toml::Value::Table(t) => {
            if rest.is_empty() {
                t.insert(head.to_string(), value);
                return Ok(());
            }
            if !t.contains_key(*head) && rest[0].parse::<usize>().is_ok() {
                return Err(format!(
                    "the scene has no `{here}` entries, so `{here}.{}` names none: set the whole list, as in --set '{here}=[{{...}}]'",
                    rest[0]
                ));
            }
            t.entry(head.to_string()).or_insert_with(|| toml::Value::Table(toml::Table::new()))
        }
        toml::Value::Array(items) => {
            let index: usize = head.parse().map_err(|_| format!("`{seen}` is a list: index it with a number, as in {seen}.0"))?;
            let len = items.len();
            let item = items.get_mut(index).ok_or_else(|| format!("`{seen}` has {len} entries, no index {index}"))?;
            if rest.is_empty() {
                *item = value;
                return Ok(());
            }
            item
        }
        _ => return Err(format!("`{seen}` is a value, not a table")),
    };
    set_path(child, rest, value, &here)
}

/// Splits `KEY=VALUE`.
pub fn parse_override(arg: &str) -> Result<(String, String), Error> {
    match arg.split_once('=') {
        Some((k, v)) if !k.trim().is_empty() => Ok((k.trim().to_string(), v.trim().to_string())),
        _ => Err(Error::Scene(format!("--set {arg}: expected KEY=VALUE, as in simulation.time_step=0.002"))),
    }
}

impl Scene {
    /// Parses scene TOML; `origin` names it in errors. Overrides are applied before the
    /// scene is checked, so they are held to the same schema.
    pub fn from_toml(origin: &str, text: &str, overrides: &[(String, String)]) -> Result<Self, Error> {
        let mut table: toml::Table = text.parse().map_err(|e| toml_error(origin, text, &e))?;
        for (k, v) in overrides {
            apply_override(&mut table, k, v).map_err(|e| Error::Scene(format!("--set {k}={v}: {e}")))?;
        }
        if table.get("simulation").and_then(|s| s.get("viscosity")).is_some() {
            return Err(Error::Scene(format!(
                "{origin}: simulation.viscosity was renamed: simulation.artificial_viscosity is the stabilising term it was, \
                 simulation.laminar_viscosity the fluid's physical viscosity (water: 1e-6 m^2/s)"
            )));
        }
        let planar = lift_planar_vectors(&mut table).map_err(|e| Error::Scene(format!("{origin}: {e}")))?;
        let mut scene: Scene = if overrides.is_empty() && !planar {
            // From the text, so that a wrong value is reported with its line and column.
            toml::from_str(text).map_err(|e| toml_error(origin, text, &e))?
        } else {
            let keys = overrides.iter().map(|(k, v)| format!("--set {k}={v}")).collect::<Vec<_>>();
            let what = if keys.is_empty() { origin.to_string() } else { format!("{origin} with {}", keys.join(", ")) };
            table.try_into().map_err(|e: toml::de::Error| Error::Scene(format!("{what}: {}", e.message().trim())))?
        };
        if scene.name.is_empty() {
            scene.name = origin.to_string();
        }
        // Mesh files are found beside the scene file (origin is its path for a file).
        let dir = Path::new(origin).parent().filter(|_| Path::new(origin).is_file());
        for o in &mut scene.obstacles {
            if let (Some(m), Some(dir)) = (o.mesh.as_mut(), dir) {
                if Path::new(m).is_relative() {
                    *m = dir.join(&*m).display().to_string();
                }
            }
        }
        scene.validate()?;
        Ok(scene)
    }

    /// Loads a scene from a path, or else by bundled name.
    pub fn load(scene: &str, overrides: &[(String, String)]) -> Result<Self, Error> {
        let path = Path::new(scene);
        if path.is_file() {
            let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
            let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or(scene).to_string();
            let mut s = Self::from_toml(&path.display().to_string(), &text, overrides)?;
            if s.name == path.display().to_string() {
                s.name = stem;
            }
            return Ok(s);
        }
        if let Some((name, text)) = BUNDLED.iter().find(|(n, _)| *n == scene) {
            return Self::from_toml(name, text, overrides);
        }
        let names: Vec<&str> = BUNDLED.iter().map(|(n, _)| *n).collect();
        Err(Error::Scene(format!("scene `{scene}` is neither a file nor a bundled scene ({})", names.join(", "))))
    }

    /// The scene as TOML that [`Scene::from_toml`] reads back to the same scene (a 2D
    /// scene's vectors with their two components).
    pub fn to_toml(&self) -> String {
        let mut table = toml::Table::try_from(self).expect("a scene serialises");
        if self.is_planar() {
            drop_planar_z(&mut table);
        }
        toml::to_string(&table).expect("a table serialises")
    }
}

/// In a 2D scene (`simulation.dimensions = 2` in `table`), every vector of the file (an
/// array of numbers, wherever it is, but the lists of [`is_list`]) must have two components; each gets z = 0, so the
/// rest of the code reads `[f32; 3]`. In 3D a two-component vector is refused with a hint.
/// Returns whether the scene is 2D; the error names the key, as in `fluid.0.min`.
fn lift_planar_vectors(table: &mut toml::Table) -> Result<bool, String> {
    let dims = table.get("simulation").and_then(|s| s.get("dimensions")).and_then(|d| d.as_integer());
    let planar = dims == Some(2);
    fn walk(v: &mut toml::Value, path: &str, planar: bool) -> Result<(), String> {
        match v {
            toml::Value::Table(t) => t.iter_mut().filter(|(k, _)| !is_list(k)).try_for_each(|(k, v)| walk(v, &join(path, k), planar)),
            toml::Value::Array(items) if !items.is_empty() && items.iter().all(|i| i.is_integer() || i.is_float()) => {
                match (planar, items.len()) {
                    (true, 2) => {
                        items.push(toml::Value::Float(0.0));
                        Ok(())
                    }
                    (true, n) => Err(format!("`{path}` has {n} components in a 2D scene (simulation.dimensions = 2): write [x, y]")),
                    (false, 2) => {
                        Err(format!("`{path}` has 2 components in a 3D scene: write [x, y, z], or set simulation.dimensions = 2"))
                    }
                    _ => Ok(()),
                }
            }
            toml::Value::Array(items) => items.iter_mut().enumerate().try_for_each(|(i, v)| walk(v, &join(path, &i.to_string()), planar)),
            _ => Ok(()),
        }
    }
    fn join(path: &str, key: &str) -> String {
        if path.is_empty() {
            key.to_string()
        } else {
            format!("{path}.{key}")
        }
    }
    table.iter_mut().try_for_each(|(k, v)| walk(v, k, planar))?;
    Ok(planar)
}

/// Whether the key `key` holds a list of numbers, not a vector (a motion's key-frame
/// `times` and `angles`), which a 2D scene leaves as it is.
fn is_list(key: &str) -> bool {
    matches!(key, "times" | "angles")
}

/// The inverse of [`lift_planar_vectors`] for a 2D scene: every vector back to [x, y].
fn drop_planar_z(table: &mut toml::Table) {
    fn walk(v: &mut toml::Value) {
        match v {
            toml::Value::Table(t) => t.iter_mut().filter(|(k, _)| !is_list(k)).for_each(|(_, v)| walk(v)),
            toml::Value::Array(items) if items.len() == 3 && items.iter().all(|i| i.is_float()) => {
                items.pop();
            }
            toml::Value::Array(items) => items.iter_mut().for_each(walk),
            _ => {}
        }
    }
    table.iter_mut().for_each(|(_, v)| walk(v));
}
