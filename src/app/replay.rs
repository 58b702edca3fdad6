//! Replay: rebuild the scene from a recording alone, re-run it, and compare
//! every recorded step's vertex positions.

use crate::collision::image::{camera_box, DepthNormalMaps};
use crate::record::reader::Recording;
use crate::runner::{self, Frame, Observer, RunOptions};
use crate::scene::CollisionMethod;
use crate::technique::Technique;
use serde::Serialize;
use std::collections::BTreeMap;
use std::sync::Arc;

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Divergence {
    pub step: u64,
    pub vertex: usize,
    /// Distance between recorded and replayed position, m.
    pub distance: f64,
    pub recorded: [f32; 3],
    pub replayed: [f32; 3],
}

#[derive(Debug, Clone, Serialize)]
pub struct ReplayReport {
    pub technique: String,
    pub collision: String,
    pub tolerance: f64,
    /// Where the replay's depth and normal maps came from: "recorded" (a
    /// cpu replay of an image-collision run on a static body, whose MCAP
    /// holds the maps the recorded technique drew: rasterisers differ at
    /// sub-pixel level, and a vertex near a silhouette would meet another
    /// surface), "rasterised" (its own), or "none" (no image collision).
    pub maps: &'static str,
    pub compared_steps: usize,
    /// Largest distance over all compared steps, m.
    pub max_distance: f64,
    pub first_divergence: Option<Divergence>,
    /// Recorded steps the replay never reached (it stopped early).
    pub missing_steps: Vec<u64>,
}

#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error("cannot rebuild the recorded scene: {0}")]
    Scene(#[from] crate::scene::SceneError),
    #[error(transparent)]
    Model(#[from] crate::model::ModelError),
    #[error(transparent)]
    Technique(#[from] crate::technique::TechniqueError),
    #[error(transparent)]
    Run(#[from] runner::RunError),
    #[error("the recording's vertex count {recorded} differs from the rebuilt scene's {rebuilt}")]
    Shape { recorded: usize, rebuilt: usize },
    #[error("recorded step {step} holds {positions} positions, but the scene has {vertices} vertices")]
    StepShape { step: u64, positions: usize, vertices: usize },
    #[error("the recording's maps are {recorded}x{recorded} pixels but its scene says collision.map_resolution = {scene}")]
    MapSize { recorded: u32, scene: u32 },
}

struct Comparer<'a> {
    recorded: BTreeMap<u64, &'a [[f32; 3]]>,
    tolerance: f64,
    compared: usize,
    max_distance: f64,
    first: Option<Divergence>,
    seen: Vec<u64>,
}

impl Comparer<'_> {
    fn compare(&mut self, step: u64, x: &[glam::DVec3]) {
        let Some(rec) = self.recorded.get(&step) else { return };
        self.compared += 1;
        self.seen.push(step);
        for (i, (r, p)) in rec.iter().zip(x).enumerate() {
            let q = [p.x as f32, p.y as f32, p.z as f32];
            // Bit-for-bit at tolerance 0: compare the f32 values exactly.
            let d = ((q[0] - r[0]) as f64).hypot((q[1] - r[1]) as f64).hypot((q[2] - r[2]) as f64);
            // `!(d <= tol)` so that a NaN distance counts as diverged.
            #[allow(clippy::neg_cmp_op_on_partial_ord)]
            let diverged = if self.tolerance == 0.0 { q != *r } else { !(d <= self.tolerance) };
            self.max_distance = self.max_distance.max(if d.is_finite() { d } else { f64::INFINITY });
            if diverged && self.first.is_none() {
                self.first = Some(Divergence { step, vertex: i, distance: d, recorded: *r, replayed: q });
            }
        }
    }
}

impl Observer for Comparer<'_> {
    fn begin(
        &mut self,
        _m: &crate::model::Model,
        _t: &dyn crate::technique::Technique,
        initial: &crate::model::State,
        _b: Option<&crate::body::BodyPose>,
    ) -> anyhow::Result<()> {
        self.compare(0, &initial.x);
        Ok(())
    }
    fn wants(&self, step: u64) -> bool {
        self.recorded.contains_key(&step)
    }
    fn step(&mut self, frame: &Frame) -> anyhow::Result<()> {
        self.compare(frame.state.step, &frame.state.x);
        Ok(())
    }
}

/// The scene and model a recording describes, rebuilt from the recording
/// alone: an OBJ body from the copy it carries, written into `scratch_dir`
/// (the caller removes it once done). `replay` and `clothbench render` both
/// rebuild through here.
pub fn rebuild(rec: &Recording, scratch_dir: &std::path::Path) -> Result<(crate::scene::LoadedScene, crate::model::Model), ReplayError> {
    let scene = rec.description.scene(scratch_dir)?;
    let model = crate::model::Model::build(&scene)?;
    Ok((scene, model))
}

/// Re-runs a recording with its own technique or `technique`, comparing positions.
pub fn replay(rec: &Recording, technique: Option<&str>, tolerance: f64, scratch_dir: &std::path::Path) -> Result<ReplayReport, ReplayError> {
    let d = &rec.description;
    let (scene, model) = rebuild(rec, scratch_dir)?;
    if model.vertex_count() != d.vertices {
        return Err(ReplayError::Shape { recorded: d.vertices, rebuilt: model.vertex_count() });
    }
    // Compared position by position below: a step with fewer (or more)
    // positions must not pass for the ones it has.
    if let Some(bad) = rec.steps.iter().find(|st| st.positions.len() != model.vertex_count()) {
        return Err(ReplayError::StepShape { step: bad.step, positions: bad.positions.len(), vertices: model.vertex_count() });
    }
    let name = technique.unwrap_or(&d.technique);
    let method = scene.scene.collision.method;
    let recorded_maps = rec.maps.as_ref().filter(|_| name == crate::registry::reference().name && method == CollisionMethod::Image && model.body.is_static());
    // Every replay's technique comes from the registry, the recorded one's name or `technique`.
    let mut tech: Box<dyn Technique> = crate::make_technique(name, &model, method)?;
    let maps = match recorded_maps {
        Some(m) => {
            if m.resolution != model.collision.map_resolution {
                return Err(ReplayError::MapSize { recorded: m.resolution, scene: model.collision.map_resolution });
            }
            let body = model.body.at(0.0);
            let taken = tech.collide_with_maps(Arc::new(DepthNormalMaps {
                resolution: m.resolution,
                bounds: camera_box(&body, model.collision.offset),
                view_axis: model.view_axis,
                front_depth: m.front_depth.clone(),
                back_depth: m.back_depth.clone(),
                front_normal: m.front_normal.clone(),
                back_normal: m.back_normal.clone(),
                front_velocity: Vec::new(),
                back_velocity: Vec::new(),
            }));
            if taken {
                "recorded"
            } else {
                "rasterised"
            }
        }
        None if method == CollisionMethod::Image && model.body.is_present() => "rasterised",
        None => "none",
    };
    let mut cmp = Comparer {
        recorded: rec.steps.iter().map(|s| (s.step, s.positions.as_slice())).collect(),
        tolerance,
        compared: 0,
        max_distance: 0.0,
        first: None,
        seen: Vec::new(),
    };
    let last = rec.steps.iter().map(|s| s.step).max().unwrap_or(0);
    runner::run(&model, tech.as_mut(), &mut cmp, RunOptions::new(last))?;
    let missing = rec.steps.iter().map(|s| s.step).filter(|s| !cmp.seen.contains(s)).collect();
    Ok(ReplayReport {
        technique: name.to_string(),
        collision: method.name().to_string(),
        tolerance,
        maps,
        compared_steps: cmp.compared,
        max_distance: cmp.max_distance,
        first_divergence: cmp.first,
        missing_steps: missing,
    })
}
