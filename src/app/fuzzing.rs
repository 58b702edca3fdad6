//! Entry points for the fuzz targets in `fuzz/` and the stable-toolchain
//! corpus test (`tests/fuzz_corpus.rs`): each takes arbitrary bytes, runs a
//! reader or parser on them, and must return, never panic. What they find
//! is thrown away: the property is only "no panic".

use std::path::Path;

/// Scene text (TOML): parse, validate and, for scenes of a reasonable size
/// without a file-backed body, build the model.
pub fn scene(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let Ok(loaded) = crate::scene::LoadedScene::from_text("fuzz", Path::new("fuzz.toml"), text) else { return };
    build_small(&loaded);
}

/// The model of a loaded scene of a reasonable size without a file-backed
/// body, its stability bound and its body at t = 0.
fn build_small(loaded: &crate::scene::LoadedScene) {
    let vertices: u64 = loaded
        .scene
        .cloths
        .iter()
        .map(|c| match &c.pattern {
            // A pattern's vertex count, roughly: its bounding box over the edge length squared.
            Some(p) => {
                let (lo, hi) = p
                    .outline
                    .iter()
                    .fold(([f64::MAX; 2], [f64::MIN; 2]), |(lo, hi), q| ([lo[0].min(q[0]), lo[1].min(q[1])], [hi[0].max(q[0]), hi[1].max(q[1])]));
                let cells = (hi[0] - lo[0]) * (hi[1] - lo[1]) / (p.edge_length * p.edge_length);
                if cells.is_finite() {
                    cells as u64 + p.outline.len() as u64
                } else {
                    u64::MAX
                }
            }
            None => c.grid[0] as u64 * c.grid[1] as u64,
        })
        .fold(0u64, u64::saturating_add);
    if vertices <= 20_000
        && !matches!(loaded.scene.body.kind, crate::scene::BodyKind::Obj | crate::scene::BodyKind::Garmentcode | crate::scene::BodyKind::Human)
    {
        if let Ok(model) = crate::model::Model::build(&loaded) {
            let _ = model.stability_bound();
            let _ = model.body.at(0.0);
        }
    }
}

/// A GarmentCode pattern file's bytes: parsed, its panels placed in a
/// scene (as `[[garment]]` on a sphere, at a fixed offset) and, when the
/// scene is of a reasonable size, meshed and built.
pub fn garmentcode(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    if crate::pattern::garmentcode::parse(text).is_err() {
        return;
    }
    // The scene reads the pattern from a file: one per process, rewritten each time.
    let file = std::env::temp_dir().join(format!("clothbench-fuzz-garmentcode-{}.json", std::process::id()));
    if std::fs::write(&file, data).is_err() {
        return;
    }
    if let Ok(loaded) = crate::scene::LoadedScene::from_text("fuzz", Path::new("fuzz.toml"), &garment_scene(&file.display().to_string())) {
        build_small(&loaded);
    }
}

/// A scene of one GarmentCode garment read from `pattern` (a path) on a
/// sphere, at a fixed offset, meshed coarsely (5 cm edges).
pub fn garment_scene(pattern: &str) -> String {
    format!(
        "description = \"one garment\"\n[simulation]\ndt = 0.001\nsteps = 1\n[[garment]]\ngarmentcode = {pattern:?}\noffset = [0.0, 0.0, 0.0]\n\
         stretch = 60.0\nbend = 0.3\ndamping = 0.002\ndensity = 0.15\nedge_length = 0.05\n[body]\nkind = \"sphere\"\nradius = 0.1\n"
    )
}

/// A sweep file's text, as if in the shipped `sweeps/` folder: checked
/// and, when it plans at most 200 jobs, every job's scene validated and its plan described.
pub fn sweep(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let file = crate::scene::project_root().join("sweeps/fuzz.toml");
    let Ok(sweep) = crate::sweep::Sweep::parse(&file, text) else { return };
    if sweep.job_count() <= 200 && sweep.validate_jobs().is_ok() {
        let _ = crate::sweep::describe_plan(&sweep, 5);
    }
}

/// An OBJ body's bytes.
pub fn obj(data: &[u8]) {
    if let Ok(mesh) = crate::body::parse_obj(Path::new("fuzz.obj"), data, 1.0, [0.0; 3], [0.0; 3]) {
        let _ = crate::geometry::PseudoNormals::new(&mesh.positions, &mesh.triangles);
    }
}

/// A BVH motion file's bytes: parsed, and when it parses, sampled.
pub fn bvh(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    if let Ok(m) = crate::body::motion::parse(text) {
        let _ = m.sample(0.37, 1.3, 0.5, true);
        let _ = m.sample(1e9, 1.0, 0.0, false);
    }
}

/// A human body's rig file (rig.json) for a mesh of 4 vertices.
pub fn rig(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    if let Ok(rig) = crate::body::human::parse_rig(Path::new("fuzz.json"), text, 4) {
        let t = rig.joint_transforms(&vec![glam::DQuat::from_rotation_x(0.3); rig.joints.len()], glam::DVec3::ZERO);
        let _ = rig.skin(&[glam::DVec3::ONE; 4], &t);
    }
}

/// A recording's bytes, read as `.mcap` or `.rrd` by its magic.
pub fn recording(data: &[u8]) {
    let _ = crate::record::reader::read_bytes(Path::new("fuzz.rec"), data);
}

/// Bytes as an MCAP file, whatever their magic says (the MCAP target).
pub fn mcap(data: &[u8]) {
    let mut bytes = mcap::MAGIC.to_vec();
    bytes.extend_from_slice(data.strip_prefix(mcap::MAGIC).unwrap_or(data));
    recording(&bytes);
}

/// Bytes as an RRD file (the RRD target).
pub fn rrd(data: &[u8]) {
    let bytes = if data.starts_with(b"RRF") { data.to_vec() } else { [b"RRF2".as_slice(), data].concat() };
    recording(&bytes);
}

/// An SVG pattern file's bytes: the outline of element `piece` read, checked
/// and, when it is a valid outline, meshed at a twentieth of its size.
pub fn svg(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let Ok(outline) = crate::pattern::svg::outline_from_svg(text, "piece", 0.001) else { return };
    if outline.outer.points().len() + outline.holes.iter().map(|h| h.points().len()).sum::<usize>() > 2000 {
        return;
    }
    let Ok(outline) = outline.validated() else { return };
    let pts = outline.outer.points();
    let (lo, hi) = pts.iter().fold((glam::DVec2::splat(f64::MAX), glam::DVec2::splat(f64::MIN)), |(lo, hi), p| (lo.min(*p), hi.max(*p)));
    let size = (hi - lo).max_element();
    if size.is_finite() && size > 0.0 {
        for rows in [crate::pattern::BoundaryRows::Lattice, crate::pattern::BoundaryRows::Layer] {
            let _ = crate::pattern::mesh(&outline, size / 20.0, &[], rows);
        }
    }
}
