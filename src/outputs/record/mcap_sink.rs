//! MCAP recording (zstd chunks) with the well-known Foxglove schemas where
//! one fits, and one JSON channel for per-step metrics and timings.
//!
//! Topics (documented in docs/guide/recordings.md):
//! `/cloth` (foxglove.PointCloud: x y z nx ny nz, f32), `/body`
//! (foxglove.SceneUpdate), `/collisions/colliding`, `/collisions/misses`,
//! `/collisions/false_hits` (foxglove.PointCloud: x y z), `/collisions/rays`
//! (foxglove.SceneUpdate, a line list), `/maps/{front,back}/{depth,normal}`
//! (foxglove.RawImage, `32FC1` / `rgba8`), `/seams` (foxglove.SceneUpdate:
//! each seam's two sides as line strips, when the scene has seams), `/metrics` (JSON).
//! Metadata `clothbench.run` holds the run description; attachments hold the
//! scene files and an OBJ body, so the file alone can be re-run.

use super::{cloth_normals, RecordError, RunStart, Sink};
use crate::body::{BodyPose, Primitive};
use crate::collision::image::DepthNormalMaps;
use crate::runner::{Frame, RunSummary};
use foxglove::messages as fg;
use foxglove::Encode;
use glam::{DQuat, DVec3};
use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

pub const METRICS_TOPIC: &str = "/metrics";
pub const RUN_METADATA: &str = "clothbench.run";
pub const SUMMARY_METADATA: &str = "clothbench.summary";

/// One message of the `/metrics` channel: the step's metrics and its
/// per-stage times. Its JSON schema is derived (`metrics_schema`), so it
/// cannot drift from what is written.
#[derive(serde::Serialize, schemars::JsonSchema)]
#[schemars(title = "clothbench.StepMetrics")]
pub(crate) struct MetricsMessage {
    #[serde(flatten)]
    metrics: crate::runner::StepMetrics,
    /// Seconds per stage (names: technique::Stage).
    stage_s: BTreeMap<String, f64>,
}

/// The JSON schema of the `/metrics` channel.
pub(crate) fn metrics_schema() -> String {
    serde_json::to_string(&schemars::schema_for!(MetricsMessage)).expect("a schema serialises")
}

pub struct McapSink {
    path: PathBuf,
    writer: Option<mcap::Writer<BufWriter<File>>>,
    channels: BTreeMap<&'static str, u16>,
    sequence: u32,
    dt: f64,
}

fn nanos(t: f64) -> u64 {
    (t.max(0.0) * 1e9).round() as u64
}

fn timestamp(t: f64) -> Option<fg::Timestamp> {
    let ns = nanos(t);
    Some(fg::Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32))
}

fn vec3(v: DVec3) -> Option<fg::Vector3> {
    Some(fg::Vector3 { x: v.x, y: v.y, z: v.z })
}

fn pose(p: DVec3, q: DQuat) -> Option<fg::Pose> {
    Some(fg::Pose { position: vec3(p), orientation: Some(fg::Quaternion { x: q.x, y: q.y, z: q.z, w: q.w }) })
}

fn color(r: f64, g: f64, b: f64, a: f64) -> Option<fg::Color> {
    Some(fg::Color { r, g, b, a })
}

/// A point cloud of f32 fields packed per point.
fn point_cloud(t: f64, names: &[&str], data: &[f32]) -> fg::PointCloud {
    let fields = names
        .iter()
        .enumerate()
        .map(|(i, n)| fg::PackedElementField { name: n.to_string(), offset: 4 * i as u32, r#type: fg::packed_element_field::NumericType::Float32 as i32 })
        .collect();
    let bytes: Vec<u8> = data.iter().flat_map(|f| f.to_le_bytes()).collect();
    fg::PointCloud {
        timestamp: timestamp(t),
        frame_id: "world".into(),
        pose: pose(DVec3::ZERO, DQuat::IDENTITY),
        point_stride: 4 * names.len() as u32,
        fields,
        data: bytes.into(),
    }
}

fn body_entity(t: f64, body: &BodyPose) -> fg::SceneUpdate {
    let grey = color(0.7, 0.7, 0.75, 1.0);
    let mut e = fg::SceneEntity { timestamp: timestamp(t), frame_id: "world".into(), id: "body".into(), ..Default::default() };
    if body.exact_mesh_bvh.is_some() || body.primitives.iter().any(|p| matches!(p, Primitive::Plane { .. })) {
        // OBJ bodies and the ground slab: the triangle mesh itself.
        let m = &body.mesh;
        e.triangles.push(fg::TriangleListPrimitive {
            pose: pose(DVec3::ZERO, DQuat::IDENTITY),
            points: m.positions.iter().map(|p| fg::Point3 { x: p.x, y: p.y, z: p.z }).collect(),
            color: grey,
            colors: Vec::new(),
            indices: m.triangles.iter().flatten().copied().collect(),
        });
    } else {
        for p in &body.primitives {
            match *p {
                Primitive::Sphere { center, radius } => {
                    e.spheres.push(fg::SpherePrimitive { pose: pose(center, DQuat::IDENTITY), size: vec3(DVec3::splat(2.0 * radius)), color: grey })
                }
                Primitive::Capsule { a, b, radius } => {
                    let axis = b - a;
                    let q = if axis.length() > 1e-12 { DQuat::from_rotation_arc(DVec3::Z, axis.normalize()) } else { DQuat::IDENTITY };
                    e.cylinders.push(fg::CylinderPrimitive {
                        pose: pose((a + b) * 0.5, q),
                        size: vec3(DVec3::new(2.0 * radius, 2.0 * radius, axis.length())),
                        bottom_scale: 1.0,
                        top_scale: 1.0,
                        color: grey,
                    });
                    for c in [a, b] {
                        e.spheres.push(fg::SpherePrimitive { pose: pose(c, DQuat::IDENTITY), size: vec3(DVec3::splat(2.0 * radius)), color: grey });
                    }
                }
                Primitive::Plane { .. } => {}
            }
        }
    }
    fg::SceneUpdate { deletions: Vec::new(), entities: vec![e] }
}

impl McapSink {
    /// Creates the file now, so an unwritable path fails before the run starts.
    pub fn create(path: &Path) -> Result<Self, RecordError> {
        crate::output::check_path(path)?;
        let file = File::create(path).map_err(|e| RecordError::io(path, format!("cannot create: {e}")))?;
        let writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile("")
            .library(format!("clothbench {}", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .map_err(|e| RecordError::io(path, e))?;
        Ok(Self { path: path.to_path_buf(), writer: Some(writer), channels: BTreeMap::new(), sequence: 0, dt: 0.0 })
    }

    fn err(&self, e: impl std::fmt::Display) -> RecordError {
        RecordError::io(&self.path, e)
    }

    fn channel<M: Encode>(&mut self, topic: &'static str) -> Result<u16, RecordError> {
        if let Some(id) = self.channels.get(topic) {
            return Ok(*id);
        }
        let schema = M::get_schema().expect("foxglove messages have schemas");
        let w = self.writer.as_mut().expect("open");
        let sid = w.add_schema(&schema.name, &schema.encoding, &schema.data).map_err(|e| RecordError::io(&self.path, e))?;
        let id = w.add_channel(sid, topic, &M::get_message_encoding(), &BTreeMap::new()).map_err(|e| RecordError::io(&self.path, e))?;
        self.channels.insert(topic, id);
        Ok(id)
    }

    fn write<M: Encode>(&mut self, topic: &'static str, t: f64, msg: &M) -> Result<(), RecordError> {
        let id = self.channel::<M>(topic)?;
        let mut buf = Vec::with_capacity(msg.encoded_len().unwrap_or(1024));
        msg.encode(&mut buf).map_err(|e| self.err(e))?;
        self.write_raw(id, t, &buf)
    }

    fn write_raw(&mut self, id: u16, t: f64, data: &[u8]) -> Result<(), RecordError> {
        self.sequence += 1;
        let header = mcap::records::MessageHeader { channel_id: id, sequence: self.sequence, log_time: nanos(t), publish_time: nanos(t) };
        let path = self.path.clone();
        self.writer.as_mut().expect("open").write_to_known_channel(&header, data).map_err(|e| RecordError::io(&path, e))
    }

    fn metrics_channel(&mut self) -> Result<u16, RecordError> {
        if let Some(id) = self.channels.get(METRICS_TOPIC) {
            return Ok(*id);
        }
        let path = self.path.clone();
        let w = self.writer.as_mut().expect("open");
        let sid = w.add_schema("clothbench.StepMetrics", "jsonschema", metrics_schema().as_bytes()).map_err(|e| RecordError::io(&path, e))?;
        let id = w.add_channel(sid, METRICS_TOPIC, "json", &BTreeMap::new()).map_err(|e| RecordError::io(&path, e))?;
        self.channels.insert(METRICS_TOPIC, id);
        Ok(id)
    }

    fn maps(&mut self, t: f64, maps: &DepthNormalMaps) -> Result<(), RecordError> {
        let r = maps.resolution;
        for (topic_d, topic_n, depth, normal) in [
            ("/maps/front/depth", "/maps/front/normal", &maps.front_depth, &maps.front_normal),
            ("/maps/back/depth", "/maps/back/normal", &maps.back_depth, &maps.back_normal),
        ] {
            let d: Vec<u8> = depth.iter().flat_map(|f| f.to_le_bytes()).collect();
            let img =
                fg::RawImage { timestamp: timestamp(t), frame_id: "maps".into(), width: r, height: r, encoding: "32FC1".into(), step: 4 * r, data: d.into() };
            self.write(topic_d, t, &img)?;
            let n: Vec<u8> = normal.iter().flatten().copied().collect();
            let img =
                fg::RawImage { timestamp: timestamp(t), frame_id: "maps".into(), width: r, height: r, encoding: "rgba8".into(), step: 4 * r, data: n.into() };
            self.write(topic_n, t, &img)?;
        }
        // A moving body's surface velocity, m/s: three f32 (x y z) a texel.
        for (topic, velocity) in [("/maps/front/velocity", &maps.front_velocity), ("/maps/back/velocity", &maps.back_velocity)] {
            if velocity.is_empty() {
                continue;
            }
            let data: Vec<u8> = velocity.as_flattened().iter().flat_map(|f| f.to_le_bytes()).collect();
            let img = fg::RawImage {
                timestamp: timestamp(t),
                frame_id: "maps".into(),
                width: r,
                height: r,
                encoding: "32FC3".into(),
                step: 12 * r,
                data: data.into(),
            };
            self.write(topic, t, &img)?;
        }
        Ok(())
    }

    fn cloth(&mut self, model: &crate::model::Model, t: f64, x: &[DVec3]) -> Result<(), RecordError> {
        let normals = cloth_normals(model, x);
        let mut data = Vec::with_capacity(x.len() * 6);
        for (p, n) in x.iter().zip(&normals) {
            data.extend_from_slice(&[p.x as f32, p.y as f32, p.z as f32, n[0], n[1], n[2]]);
        }
        self.write("/cloth", t, &point_cloud(t, &["x", "y", "z", "nx", "ny", "nz"], &data))
    }

    /// Each seam's two sides as yellow line strips (they meet once it has closed).
    fn seams(&mut self, model: &crate::model::Model, t: f64, x: &[DVec3]) -> Result<(), RecordError> {
        if model.seams.is_empty() {
            return Ok(());
        }
        let lines = super::seam_lines(model, x)
            .into_iter()
            .map(|strip| fg::LinePrimitive {
                r#type: fg::line_primitive::Type::LineStrip as i32,
                pose: pose(DVec3::ZERO, DQuat::IDENTITY),
                thickness: 2.0,
                scale_invariant: true,
                points: strip.iter().map(|p| fg::Point3 { x: p[0] as f64, y: p[1] as f64, z: p[2] as f64 }).collect(),
                color: color(0.98, 0.9, 0.15, 1.0),
                ..Default::default()
            })
            .collect();
        let e = fg::SceneEntity { timestamp: timestamp(t), frame_id: "world".into(), id: "seams".into(), lines, ..Default::default() };
        self.write("/seams", t, &fg::SceneUpdate { deletions: Vec::new(), entities: vec![e] })
    }

    fn finish(&mut self) -> Result<(), RecordError> {
        if let Some(mut w) = self.writer.take() {
            w.finish().map_err(|e| self.err(e))?;
        }
        Ok(())
    }
}

impl Sink for McapSink {
    fn begin(&mut self, start: &RunStart) -> Result<(), RecordError> {
        let d = start.description;
        self.dt = d.dt;
        let mut meta = BTreeMap::new();
        meta.insert("description_json".to_string(), serde_json::to_string(d).map_err(|e| self.err(e))?);
        meta.insert("scene".to_string(), d.scene_name.clone());
        meta.insert("technique".to_string(), d.technique.clone());
        meta.insert("collision".to_string(), d.collision.clone());
        meta.insert("device".to_string(), d.device.clone());
        meta.insert("version".to_string(), d.version.clone());
        meta.insert("git_revision".to_string(), d.git_revision.clone().unwrap_or_else(|| "unknown".into()));
        meta.insert("dt".to_string(), d.dt.to_string());
        meta.insert("steps".to_string(), d.steps.to_string());
        meta.insert("record_every".to_string(), d.record_every.to_string());
        meta.insert("effective_scene".to_string(), d.effective_scene.clone());
        let path = self.path.clone();
        let w = self.writer.as_mut().expect("open");
        w.write_metadata(&mcap::records::Metadata { name: RUN_METADATA.into(), metadata: meta }).map_err(|e| RecordError::io(&path, e))?;
        let mut attach = |name: &str, media: &str, data: &[u8]| {
            w.attach(&mcap::Attachment { log_time: 0, create_time: 0, name: name.into(), media_type: media.into(), data: Cow::Borrowed(data) })
                .map_err(|e| RecordError::io(&path, e))
        };
        attach("scene.toml", "application/toml", d.scene_text.as_bytes())?;
        attach("effective_scene.toml", "application/toml", d.effective_scene.as_bytes())?;
        if let Some((name, text)) = &d.body_obj {
            attach(name, "model/obj", text.as_bytes())?;
        }
        if let Some(b) = start.body {
            self.write("/body", 0.0, &body_entity(0.0, b))?;
        }
        self.cloth(start.model, 0.0, &start.initial.x)?;
        self.seams(start.model, 0.0, &start.initial.x)
    }

    fn step(&mut self, f: &Frame) -> Result<(), RecordError> {
        let t = f.state.time;
        self.cloth(f.model, t, &f.state.x)?;
        self.seams(f.model, t, &f.state.x)?;
        if let Some(b) = f.body_update {
            if f.state.step > 1 || !f.model.body.is_static() {
                self.write("/body", t, &body_entity(t, b))?;
            }
        }
        let pts = |ids: &mut dyn Iterator<Item = usize>| -> Vec<f32> {
            ids.flat_map(|i| {
                let p = f.contacts.positions.get(i).copied().unwrap_or(f.state.x[i]);
                [p.x as f32, p.y as f32, p.z as f32]
            })
            .collect()
        };
        let colliding = pts(&mut f.contacts.body.iter().enumerate().filter(|(_, c)| c.is_some()).map(|(i, _)| i));
        let misses = pts(&mut f.truth.misses.iter().map(|&i| i as usize));
        let false_hits = pts(&mut f.truth.false_hits.iter().map(|&i| i as usize));
        self.write("/collisions/colliding", t, &point_cloud(t, &["x", "y", "z"], &colliding))?;
        self.write("/collisions/misses", t, &point_cloud(t, &["x", "y", "z"], &misses))?;
        self.write("/collisions/false_hits", t, &point_cloud(t, &["x", "y", "z"], &false_hits))?;
        if !f.contacts.rays.is_empty() {
            let mut line = fg::LinePrimitive {
                r#type: fg::line_primitive::Type::LineList as i32,
                pose: pose(DVec3::ZERO, DQuat::IDENTITY),
                thickness: 1.0,
                scale_invariant: true,
                ..Default::default()
            };
            for r in &f.contacts.rays {
                let end = r.origin + r.direction * r.hit.unwrap_or(r.length);
                line.points.push(fg::Point3 { x: r.origin.x, y: r.origin.y, z: r.origin.z });
                line.points.push(fg::Point3 { x: end.x, y: end.y, z: end.z });
                let c = if r.hit.is_some() { color(0.1, 0.9, 0.2, 1.0) } else { color(0.6, 0.6, 0.6, 0.6) };
                line.colors.push(c.unwrap());
                line.colors.push(c.unwrap());
            }
            let e = fg::SceneEntity { timestamp: timestamp(t), frame_id: "world".into(), id: "rays".into(), lines: vec![line], ..Default::default() };
            self.write("/collisions/rays", t, &fg::SceneUpdate { deletions: Vec::new(), entities: vec![e] })?;
        }
        if let Some(m) = &f.contacts.maps {
            self.maps(t, m)?;
        }
        let message = MetricsMessage { metrics: f.metrics.clone(), stage_s: f.times.0.iter().map(|(s, v)| (s.name().to_string(), *v)).collect() };
        let json = serde_json::to_string(&message).map_err(|e| self.err(e))?;
        let id = self.metrics_channel()?;
        self.write_raw(id, t, json.as_bytes())
    }

    fn end(&mut self, summary: &RunSummary) -> Result<(), RecordError> {
        if self.writer.is_none() {
            return Ok(());
        }
        let mut meta = BTreeMap::new();
        meta.insert("summary_json".to_string(), serde_json::to_string(summary).map_err(|e| self.err(e))?);
        let path = self.path.clone();
        self.writer
            .as_mut()
            .unwrap()
            .write_metadata(&mcap::records::Metadata { name: SUMMARY_METADATA.into(), metadata: meta })
            .map_err(|e| RecordError::io(&path, e))?;
        self.finish()
    }
}

impl Drop for McapSink {
    fn drop(&mut self) {
        // A run that ended by an error still leaves a well-formed file.
        let _ = self.finish();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Guards the hand-kept schema literal that had to follow StepMetrics:
    /// every key a message has, the schema describes, and no other.
    #[test]
    fn the_metrics_schema_describes_exactly_the_fields_written() {
        let schema: serde_json::Value = serde_json::from_str(&metrics_schema()).unwrap();
        assert_eq!(schema["title"], "clothbench.StepMetrics");
        let mut described: Vec<String> = schema["properties"].as_object().unwrap().keys().cloned().collect();
        let message = MetricsMessage { metrics: Default::default(), stage_s: [("forces".to_string(), 1e-3)].into() };
        let written = serde_json::to_value(&message).unwrap();
        let mut keys: Vec<String> = written.as_object().unwrap().keys().cloned().collect();
        described.sort();
        keys.sort();
        assert_eq!(described, keys);
        assert_eq!(schema["properties"]["time"]["type"], "number");
    }
}
