//! Triangle meshes from files: STL (ascii or binary, `stl_io`), Wavefront
//! OBJ (`tobj`) and PLY (ascii or binary, `ply-rs`), by the file's
//! extension. Units are the file's (metres, by contract §11); a robot
//! description or an object library applies its own scale.

use std::io::BufReader;
use std::path::Path;

use nalgebra::Point3;

use crate::mesh::Mesh;

/// Why a mesh file cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MeshError {
    #[error("cannot read {path}: {message}")]
    Read { path: String, message: String },
    #[error("{path}: not a mesh this reader knows (.stl, .obj or .ply)")]
    Format { path: String },
    #[error("{path}: {message}")]
    Parse { path: String, message: String },
    #[error("{0}")]
    Degenerate(String),
}

/// Reads the mesh at `path`.
pub fn load(path: &Path) -> Result<Mesh, MeshError> {
    let shown = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| MeshError::Read {
        path: shown.clone(),
        message: e.to_string(),
    })?;
    parse(&bytes, path)
}

/// Parses `bytes` as the mesh file `path` (its extension names the format).
pub fn parse(bytes: &[u8], path: &Path) -> Result<Mesh, MeshError> {
    let shown = path.display().to_string();
    let parse = |message: String| MeshError::Parse {
        path: shown.clone(),
        message,
    };
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let mesh = match ext.as_deref() {
        Some("stl") => {
            let m = stl_io::read_stl(&mut std::io::Cursor::new(bytes))
                .map_err(|e| parse(e.to_string()))?;
            Mesh {
                vertices: m
                    .vertices
                    .iter()
                    .map(|v| Point3::new(f64::from(v[0]), f64::from(v[1]), f64::from(v[2])))
                    .collect(),
                triangles: m
                    .faces
                    .iter()
                    .map(|t| t.vertices.map(|i| u32::try_from(i).unwrap_or(u32::MAX)))
                    .collect(),
            }
        }
        Some("obj") => {
            let (models, _) = tobj::load_obj_buf(
                &mut BufReader::new(bytes),
                &tobj::GPU_LOAD_OPTIONS,
                // Materials are not geometry: none are read.
                |_| Err(tobj::LoadError::OpenFileFailed),
            )
            .map_err(|e| parse(e.to_string()))?;
            let mut out = Mesh::empty();
            for m in models {
                let base = u32::try_from(out.vertices.len()).unwrap_or(u32::MAX);
                out.vertices.extend(
                    m.mesh
                        .positions
                        .chunks_exact(3)
                        .map(|p| Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]))),
                );
                out.triangles.extend(
                    m.mesh
                        .indices
                        .chunks_exact(3)
                        .map(|t| [t[0] + base, t[1] + base, t[2] + base]),
                );
            }
            out
        }
        Some("ply") => ply(&mut BufReader::new(bytes)).map_err(parse)?,
        _ => return Err(MeshError::Format { path: shown }),
    };
    let n = mesh.vertices.len();
    if let Some(t) = mesh
        .triangles
        .iter()
        .find(|t| t.iter().any(|&i| i as usize >= n))
    {
        return Err(parse(format!(
            "a triangle {t:?} names a vertex past the {n} there are"
        )));
    }
    check_solid(&mesh.vertices).map_err(|e| match e {
        MeshError::Degenerate(m) => parse(m),
        other => other,
    })?;
    Ok(mesh)
}

fn ply(r: &mut impl std::io::BufRead) -> Result<Mesh, String> {
    use ply_rs::ply::Property;
    let parser = ply_rs::parser::Parser::<ply_rs::ply::DefaultElement>::new();
    let ply = parser.read_ply(r).map_err(|e| e.to_string())?;
    let num = |p: Option<&Property>| -> Option<f64> {
        match p? {
            Property::Float(v) => Some(f64::from(*v)),
            Property::Double(v) => Some(*v),
            Property::Char(v) => Some(f64::from(*v)),
            Property::UChar(v) => Some(f64::from(*v)),
            Property::Short(v) => Some(f64::from(*v)),
            Property::UShort(v) => Some(f64::from(*v)),
            Property::Int(v) => Some(f64::from(*v)),
            Property::UInt(v) => Some(f64::from(*v)),
            _ => None,
        }
    };
    let mut mesh = Mesh::empty();
    let vertices = ply.payload.get("vertex").ok_or("no vertex element")?;
    for (k, v) in vertices.iter().enumerate() {
        let c = |name: &str| {
            num(v.get(name)).ok_or_else(|| format!("vertex {k}: no numeric {name} property"))
        };
        mesh.vertices.push(Point3::new(c("x")?, c("y")?, c("z")?));
    }
    if let Some(faces) = ply.payload.get("face") {
        for (k, f) in faces.iter().enumerate() {
            let idx: Vec<u32> = match f.get("vertex_indices").or_else(|| f.get("vertex_index")) {
                Some(Property::ListInt(l)) => l.iter().map(|&i| i.max(0) as u32).collect(),
                Some(Property::ListUInt(l)) => l.clone(),
                Some(Property::ListUChar(l)) => l.iter().map(|&i| u32::from(i)).collect(),
                Some(Property::ListUShort(l)) => l.iter().map(|&i| u32::from(i)).collect(),
                Some(Property::ListShort(l)) => l.iter().map(|&i| i.max(0) as u32).collect(),
                Some(Property::ListChar(l)) => l.iter().map(|&i| i.max(0) as u32).collect(),
                _ => return Err(format!("face {k}: no vertex_indices list")),
            };
            // A polygon as a fan of triangles.
            for w in 1..idx.len().saturating_sub(1) {
                mesh.triangles.push([idx[0], idx[w], idx[w + 1]]);
            }
        }
    }
    Ok(mesh)
}

/// Refuses points that bound no volume: fewer than four, not finite, or
/// (nearly) flat — under 0.1 mm thick along some axis of their spread.
pub fn check_solid(points: &[Point3<f64>]) -> Result<(), MeshError> {
    if points.len() < 4 {
        return Err(MeshError::Degenerate(format!(
            "empty or degenerate mesh: {} vertices (a solid needs at least 4)",
            points.len()
        )));
    }
    if points
        .iter()
        .any(|p| !p.coords.iter().all(|c| c.is_finite()))
    {
        return Err(MeshError::Degenerate("a vertex is not finite".into()));
    }
    let n = points.len() as f64;
    let mean = points
        .iter()
        .map(|p| p.coords)
        .sum::<nalgebra::Vector3<f64>>()
        / n;
    let cov = points
        .iter()
        .map(|p| (p.coords - mean) * (p.coords - mean).transpose())
        .sum::<nalgebra::Matrix3<f64>>()
        / n;
    let thinnest = cov.symmetric_eigenvalues().min().max(0.0).sqrt();
    if thinnest < 1e-4 {
        return Err(MeshError::Degenerate(format!(
            "degenerate mesh: its vertices lie in a plane or on a line ({:.2e} m thick)",
            thinnest
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests;
