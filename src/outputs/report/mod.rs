//! Reports: time per iteration against cloth size (the paper's Fig. 2),
//! speed against error, and the stability suite, as CSV, SVG and markdown.
//! A technique that cannot run here is reported as skipped with its reason,
//! never as a number.

mod accuracy;
mod bench;
pub mod plot;
pub mod render;
mod stability;
pub mod truth_bench;

pub use accuracy::{accuracy, AccuracyOptions, AccuracyRow};
pub use bench::{bench, bench_row, bench_row_of_scene, bench_with, physical_bytes_per_vertex_step, BenchOptions, BenchRow, ERROR_STEPS};
pub use stability::{stability, StabilityOptions, StabilityRow};

use crate::model::Model;
use crate::runner::{self, RunOptions};
use crate::scene::{CollisionMethod, Integrator, LoadedScene, Overrides, RayLengthMode};
use crate::technique::{advance_from, Control, Stage};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("{path}: {message}")]
    Io { path: String, message: String },
    #[error(transparent)]
    Scene(#[from] crate::scene::SceneError),
    #[error(transparent)]
    Model(#[from] crate::model::ModelError),
    #[error(transparent)]
    Override(#[from] crate::scene::OverrideError),
    #[error("{0}")]
    Invalid(String),
}

fn io(path: &Path, e: impl std::fmt::Display) -> ReportError {
    ReportError::Io { path: path.display().to_string(), message: e.to_string() }
}

/// Writes a whole report file at once (nothing half-written).
pub fn write_file(path: &Path, text: &str) -> Result<(), ReportError> {
    crate::output::write_atomic(path, |w| std::io::Write::write_all(w, text.as_bytes())).map_err(|e| ReportError::Io { path: e.path, message: e.message })
}

fn ensure_dir(dir: &Path) -> Result<(), ReportError> {
    std::fs::create_dir_all(dir).map_err(|e| io(dir, format!("cannot create the output directory: {e}")))
}

/// A square cloth side for a report: at least 2, at most 4096 (a scene's
/// piece holds at most 2^24 vertices).
fn check_side(option: &str, side: u32) -> Result<(), ReportError> {
    if !(2..=4096).contains(&side) {
        return Err(ReportError::Invalid(format!("{option}: expected cloth sides in 2..=4096 vertices (at most 2^24 per piece), got {side}")));
    }
    Ok(())
}

/// A CSV report's text: `#` note lines, then a header and rows written by
/// the csv crate (RFC 4180 quoting, so any text, a device name or an error
/// message, comes back as written).
pub(crate) fn csv_text(notes: &str, rows: impl FnOnce(&mut csv::Writer<Vec<u8>>) -> csv::Result<()>) -> Result<String, ReportError> {
    let mut w = csv::WriterBuilder::new().from_writer(notes.as_bytes().to_vec());
    rows(&mut w).map_err(|e| ReportError::Invalid(format!("CSV: {e}")))?;
    let bytes = w.into_inner().map_err(|e| ReportError::Invalid(format!("CSV: {e}")))?;
    String::from_utf8(bytes).map_err(|e| ReportError::Invalid(format!("CSV: {e}")))
}

/// `fmt` for serde rows: an empty field for none or a non-finite value.
fn sci<S: serde::Serializer>(v: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(&fmt(*v))
}

fn fmt(v: Option<f64>) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x:.6e}"),
        _ => String::new(),
    }
}

/// The scene with its first cloth piece resampled to n×n vertices over the
/// same extent; stiffness and damping scale with the vertex mass so the
/// per-vertex dynamics (and the stability bound) stay the same.
pub fn resized(scene: &LoadedScene, n: u32) -> LoadedScene {
    let mut s = scene.clone();
    let cl = &mut s.scene.cloths[0];
    let (m0, n0) = (cl.grid[0], cl.grid[1]);
    let extent = (m0 - 1) as f64 * cl.spacing;
    let ratio = (m0 as f64 * n0 as f64) / (n as f64 * n as f64);
    cl.spacing = extent / (n - 1) as f64;
    cl.grid = [n, n];
    cl.stretch *= ratio;
    cl.shear *= ratio;
    cl.bend *= ratio;
    cl.damping *= ratio;
    let map = |i: u32, g: u32| ((i as f64 / (g - 1) as f64) * (n - 1) as f64).round() as u32;
    cl.pins = cl.pins.iter().map(|p| [map(p[0], m0), map(p[1], n0)]).collect();
    s.scene.seams.clear();
    s.scene.cloths.truncate(1);
    s.name = format!("{}-{n}x{n}", scene.name);
    s
}

/// A technique's spec from the registry, as a report error.
fn spec(name: &str) -> Result<&'static crate::registry::TechniqueSpec, ReportError> {
    crate::registry::find(name).map_err(|e| ReportError::Invalid(e.to_string()))
}

fn workers() -> usize {
    rayon::current_num_threads()
}

#[cfg(test)]
mod tests {
    /// Guards the CSV writer that replaced `"` with `'` (data altered).
    #[test]
    fn csv_fields_keep_quotes_and_commas() {
        let device = r#"NVIDIA "H100", 80 GB"#;
        let text = super::csv_text("# a note\n", |w| w.write_record(["device", "x"]).and_then(|_| w.write_record([device, "1"]))).unwrap();
        assert!(text.starts_with("# a note\n"));
        let mut r = csv::ReaderBuilder::new().comment(Some(b'#')).from_reader(text.as_bytes());
        let row = r.records().next().unwrap().unwrap();
        assert_eq!(&row[0], device);
    }
}
