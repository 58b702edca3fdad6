//! A rigged human body (kind = "human"): a closed mesh, its skeleton and
//! skinning weights, named poses, and an optional BVH motion; shipped as
//! bodies/makehuman (MakeHuman's CC0 base mesh and default rig, converted by
//! scripts/convert-makehuman.py). A body directory holds `body.obj`,
//! `rig.json` and `poses.toml`.

use super::motion::{self, Motion};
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
    /// Metres per unit of the file's root positions, at the shipped body's height.
    pub scale: f64,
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
    /// The rig joint of each motion joint.
    pub rig_joint: Vec<usize>,
    pub speed: f64,
    pub start_frame: f64,
    pub looped: bool,
    /// Metres per unit of the file's root positions (after the body's scale).
    pub position_scale: f64,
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
            Some(m) => {
                let path = m.path.clone();
                let text = std::fs::read_to_string(&path).map_err(|e| asset_error(&path, "(file)", format!("cannot read: {e}")))?;
                let motion = motion::parse(&text).map_err(|e| asset_error(&path, e.line, e.message))?;
                let rig_joint = motion
                    .joints
                    .iter()
                    .map(|mj| {
                        rig.joint_index(&mj.name)
                            .ok_or_else(|| asset_error(&path, format!("joint {}", mj.name), format!("expected a joint of the rig in {}", rig_path.display())))
                    })
                    .collect::<Result<Vec<_>, _>>()?;
                if let Some(jump) = motion.cycle_break().filter(|_| m.looped) {
                    return Err(asset_error(
                        &path,
                        "body.motion.looped",
                        format!("the clip is not a cycle ({jump}): looped playback would jerk; set `looped = false` to hold the last frame"),
                    ));
                }
                Some(Playback { motion, rig_joint, speed: m.speed, start_frame: m.start_frame, looped: m.looped, position_scale: m.scale * s })
            }
        };
        let mut body = Self { rest, rig, pose, playback, sweep: None };
        body.sweep = body.sweep_bounds();
        Ok(body)
    }

    /// Whether the body changes over time.
    pub fn moves(&self) -> bool {
        self.playback.is_some()
    }

    /// Local rotations and root displacement (m) at time t (s).
    pub fn local_pose(&self, t: f64) -> (Vec<DQuat>, DVec3) {
        let mut local = self.pose.clone();
        let mut root = DVec3::ZERO;
        if let Some(p) = &self.playback {
            let samples = p.motion.sample(t, p.speed, p.start_frame, p.looped);
            for (k, s) in samples.iter().enumerate() {
                let j = p.rig_joint[k];
                local[j] = s.rotation * local[j];
                if k == 0 {
                    if let Some(pos) = s.position {
                        root = (pos - p.motion.joints[0].offset) * p.position_scale;
                    }
                }
            }
        }
        (local, root)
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
        let p = self.playback.as_ref()?;
        let frames = p.motion.frames.len();
        // Every frame, and the half-way points between (the rotations interpolate).
        let mut b = crate::geometry::Aabb::EMPTY;
        for k in 0..2 * frames {
            let t = (k as f64 * 0.5 - p.start_frame) * p.motion.frame_time / p.speed;
            // Positions only: the box needs no normals.
            let positions = self.rig.skin(&self.rest.positions, &self.joint_transforms(t.max(0.0)));
            b = b.union(&TriMesh { positions, ..Default::default() }.bounds());
        }
        Some(b)
    }
}
