//! The dressed garment and the posed body as OBJ, for renderers and
//! learning pipelines: one group per piece, UVs from the pieces' flat
//! coordinates, each closed weld group one shared vertex.

use crate::body::BodyPose;
use crate::model::Model;
use glam::DVec3;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Per vertex, the OBJ vertex (0-based) it is written as: a closed weld
/// group's members share their root's. Returns (map, vertices written in order).
fn welded_indices(model: &Model, closed: &dyn Fn(usize) -> bool) -> (Vec<u32>, Vec<u32>) {
    let n = model.vertex_count();
    let mut target: Vec<u32> = (0..n as u32).collect();
    for (g, group) in model.weld_groups.iter().enumerate() {
        if closed(g) {
            group.members.iter().for_each(|&v| target[v as usize] = group.members[0]);
        }
    }
    let mut index = vec![u32::MAX; n];
    let mut written = Vec::new();
    for v in 0..n {
        if target[v] == v as u32 {
            index[v] = written.len() as u32;
            written.push(v as u32);
        }
    }
    let map = target.iter().map(|&t| index[t as usize]).collect();
    (map, written)
}

/// The garment at positions `x` (m): `closed(g)` says whether weld group g
/// has closed. UVs are the flat coordinates in m (a piece's outline units).
pub fn write_garment_obj(model: &Model, x: &[DVec3], closed: &dyn Fn(usize) -> bool, step: u64, w: &mut impl Write) -> std::io::Result<()> {
    writeln!(w, "# clothbench {} scene {} step {}: the garment, one group per piece, UVs in m", env!("CARGO_PKG_VERSION"), model.scene.name, step)?;
    let (map, written) = welded_indices(model, closed);
    for &v in &written {
        let p = x[v as usize];
        writeln!(w, "v {} {} {}", p.x, p.y, p.z)?;
    }
    for uv in &model.flat_positions {
        writeln!(w, "vt {} {}", uv.x, uv.y)?;
    }
    let mut triangles = model.triangles.iter().peekable();
    for piece in &model.pieces {
        writeln!(w, "g {}", piece.name)?;
        let range = piece.first..piece.first + piece.count;
        while let Some(t) = triangles.next_if(|t| range.contains(&t[0])) {
            let corner = |v: u32| format!("{}/{}", map[v as usize] + 1, v + 1);
            writeln!(w, "f {} {} {}", corner(t[0]), corner(t[1]), corner(t[2]))?;
        }
    }
    Ok(())
}

/// The body as posed, one group.
pub fn write_body_obj(model: &Model, pose: &BodyPose, time: f64, w: &mut impl Write) -> std::io::Result<()> {
    writeln!(w, "# clothbench {} scene {} body at t = {time} s", env!("CARGO_PKG_VERSION"), model.scene.name)?;
    for p in &pose.mesh.positions {
        writeln!(w, "v {} {} {}", p.x, p.y, p.z)?;
    }
    writeln!(w, "g body")?;
    for t in &pose.mesh.triangles {
        writeln!(w, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1)?;
    }
    Ok(())
}

/// Where the body's OBJ goes beside the garment's `path`: `shirt.obj` → `shirt.body.obj`.
pub fn body_path(path: &Path) -> PathBuf {
    let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    path.with_file_name(format!("{stem}.body.obj"))
}

/// Writes the garment to `path` and, for a scene with a body, the body at
/// `time` beside it ([`body_path`]), each whole or not at all. Returns the paths written.
pub fn export(
    model: &Model,
    x: &[DVec3],
    closed: &dyn Fn(usize) -> bool,
    step: u64,
    time: f64,
    path: &Path,
) -> Result<Vec<PathBuf>, crate::output::OutputError> {
    crate::output::write_atomic(path, |w| write_garment_obj(model, x, closed, step, w))?;
    let mut out = vec![path.to_path_buf()];
    if model.body.is_present() {
        let body = body_path(path);
        let pose = model.body.at(time);
        crate::output::write_atomic(&body, |w| write_body_obj(model, &pose, time, w))?;
        out.push(body);
    }
    Ok(out)
}
