//! Rerun recording (`.rrd`). Entity paths are stable (docs/guide/recordings.md):
//!
//! - `run/description` (static TextDocument, markdown with the run description as JSON)
//! - `world/body` (Mesh3D; static, or positions per recorded step when it moves)
//! - `world/cloth` (Mesh3D: static triangles and a colour per piece, positions and normals per recorded step)
//! - `world/cloth/seams` (LineStrips3D: each seam's two sides, per recorded step; they meet once it has closed)
//! - `world/cloth/colliding`, `world/cloth/misses` (red), `world/cloth/false_hits` (orange) (Points3D)
//! - `world/rays` (Arrows3D: vertex to hit, or full length when nothing was hit)
//! - `maps/{front,back}/depth` (DepthImage, f32 in [0, 1]), `maps/{front,back}/normal` (Image, RGBA8)
//! - `metrics/<name>` and `metrics/stage_ms/<stage>` (Scalars)
//!
//! Timelines: `step` (sequence) and `sim_time` (duration).

use super::{cloth_normals, seam_lines, to_f32, vertex_piece_colours, RecordError, RunStart, Sink};
use crate::body::BodyPose;
use crate::collision::image::DepthNormalMaps;
use crate::model::Model;
use crate::runner::{Frame, RunSummary};
use crate::scene::CollisionMethod;
use rerun::RecordingStream;
use std::path::{Path, PathBuf};

pub const DESCRIPTION_ENTITY: &str = "run/description";
pub const CLOTH_ENTITY: &str = "world/cloth";
pub const DESCRIPTION_MARKER: &str = "```json\n";

/// The metric plots of a run's layout: (view name, the metrics it shows,
/// under `metrics/`), one plot per kind of quantity so that each has its
/// own axis (a strain of 0.1 is not drawn under energies and counts of 100).
pub fn metric_plots(model: &Model, collision: &str) -> Vec<(&'static str, Vec<&'static str>)> {
    let garment = !model.seams.is_empty();
    let mut counts = vec!["misses", "false_hits", "wrong_responses", "reported", "penetrating"];
    if !garment {
        counts.push("self_intersections");
    }
    let mut plots = vec![
        ("collisions (vertices)", counts),
        ("penetration depth (m)", vec!["max_penetration_m"]),
        ("strain", vec!["max_strain"]),
        ("energy (J)", vec!["kinetic_energy_j", "potential_energy_j"]),
        ("step and stage times (ms)", vec!["wall_ms", "stage_ms/**"]),
    ];
    if collision == CollisionMethod::Rays.name() {
        plots.push(("ray hits", vec!["ray_hits/**"]));
    }
    if garment {
        plots.push(("garment (seams open, self-intersections)", vec!["seams_open", "self_intersections"]));
    }
    if model.self_contact() {
        plots.push(("cloth-cloth contact (pairs, vertices)", vec!["self_contact/**"]));
    }
    plots
}

/// The names of a run's views, in layout order (what tests read back).
pub fn blueprint_views(model: &Model, collision: &str) -> Vec<String> {
    let mut v = vec![SCENE_VIEW.to_string()];
    if makes_maps(model, collision) {
        v.extend(map_views(model).iter().map(|(name, _)| name.to_string()));
    }
    v.extend(metric_plots(model, collision).into_iter().map(|(name, _)| name.to_string()));
    v.push(RUN_VIEW.to_string());
    v
}

const SCENE_VIEW: &str = "cloth and body";
const RUN_VIEW: &str = "run";
const MAP_VIEWS: [(&str, &str); 4] =
    [("front depth", "maps/front/depth"), ("front normals", "maps/front/normal"), ("back depth", "maps/back/depth"), ("back normals", "maps/back/normal")];

/// The velocity maps' views: a moving body's maps carry its surface velocity.
const VELOCITY_VIEWS: [(&str, &str); 2] = [("front velocity", "maps/front/velocity"), ("back velocity", "maps/back/velocity")];

/// The map views of a run that makes maps: depth and normals, and the
/// velocity maps where the body moves.
fn map_views(model: &Model) -> Vec<(&'static str, &'static str)> {
    let velocity = if model.body.is_static() { &[][..] } else { &VELOCITY_VIEWS[..] };
    MAP_VIEWS.iter().chain(velocity).copied().collect()
}

/// Whether the run draws depth and normal maps: image-space collision on a body.
fn makes_maps(model: &Model, collision: &str) -> bool {
    collision == CollisionMethod::Image.name() && model.body.is_present()
}

/// The viewer layout a run's .rrd carries, made from the run: the 3-D
/// scene (body, cloth, contacts, misses, false hits, rays), beside the four
/// maps where the run makes maps, over one plot per kind of metric, and the
/// run description in a tab behind them.
pub fn blueprint(model: &Model, collision: &str) -> rerun::blueprint::Blueprint {
    use rerun::blueprint::{Blueprint, Grid, Horizontal, Spatial2DView, Spatial3DView, Tabs, TextDocumentView, TimeSeriesView, Vertical};
    let plots: Vec<rerun::blueprint::ContainerLike> = metric_plots(model, collision)
        .into_iter()
        .map(|(name, metrics)| TimeSeriesView::new(name).with_origin("/").with_contents(metrics.iter().map(|m| format!("+ /metrics/{m}"))).into())
        .collect();
    let mut right: Vec<rerun::blueprint::ContainerLike> = Vec::new();
    if makes_maps(model, collision) {
        let maps = map_views(model).into_iter().map(|(name, entity)| Spatial2DView::new(name).with_origin(entity.to_string()).into());
        right.push(Grid::new(maps).with_grid_columns(2).into());
    }
    right.push(Tabs::new([Grid::new(plots).with_grid_columns(2).into(), TextDocumentView::new(RUN_VIEW).with_origin("run").into()]).into());
    Blueprint::new(Horizontal::new([Spatial3DView::new(SCENE_VIEW).with_origin("world").into(), Vertical::new(right).into()]))
}

pub struct RerunSink {
    path: PathBuf,
    rec: Option<RecordingStream>,
}

fn rerr(path: &Path, e: impl std::fmt::Display) -> RecordError {
    RecordError::io(path, e)
}

impl RerunSink {
    /// Opens the file now, so an unwritable path fails before the run starts.
    pub fn create(path: &Path) -> Result<Self, RecordError> {
        crate::output::check_path(path)?;
        // Probe writability with a plain create: the SDK opens lazily.
        std::fs::File::create(path).map_err(|e| rerr(path, format!("cannot create: {e}")))?;
        let rec = rerun::RecordingStreamBuilder::new("clothbench").save(path).map_err(|e| rerr(path, e))?;
        Ok(Self { path: path.to_path_buf(), rec: Some(rec) })
    }

    fn rec(&self) -> &RecordingStream {
        self.rec.as_ref().expect("open")
    }

    fn body(&self, body: &BodyPose, static_: bool, full: bool) -> Result<(), RecordError> {
        let m = &body.mesh;
        let pos = to_f32(&m.positions);
        let nrm = to_f32(&m.normals);
        let r = self.rec();
        let res = if full {
            let mesh = rerun::Mesh3D::new(pos)
                .with_vertex_normals(nrm)
                .with_triangle_indices(m.triangles.iter().map(|t| rerun::datatypes::UVec3D::new(t[0], t[1], t[2])))
                .with_albedo_factor(rerun::Rgba32::from_unmultiplied_rgba(180, 180, 190, 255));
            if static_ {
                r.log_static("world/body", &mesh)
            } else {
                r.log("world/body", &mesh)
            }
        } else {
            r.log("world/body", &rerun::Mesh3D::update_fields().with_vertex_positions(pos).with_vertex_normals(nrm))
        };
        res.map_err(|e| rerr(&self.path, e))
    }

    fn maps(&self, maps: &DepthNormalMaps) -> Result<(), RecordError> {
        let r = self.rec();
        let res = maps.resolution;
        for (name, depth, normal) in [("front", &maps.front_depth, &maps.front_normal), ("back", &maps.back_depth, &maps.back_normal)] {
            let bytes: Vec<u8> = depth.iter().flat_map(|f| f.to_le_bytes()).collect();
            let d = rerun::DepthImage::from_data_type_and_bytes(bytes, [res, res], rerun::ChannelDatatype::F32).with_meter(1.0);
            r.log(format!("maps/{name}/depth"), &d).map_err(|e| rerr(&self.path, e))?;
            let rgba: Vec<u8> = normal.iter().flatten().copied().collect();
            r.log(format!("maps/{name}/normal"), &rerun::Image::from_rgba32(rgba, [res, res])).map_err(|e| rerr(&self.path, e))?;
        }
        // A moving body's surface velocity, m/s, as an RGB f32 image (x y z).
        for (name, velocity) in [("front", &maps.front_velocity), ("back", &maps.back_velocity)].into_iter().filter(|(_, v)| !v.is_empty()) {
            let image = rerun::Image::from_elements(velocity.as_flattened(), [res, res], rerun::ColorModel::RGB);
            r.log(format!("maps/{name}/velocity"), &image).map_err(|e| rerr(&self.path, e))?;
        }
        Ok(())
    }

    fn seams(&self, model: &crate::model::Model, x: &[glam::DVec3]) -> Result<(), RecordError> {
        if model.seams.is_empty() {
            return Ok(());
        }
        let strips = rerun::LineStrips3D::new(seam_lines(model, x)).with_colors([rerun::Color::from_rgb(250, 230, 40)]).with_radii([0.0015]);
        self.rec().log("world/cloth/seams", &strips).map_err(|e| rerr(&self.path, e))
    }

    fn points(&self, entity: &str, pts: Vec<[f32; 3]>, color: [u8; 3], radius: f32) -> Result<(), RecordError> {
        let p = rerun::Points3D::new(pts).with_colors([rerun::Color::from_rgb(color[0], color[1], color[2])]).with_radii([radius]);
        self.rec().log(entity, &p).map_err(|e| rerr(&self.path, e))
    }
}

impl Sink for RerunSink {
    fn begin(&mut self, start: &RunStart) -> Result<(), RecordError> {
        let d = start.description;
        let json = serde_json::to_string_pretty(d).map_err(|e| rerr(&self.path, e))?;
        let md = format!(
            "# clothbench run: {} ({} / {})\n\n{} vertices, dt {} s, {} steps, recorded every {}.\n\n{DESCRIPTION_MARKER}{json}\n```\n",
            d.scene_name, d.technique, d.collision, d.vertices, d.dt, d.steps, d.record_every
        );
        let r = self.rec();
        // The layout `rerun file.rrd` opens with, in the file itself, made from the run.
        let layout = blueprint(start.model, &d.collision);
        layout.send(r, rerun::blueprint::BlueprintActivation { make_active: true, make_default: true }).map_err(|e| rerr(&self.path, e))?;
        r.log_static(DESCRIPTION_ENTITY, &rerun::TextDocument::from_markdown(md)).map_err(|e| rerr(&self.path, e))?;
        r.log_static("world", &rerun::ViewCoordinates::RIGHT_HAND_Y_UP()).map_err(|e| rerr(&self.path, e))?;
        let m = start.model;
        r.log_static(
            CLOTH_ENTITY,
            &rerun::Mesh3D::update_fields()
                .with_triangle_indices(m.triangles.iter().map(|t| rerun::datatypes::UVec3D::new(t[0], t[1], t[2])))
                .with_vertex_colors(vertex_piece_colours(m).into_iter().map(|c| rerun::Color::from_rgb(c[0], c[1], c[2]))),
        )
        .map_err(|e| rerr(&self.path, e))?;
        r.set_time_sequence("step", 0);
        r.set_duration_secs("sim_time", 0.0);
        r.log(
            CLOTH_ENTITY,
            &rerun::Mesh3D::update_fields().with_vertex_positions(to_f32(&start.initial.x)).with_vertex_normals(cloth_normals(m, &start.initial.x)),
        )
        .map_err(|e| rerr(&self.path, e))?;
        self.seams(m, &start.initial.x)?;
        if let Some(b) = start.body {
            self.body(b, m.body.is_static(), true)?;
        }
        Ok(())
    }

    fn step(&mut self, f: &Frame) -> Result<(), RecordError> {
        let r = self.rec();
        r.set_time_sequence("step", f.state.step as i64);
        r.set_duration_secs("sim_time", f.state.time);
        let x = &f.state.x;
        r.log(CLOTH_ENTITY, &rerun::Mesh3D::update_fields().with_vertex_positions(to_f32(x)).with_vertex_normals(cloth_normals(f.model, x)))
            .map_err(|e| rerr(&self.path, e))?;
        self.seams(f.model, x)?;
        if let Some(b) = f.body_update {
            if !f.model.body.is_static() {
                self.body(b, false, false)?;
            }
        }
        let at = |i: usize| f.contacts.positions.get(i).copied().unwrap_or(x[i]).as_vec3().to_array();
        let colliding: Vec<[f32; 3]> = f.contacts.body.iter().enumerate().filter(|(_, c)| c.is_some()).map(|(i, _)| at(i)).collect();
        self.points("world/cloth/colliding", colliding, [255, 220, 40], 0.003)?;
        self.points("world/cloth/misses", f.truth.misses.iter().map(|&i| at(i as usize)).collect(), [240, 30, 30], 0.005)?;
        self.points("world/cloth/false_hits", f.truth.false_hits.iter().map(|&i| at(i as usize)).collect(), [255, 140, 0], 0.005)?;
        if !f.contacts.rays.is_empty() {
            let rays = &f.contacts.rays;
            let arrows = rerun::Arrows3D::from_vectors(rays.iter().map(|ray| (ray.direction * ray.hit.unwrap_or(ray.length)).as_vec3().to_array()))
                .with_origins(rays.iter().map(|ray| ray.origin.as_vec3().to_array()))
                .with_colors(
                    rays.iter().map(|ray| if ray.hit.is_some() { rerun::Color::from_rgb(30, 220, 60) } else { rerun::Color::from_rgb(150, 150, 150) }),
                );
            self.rec().log("world/rays", &arrows).map_err(|e| rerr(&self.path, e))?;
        }
        if let Some(m) = &f.contacts.maps {
            self.maps(m)?;
        }
        let mt = f.metrics;
        let r = self.rec();
        let scalars: [(&str, f64); 10] = [
            ("metrics/wall_ms", mt.wall_s * 1e3),
            ("metrics/max_strain", mt.max_strain),
            ("metrics/penetrating", mt.penetrating as f64),
            ("metrics/max_penetration_m", mt.max_penetration_m),
            ("metrics/misses", mt.misses as f64),
            ("metrics/false_hits", mt.false_hits as f64),
            ("metrics/wrong_responses", mt.wrong_responses as f64),
            ("metrics/reported", mt.reported as f64),
            ("metrics/kinetic_energy_j", mt.kinetic_energy),
            ("metrics/potential_energy_j", mt.potential_energy),
        ];
        for (name, v) in scalars {
            r.log(name, &rerun::Scalars::single(v)).map_err(|e| rerr(&self.path, e))?;
        }
        if !f.model.seams.is_empty() {
            r.log("metrics/seams_open", &rerun::Scalars::single(mt.seams_open as f64)).map_err(|e| rerr(&self.path, e))?;
        }
        if let Some(s) = mt.self_intersections {
            r.log("metrics/self_intersections", &rerun::Scalars::single(s as f64)).map_err(|e| rerr(&self.path, e))?;
        }
        if let Some(h) = mt.ray_hits {
            for (name, v) in [("body", h.body), ("cloth", h.cloth), ("second_ray", h.second_ray), ("inside", h.inside)] {
                r.log(format!("metrics/ray_hits/{name}"), &rerun::Scalars::single(v as f64)).map_err(|e| rerr(&self.path, e))?;
            }
        }
        if let Some(c) = mt.self_contact {
            for (name, v) in [("repulsions", c.repulsions), ("impacts", c.impacts), ("unresolved", c.unresolved), ("untangled", c.untangled)] {
                r.log(format!("metrics/self_contact/{name}"), &rerun::Scalars::single(v as f64)).map_err(|e| rerr(&self.path, e))?;
            }
        }
        for (stage, secs) in &f.times.0 {
            r.log(format!("metrics/stage_ms/{stage}"), &rerun::Scalars::single(secs * 1e3)).map_err(|e| rerr(&self.path, e))?;
        }
        Ok(())
    }

    fn end(&mut self, summary: &RunSummary) -> Result<(), RecordError> {
        if let Some(r) = self.rec.take() {
            let json = serde_json::to_string_pretty(summary).map_err(|e| rerr(&self.path, e))?;
            r.log_static("run/summary", &rerun::TextDocument::from_markdown(format!("# Summary\n\n{DESCRIPTION_MARKER}{json}\n```\n")))
                .map_err(|e| rerr(&self.path, e))?;
            r.flush_blocking().map_err(|e| rerr(&self.path, e))?;
        }
        Ok(())
    }
}

impl Drop for RerunSink {
    fn drop(&mut self) {
        if let Some(r) = self.rec.take() {
            let _ = r.flush_blocking();
        }
    }
}
