//! A rigged human body (kind = "human"): a closed mesh, its skeleton and
//! skinning weights, named poses, and an optional BVH motion; shipped as
//! bodies/makehuman (MakeHuman's CC0 base mesh and default rig, converted by
//! scripts/convert-makehuman.py). A body directory holds `body.obj`,
//! `rig.json` and `poses.toml`.

use super::motion::{self, JointSample, Motion};
use super::retarget::Retarget;
use super::skin::{rotation_xyz_degrees, Joint, Rig, MAX_INFLUENCES};
use super::BodyError;
use crate::geometry::TriMesh;
use glam::{DAffine3, DQuat, DVec3};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// What a human body is made of, in plain terms (the scene's `[body]`
/// resolved by the body module): where its files are and how it is posed.
#[derive(Debug, Clone)]
pub struct HumanSpec<'a> {
    /// The body directory: body.obj, rig.json, poses.toml.
    pub dir: PathBuf,
    /// Standing height, m (the mesh is scaled to it).
    pub height: f64,
    /// A pose of poses.toml.
    pub named_pose: &'a str,
    /// Joint -> [x, y, z] degrees, in place of the named pose's.
    pub joint_angles: &'a BTreeMap<String, [f64; 3]>,
    pub motion: Option<MotionSpec>,
    /// Stand the moving body on the floor (y = 0 of its own frame, its feet
    /// at rest): raised or lowered once so its lowest point over the clip
    /// touches it.
    pub ground: bool,
    /// Where the pose fields came from, for messages (the scene file).
    pub named_in: &'a Path,
}

/// A BVH motion to play, resolved.
#[derive(Debug, Clone)]
pub struct MotionSpec {
    pub path: PathBuf,
    pub speed: f64,
    pub start_frame: f64,
    pub looped: bool,
    /// Metres per unit of the file's root positions, at the shipped body's
    /// height; with `retarget`, a factor on the map's leg-length ratio.
    pub scale: f64,
    /// A joint map retargeting a clip made for another skeleton (retarget.rs).
    pub retarget: Option<PathBuf>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RigFile {
    #[serde(default)]
    #[allow(dead_code)]
    description: String,
    #[allow(dead_code)]
    mesh: String,
    vertex_count: usize,
    max_influences: usize,
    joints: Vec<JointFile>,
    weights: Vec<Vec<(f64, f64)>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct JointFile {
    name: String,
    parent: Option<String>,
    head: [f64; 3],
}

fn asset_error(path: &Path, field: impl Into<String>, message: impl Into<String>) -> BodyError {
    BodyError::Asset { path: path.display().to_string(), field: field.into(), message: message.into() }
}

/// A rig file's text for a mesh of `vertex_count` vertices. Any text gives
/// a rig or an error naming the field (fuzzed).
pub fn parse_rig(path: &Path, text: &str, vertex_count: usize) -> Result<Rig, BodyError> {
    let err = |field: String, m: String| asset_error(path, field, m);
    let file: RigFile = serde_json::from_str(text).map_err(|e| err(format!("line {}", e.line()), e.to_string()))?;
    if file.max_influences > MAX_INFLUENCES {
        return Err(err("max_influences".into(), format!("expected at most {MAX_INFLUENCES} influences per vertex, got {}", file.max_influences)));
    }
    if file.vertex_count != vertex_count || file.weights.len() != vertex_count {
        return Err(err(
            "weights".into(),
            format!(
                "expected the weights of the body mesh's {vertex_count} vertices, got {} weight lists (vertex_count = {}): a weight file for another mesh?",
                file.weights.len(),
                file.vertex_count
            ),
        ));
    }
    if file.joints.is_empty() || file.joints.len() > 4096 {
        return Err(err("joints".into(), format!("expected 1 to 4096 joints, got {}", file.joints.len())));
    }
    let mut joints: Vec<Joint> = Vec::with_capacity(file.joints.len());
    for (i, j) in file.joints.iter().enumerate() {
        let f = |k: &str| format!("joints[{i}].{k}");
        if joints.iter().any(|o| o.name == j.name) {
            return Err(err(f("name"), format!("expected unique joint names, `{}` is used twice", j.name)));
        }
        let parent = match &j.parent {
            None => None,
            Some(p) => Some(
                joints.iter().position(|o| &o.name == p).ok_or_else(|| err(f("parent"), format!("expected a joint listed before `{}`, got `{p}`", j.name)))?,
            ),
        };
        if !j.head.iter().all(|x| x.is_finite()) {
            return Err(err(f("head"), format!("expected a finite position in metres, got {:?}", j.head)));
        }
        joints.push(Joint { name: j.name.clone(), parent, head: DVec3::from(j.head) });
    }
    let mut influences = Vec::with_capacity(vertex_count);
    for (v, list) in file.weights.iter().enumerate() {
        let f = format!("weights[{v}]");
        if list.is_empty() || list.len() > file.max_influences.max(1) {
            return Err(err(f, format!("expected 1 to {} (joint, weight) pairs, got {}", file.max_influences, list.len())));
        }
        let mut inf = [(0u32, 0.0); MAX_INFLUENCES];
        let mut total = 0.0;
        for (k, &(j, w)) in list.iter().enumerate() {
            if !(j >= 0.0 && j.fract() == 0.0 && (j as usize) < joints.len()) {
                return Err(err(f, format!("expected a joint index below {}, got {j}", joints.len())));
            }
            if !(w.is_finite() && w >= 0.0) {
                return Err(err(f, format!("expected weights >= 0, got {w}")));
            }
            inf[k] = (j as u32, w);
            total += w;
        }
        if !(total > 1e-9) {
            return Err(err(f, "expected weights with a positive sum".to_string()));
        }
        for x in &mut inf {
            x.1 /= total;
        }
        influences.push(inf);
    }
    Ok(Rig { joints, influences })
}

/// Named poses: pose -> joint -> `[x, y, z]` degrees.
pub type NamedPoses = BTreeMap<String, BTreeMap<String, [f64; 3]>>;

/// A motion driving the rig, with how it plays.
#[derive(Debug, Clone)]
pub struct Playback {
    pub motion: Motion,
    /// How the clip drives the rig: by joint name, or retargeted.
    pub drive: Drive,
    pub speed: f64,
    pub start_frame: f64,
    pub looped: bool,
    /// Metres per unit of the file's root positions (after the body's scale).
    pub position_scale: f64,
    /// Metres the root is raised at every half-frame (index 2f) to stand
    /// the body on the floor (`ground`), linear between; empty without.
    pub ground: Vec<f64>,
}

/// How a clip's joints drive the rig.
#[derive(Debug, Clone)]
pub enum Drive {
    /// A clip made for the rig: the rig joint of each clip joint (same
    /// names), its rotation applied as the joint's local rotation.
    ByName(Vec<usize>),
    /// A clip made for another skeleton, through a joint map.
    Retargeted(Retarget),
}

impl Playback {
    /// The clip's local rotation of each rig joint (identity where it sets
    /// none) and the root's displacement (m) for the clip's `samples`.
    fn rig_pose(&self, rig: &super::skin::Rig, samples: &[JointSample]) -> (Vec<DQuat>, DVec3) {
        let (local, displacement) = match &self.drive {
            Drive::ByName(rig_joint) => {
                let mut local = vec![DQuat::IDENTITY; rig.joints.len()];
                for (k, s) in samples.iter().enumerate() {
                    local[rig_joint[k]] = s.rotation;
                }
                (local, samples[0].position.map_or(DVec3::ZERO, |p| p - self.motion.joints[0].offset))
            }
            Drive::Retargeted(r) => r.rig_pose(&self.motion, rig, samples),
        };
        (local, displacement * self.position_scale)
    }

    /// The floor's lift of the root (m) at (fractional) frame `f`.
    fn ground_at(&self, f: f64) -> f64 {
        let n = self.ground.len();
        if n == 0 {
            return 0.0;
        }
        let k = 2.0 * f;
        let i = (k.floor() as usize).min(n - 1);
        let j = if self.looped { (i + 1) % n } else { (i + 1).min(n - 1) };
        let w = k - i as f64;
        self.ground[i] * (1.0 - w) + self.ground[j] * w
    }
}

/// A human body ready to pose: rest mesh and rig in metres (scaled to the
/// scene's height), the scene's pose, the motion.
#[derive(Debug, Clone)]
pub struct HumanBody {
    pub rest: TriMesh,
    pub rig: Rig,
    /// The pose's local rotation of each joint (identity where it sets none).
    pub pose: Vec<DQuat>,
    pub playback: Option<Playback>,
    /// `sweep_bounds`, computed once.
    pub sweep: Option<crate::geometry::Aabb>,
}

impl HumanBody {
    /// Loads and poses the body `spec` describes.
    pub fn load(spec: &HumanSpec) -> Result<Self, BodyError> {
        let (desc, scene_file, dir) = (spec, spec.named_in, &spec.dir);
        let read = |name: &str| -> Result<(PathBuf, String), BodyError> {
            let p = dir.join(name);
            std::fs::read_to_string(&p).map(|t| (p.clone(), t)).map_err(|e| asset_error(&p, "(file)", format!("cannot read: {e}")))
        };
        let obj = dir.join("body.obj");
        let mut rest = super::load_obj(&obj, 1.0, [0.0; 3], [0.0; 3])?;
        let (rig_path, rig_text) = read("rig.json")?;
        let mut rig = parse_rig(&rig_path, &rig_text, rest.positions.len())?;
        let (poses_path, poses_text) = read("poses.toml")?;
        let poses: NamedPoses = toml::from_str(&poses_text).map_err(|e| asset_error(&poses_path, "(file)", e.to_string()))?;

        let b = rest.bounds();
        let s = desc.height / (b.max.y - b.min.y);
        for p in &mut rest.positions {
            *p *= s;
        }
        rig = rig.scaled(s);

        let scene_err = |field: String, m: String| asset_error(scene_file, field, m);
        let joint = |name: &str, field: String| {
            rig.joint_index(name).ok_or_else(|| scene_err(field, format!("expected a joint of the rig in {}, got `{name}`", rig_path.display())))
        };
        let mut pose = vec![DQuat::IDENTITY; rig.joints.len()];
        let named = poses.get(desc.named_pose).ok_or_else(|| {
            scene_err(
                "body.named_pose".into(),
                format!(
                    "expected one of the poses in {} ({}), got `{}`",
                    poses_path.display(),
                    poses.keys().cloned().collect::<Vec<_>>().join(", "),
                    desc.named_pose
                ),
            )
        })?;
        for (name, angles) in named {
            let j = rig.joint_index(name).ok_or_else(|| asset_error(&poses_path, format!("{}.{name}", desc.named_pose), "expected a joint of the rig"))?;
            pose[j] = rotation_xyz_degrees(*angles);
        }
        for (name, angles) in desc.joint_angles.iter() {
            let j = joint(name, format!("body.joint_angles.{name}"))?;
            pose[j] = rotation_xyz_degrees(*angles);
        }
        let playback = match &desc.motion {
            None => None,
            Some(m) => Some(playback(m, &rig, &rig_path, s)?),
        };
        let mut body = Self { rest, rig, pose, playback, sweep: None };
        if desc.ground {
            body.stand_on_the_floor();
        }
        body.sweep = body.sweep_bounds();
        Ok(body)
    }

    /// Whether the body changes over time.
    pub fn moves(&self) -> bool {
        self.playback.is_some()
    }

    /// Local rotations and root displacement (m) at time t (s).
    pub fn local_pose(&self, t: f64) -> (Vec<DQuat>, DVec3) {
        let Some(p) = &self.playback else { return (self.pose.clone(), DVec3::ZERO) };
        let f = p.motion.playhead(t, p.speed, p.start_frame, p.looped);
        let (local, root) = self.pose_at_frame(p, f);
        (local, root + DVec3::Y * p.ground_at(f))
    }

    /// The clip's pose at (fractional) frame `f` on the scene's pose, before the floor's lift.
    fn pose_at_frame(&self, p: &Playback, f: f64) -> (Vec<DQuat>, DVec3) {
        let (clip, root) = p.rig_pose(&self.rig, &p.motion.sample_frame(f, p.looped));
        (clip.iter().zip(&self.pose).map(|(c, pose)| *c * *pose).collect(), root)
    }

    /// The playback times at which the clip's poses are sampled to bound
    /// it: every frame and the half-way points between (rotations
    /// interpolate), from its start frame.
    pub fn clip_times(&self) -> Vec<f64> {
        let Some(p) = &self.playback else { return Vec::new() };
        let frames = p.motion.frames.len();
        (0..2 * frames).map(|k| ((k as f64 * 0.5 - p.start_frame) * p.motion.frame_time / p.speed).max(0.0)).collect()
    }

    /// Stands the body on the floor: at every frame and half-frame of the
    /// clip the root is raised or lowered so the body's lowest point is at
    /// y = 0 (a walk has a foot down at every instant), linear between.
    fn stand_on_the_floor(&mut self) {
        let Some(p) = &self.playback else { return };
        let n = p.motion.frames.len();
        let keys = if p.looped { 2 * n } else { 2 * n - 1 };
        let ground: Vec<f64> = (0..keys)
            .map(|k| {
                let (local, root) = self.pose_at_frame(p, k as f64 * 0.5);
                let positions = self.rig.skin(&self.rest.positions, &self.rig.joint_transforms(&local, root));
                -positions.iter().map(|q| q.y).fold(f64::INFINITY, f64::min)
            })
            .collect();
        if let Some(p) = self.playback.as_mut() {
            p.ground = ground;
        }
    }

    /// Each joint's transform at time t: what the GPU skinning kernels take.
    pub fn joint_transforms(&self, t: f64) -> Vec<DAffine3> {
        let (local, root) = self.local_pose(t);
        self.rig.joint_transforms(&local, root)
    }

    /// The skinned mesh at time t (before the body's rigid placement) and its joints' transforms.
    pub fn mesh_at(&self, t: f64) -> (TriMesh, Vec<DAffine3>) {
        let transforms = self.joint_transforms(t);
        let (positions, normals) = self.rig.skin_with_normals(&self.rest.positions, &self.rest.normals, &transforms);
        (TriMesh { positions, normals, triangles: self.rest.triangles.clone(), part_starts: self.rest.part_starts.clone() }, transforms)
    }

    /// The box every frame of the motion stays in (before the rigid
    /// placement), so maps of the moving body can be framed without its
    /// mesh; `None` for a body that does not move.
    pub fn sweep_bounds(&self) -> Option<crate::geometry::Aabb> {
        self.playback.as_ref()?;
        let mut b = crate::geometry::Aabb::EMPTY;
        for t in self.clip_times() {
            // Positions only: the box needs no normals.
            let positions = self.rig.skin(&self.rest.positions, &self.joint_transforms(t));
            b = b.union(&TriMesh { positions, ..Default::default() }.bounds());
        }
        Some(b)
    }
}

/// A scene's motion loaded and resolved against the rig (scaled by `s`, the
/// body's height over the mesh's): by joint name, or through its joint map.
fn playback(m: &MotionSpec, rig: &super::skin::Rig, rig_path: &Path, s: f64) -> Result<Playback, BodyError> {
    let read = |path: &Path| std::fs::read_to_string(path).map_err(|e| asset_error(path, "(file)", format!("cannot read: {e}")));
    let motion = motion::parse(&read(&m.path)?).map_err(|e| asset_error(&m.path, e.line, e.message))?;
    if let Some(jump) = motion.cycle_break().filter(|_| m.looped) {
        return Err(asset_error(
            &m.path,
            "body.motion.looped",
            format!("the clip is not a cycle ({jump}): looped playback would jerk; set `looped = false` to hold the last frame"),
        ));
    }
    let (drive, position_scale) = match &m.retarget {
        Some(map) => {
            let r = Retarget::parse(map, &read(map)?, &motion, rig, m.start_frame)?;
            let scale = r.scale * m.scale;
            (Drive::Retargeted(r), scale)
        }
        None => {
            let by_name = motion
                .joints
                .iter()
                .map(|mj| {
                    rig.joint_index(&mj.name).ok_or_else(|| {
                        asset_error(
                            &m.path,
                            format!("joint {}", mj.name),
                            format!("expected a joint of the rig in {} (or a `retarget` map)", rig_path.display()),
                        )
                    })
                })
                .collect::<Result<Vec<_>, _>>()?;
            (Drive::ByName(by_name), m.scale * s)
        }
    };
    Ok(Playback { motion, drive, speed: m.speed, start_frame: m.start_frame, looped: m.looped, position_scale, ground: Vec::new() })
}
