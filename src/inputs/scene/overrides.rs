//! Overrides of a loaded scene's settings from the command line or a
//! report, and the limits every setting passes wherever it comes from.

use super::{CollisionMethod, Integrator, Scene};

/// The checks a setting passes wherever it comes from: the scene file
/// (`Scene::validate`) or an override on the command line or from a report
/// (`Overrides`). Each returns what was expected.
pub mod limits {
    pub fn dt(dt: f64) -> Result<(), String> {
        if dt.is_finite() && dt > 0.0 {
            Ok(())
        } else {
            Err(format!("expected a time step in seconds > 0, got {dt}"))
        }
    }
    pub fn steps(steps: u64) -> Result<(), String> {
        if steps >= 1 {
            Ok(())
        } else {
            Err("expected at least 1 step".into())
        }
    }
    pub fn velocity_passes(passes: u32) -> Result<(), String> {
        if passes <= 1000 {
            Ok(())
        } else {
            Err(format!("expected at most 1000 passes, got {passes}"))
        }
    }
    pub fn map_resolution(pixels: u32) -> Result<(), String> {
        if (8..=8192).contains(&pixels) {
            Ok(())
        } else {
            Err(format!("expected a map resolution in 8..=8192 pixels, got {pixels}"))
        }
    }
}

/// An override refused: the option that gave it and what was expected.
#[derive(Debug, Clone, thiserror::Error)]
#[error("{option}: {message}")]
pub struct OverrideError {
    pub option: String,
    pub message: String,
}

/// Settings that replace the scene file's for one run: `run`'s options and
/// what the reports vary. `apply` checks each with the scene file's own
/// check (`limits`), so `run`, `bench`, `accuracy` and `stability` refuse a
/// value alike, naming the option.
#[derive(Debug, Clone, Default)]
pub struct Overrides {
    /// s (`--dt`).
    pub dt: Option<f64>,
    /// `--steps`.
    pub steps: Option<u64>,
    /// `--integrator`.
    pub integrator: Option<Integrator>,
    /// `--velocity-passes`.
    pub velocity_passes: Option<u32>,
    /// pixels (`--map-resolution`).
    pub map_resolution: Option<u32>,
    /// `--collision`.
    pub collision: Option<CollisionMethod>,
}

impl Overrides {
    /// Checks every given value, then sets them all; nothing is set when one is refused.
    pub fn apply(&self, scene: &mut Scene) -> Result<(), OverrideError> {
        let bad = |option: &'static str| move |message: String| OverrideError { option: option.into(), message };
        if let Some(dt) = self.dt {
            limits::dt(dt).map_err(bad("--dt"))?;
        }
        if let Some(n) = self.steps {
            limits::steps(n).map_err(bad("--steps"))?;
        }
        if let Some(p) = self.velocity_passes {
            limits::velocity_passes(p).map_err(bad("--velocity-passes"))?;
        }
        if let Some(r) = self.map_resolution {
            limits::map_resolution(r).map_err(bad("--map-resolution"))?;
        }
        let sim = &mut scene.simulation;
        sim.dt = self.dt.unwrap_or(sim.dt);
        sim.steps = self.steps.unwrap_or(sim.steps);
        sim.integrator = self.integrator.unwrap_or(sim.integrator);
        sim.velocity_passes = self.velocity_passes.unwrap_or(sim.velocity_passes);
        let col = &mut scene.collision;
        col.map_resolution = self.map_resolution.unwrap_or(col.map_resolution);
        col.method = self.collision.unwrap_or(col.method);
        Ok(())
    }
}
