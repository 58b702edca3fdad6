//! Retargeting a clip made for another skeleton onto the rig, through a
//! joint map file (bodies/makehuman/cmu.retarget.toml maps the CMU
//! motion-capture skeleton onto MakeHuman's default rig).
//!
//! Each mapped rig joint takes its source joint's world rotation turned by
//! the two skeletons' rest-pose difference: the rotation taking the rig's
//! rest bone (the joint to its `aim` joint) onto the source's, so a limb
//! points where the source's does whatever the rest poses (a T-pose clip on
//! an A-pose rig). A joint without an aim keeps its nearest mapped
//! ancestor's alignment (a hand stays as it sits on the forearm); rig joints
//! the map leaves out follow their parent. An entry's `adjust` turns the
//! clip's rest bone first (degrees), where the rig's shape needs room. Root positions are scaled by the
//! ratio of the skeletons' leg lengths (the map's `[scale]` chains, rest
//! offsets summed), taken from the clip's start frame horizontally (the rig
//! starts where it stands) and from the file's floor (y = 0) vertically.

use super::motion::{JointSample, Motion};
use super::skin::Rig;
use super::BodyError;
use glam::{DQuat, DVec3};
use serde::Deserialize;
use std::path::Path;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MapFile {
    #[serde(default)]
    #[allow(dead_code)]
    description: String,
    scale: ScaleChains,
    joint: Vec<JointEntry>,
}

/// Two chains, `[first joint, last joint]`, one per skeleton, whose rest
/// lengths give the metres per unit of the clip (legs: hip to ankle).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ScaleChains {
    source: [String; 2],
    rig: [String; 2],
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct JointEntry {
    source: String,
    rig: String,
    /// `[source joint, rig joint]` below the two: the bone each points
    /// along at rest, to be aligned.
    #[serde(default)]
    aim: Option<[String; 2]>,
    /// `[x, y, z]` degrees turning the clip's rest bone before its motion
    /// (the scene's angle convention): room the rig's shape needs (its
    /// hands swing past wider hips).
    #[serde(default)]
    adjust: Option<[f64; 3]>,
}

/// A clip's skeleton mapped onto the rig, resolved against both.
#[derive(Debug, Clone)]
pub struct Retarget {
    /// Per rig joint: the clip joint it follows and the alignment (rig rest
    /// bone onto the source's) applied after the source's rotation.
    follows: Vec<Option<(usize, DQuat)>>,
    /// Metres per unit of the clip's positions (after the rig's scale).
    pub scale: f64,
    /// The clip root position (file units) at which the rig's root stands
    /// at rest: the start frame's horizontally, the rig's root height over
    /// the file's floor vertically.
    origin: DVec3,
}

fn err(path: &Path, field: impl Into<String>, message: impl Into<String>) -> BodyError {
    BodyError::Asset { path: path.display().to_string(), field: field.into(), message: message.into() }
}

/// Rest positions of a clip's joints (file units), from their offsets.
fn rest_positions(motion: &Motion) -> Vec<DVec3> {
    let mut p: Vec<DVec3> = Vec::with_capacity(motion.joints.len());
    for j in &motion.joints {
        let at = j.parent.map_or(DVec3::ZERO, |q| p[q]) + j.offset;
        p.push(at);
    }
    p
}

/// Whether `below` is `above` or lies under it, by parent links.
fn descends(parents: &dyn Fn(usize) -> Option<usize>, below: usize, above: usize) -> bool {
    let mut k = Some(below);
    while let Some(i) = k {
        if i == above {
            return true;
        }
        k = parents(i);
    }
    false
}

/// The rest length of the chain from `first` down to `last`, given each
/// joint's position; `None` if `last` is not under `first`.
fn chain_length(parents: &dyn Fn(usize) -> Option<usize>, at: &dyn Fn(usize) -> DVec3, first: usize, last: usize) -> Option<f64> {
    let mut length = 0.0;
    let mut k = last;
    while k != first {
        let p = parents(k)?;
        length += at(k).distance(at(p));
        k = p;
    }
    Some(length)
}

impl Retarget {
    /// The map in `text` (from `path`) resolved for `motion` on `rig`, the
    /// rig standing where it is at rest at the clip's `start_frame`; an
    /// unknown joint, an aim or chain not below its joint, or a rig joint
    /// mapped twice is an error naming the field.
    pub fn parse(path: &Path, text: &str, motion: &Motion, rig: &Rig, start_frame: f64) -> Result<Self, BodyError> {
        let file: MapFile = toml::from_str(text).map_err(|e| err(path, "(file)", e.to_string()))?;
        let source_joint = |name: &str, field: String| {
            motion.joints.iter().position(|j| j.name == name).ok_or_else(|| err(path, field, format!("expected a joint of the clip, got `{name}`")))
        };
        let rig_joint = |name: &str, field: String| rig.joint_index(name).ok_or_else(|| err(path, field, format!("expected a joint of the rig, got `{name}`")));
        let source_parent = |k: usize| motion.joints[k].parent;
        let rig_parent = |k: usize| rig.joints[k].parent;
        let source_rest = rest_positions(motion);

        let mut aligned: Vec<Option<(usize, Option<DQuat>, DQuat)>> = vec![None; rig.joints.len()];
        for (i, entry) in file.joint.iter().enumerate() {
            let s = source_joint(&entry.source, format!("joint[{i}].source"))?;
            let r = rig_joint(&entry.rig, format!("joint[{i}].rig"))?;
            if aligned[r].is_some() {
                return Err(err(path, format!("joint[{i}].rig"), format!("rig joint `{}` is mapped twice", entry.rig)));
            }
            let alignment = match &entry.aim {
                None => None,
                Some([sa, ra]) => {
                    let field = format!("joint[{i}].aim");
                    let (sa, ra) = (source_joint(sa, field.clone())?, rig_joint(ra, field.clone())?);
                    if sa == s || ra == r || !descends(&source_parent, sa, s) || !descends(&rig_parent, ra, r) {
                        return Err(err(path, field, "expected a joint below each of the two the entry maps"));
                    }
                    let rig_bone = rig.joints[ra].head - rig.joints[r].head;
                    let source_bone = source_rest[sa] - source_rest[s];
                    Some(DQuat::from_rotation_arc(rig_bone.normalize(), source_bone.normalize()))
                }
            };
            let adjust = match entry.adjust {
                None => DQuat::IDENTITY,
                Some(deg) if deg.iter().all(|a| a.is_finite()) => super::skin::rotation_xyz_degrees(deg),
                Some(deg) => return Err(err(path, format!("joint[{i}].adjust"), format!("expected finite angles in degrees, got {deg:?}"))),
            };
            aligned[r] = Some((s, alignment, adjust));
        }
        // A joint without an aim keeps its nearest mapped ancestor's alignment.
        let mut follows: Vec<Option<(usize, DQuat)>> = Vec::with_capacity(rig.joints.len());
        let mut inherited: Vec<DQuat> = Vec::with_capacity(rig.joints.len());
        for (r, joint) in rig.joints.iter().enumerate() {
            let from_parent = joint.parent.map_or(DQuat::IDENTITY, |p| inherited[p]);
            let here = aligned[r].map(|(s, aim, adjust)| (s, adjust * aim.unwrap_or(from_parent)));
            inherited.push(here.map_or(from_parent, |(_, a)| a));
            follows.push(here);
        }

        let [s0, s1] = &file.scale.source;
        let [r0, r1] = &file.scale.rig;
        let (s0, s1) = (source_joint(s0, "scale.source".into())?, source_joint(s1, "scale.source".into())?);
        let (r0, r1) = (rig_joint(r0, "scale.rig".into())?, rig_joint(r1, "scale.rig".into())?);
        let source_length = chain_length(&source_parent, &|k| source_rest[k], s0, s1);
        let rig_length = chain_length(&rig_parent, &|k| rig.joints[k].head, r0, r1);
        let (Some(source_length), Some(rig_length)) = (source_length, rig_length) else {
            return Err(err(path, "scale", "expected each chain's last joint below its first"));
        };
        if !(source_length > 0.0 && rig_length > 0.0) {
            return Err(err(path, "scale", "expected chains of non-zero rest length"));
        }
        let scale = rig_length / source_length;
        let root = rig.joints.iter().position(|j| j.parent.is_none()).unwrap_or(0);
        let first = motion.sample_frame(start_frame.min((motion.frames.len() - 1) as f64), false)[0].position.unwrap_or(motion.joints[0].offset);
        let origin = DVec3::new(first.x, rig.joints[root].head.y / scale, first.z);
        Ok(Self { follows, scale, origin })
    }

    /// The rig's local rotation of every joint and its root's displacement
    /// (file units, from where it stands at rest) for the clip's `samples`.
    pub fn rig_pose(&self, motion: &Motion, rig: &Rig, samples: &[JointSample]) -> (Vec<DQuat>, DVec3) {
        let mut source_world: Vec<DQuat> = Vec::with_capacity(samples.len());
        for (k, j) in motion.joints.iter().enumerate() {
            let parent = j.parent.map_or(DQuat::IDENTITY, |p| source_world[p]);
            source_world.push(parent * samples[k].rotation);
        }
        let mut world: Vec<DQuat> = Vec::with_capacity(rig.joints.len());
        let mut local = Vec::with_capacity(rig.joints.len());
        for (r, joint) in rig.joints.iter().enumerate() {
            let parent = joint.parent.map_or(DQuat::IDENTITY, |p| world[p]);
            let w = self.follows[r].map_or(parent, |(s, a)| source_world[s] * a);
            local.push((parent.inverse() * w).normalize());
            world.push(w);
        }
        let root = samples[0].position.unwrap_or(motion.joints[0].offset);
        (local, root - self.origin)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::motion;
    use crate::body::skin::Joint;

    /// A two-bone arm along +x at rest (a T-pose) for a rig whose arm hangs
    /// down at rest (an A-pose), its bones twice as long.
    const T_POSE_ARM: &str = "HIERARCHY
ROOT hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT arm
  {
    OFFSET 0 1 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT hand
    {
      OFFSET 1 0 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      End Site
      {
        OFFSET 0.5 0 0
      }
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.5
0 1 0 0 0 0 0 0 0 0 0 0
3 1 4 0 0 0 -90 0 0 0 0 0
";

    fn a_pose_rig() -> Rig {
        let joint = |name: &str, parent: Option<usize>, head: [f64; 3]| Joint { name: name.into(), parent, head: DVec3::from(head) };
        Rig {
            joints: vec![
                joint("root", None, [0.0, 2.0, 0.0]),
                joint("upperarm", Some(0), [0.0, 4.0, 0.0]),
                joint("wrist", Some(1), [0.0, 2.0, 0.0]),
                joint("finger", Some(2), [0.0, 1.0, 0.0]),
            ],
            influences: Vec::new(),
        }
    }

    const MAP: &str = r#"
[scale]
source = ["arm", "hand"]
rig = ["upperarm", "wrist"]
[[joint]]
source = "hips"
rig = "root"
[[joint]]
source = "arm"
rig = "upperarm"
aim = ["hand", "wrist"]
"#;

    #[test]
    fn a_t_pose_clip_drives_an_a_pose_rig_s_bones_where_the_clip_s_point() {
        let clip = motion::parse(T_POSE_ARM).unwrap();
        let rig = a_pose_rig();
        let map = Retarget::parse(Path::new("map.toml"), MAP, &clip, &rig, 0.0).unwrap();
        assert!((map.scale - 2.0).abs() < 1e-12, "rig arm 2 against the clip's 1: {}", map.scale);
        let bone = |frame: usize| {
            let (local, _) = map.rig_pose(&clip, &rig, &clip.frame(frame));
            let t = rig.joint_transforms(&local, DVec3::ZERO);
            (t[2].transform_point3(rig.joints[2].head) - t[1].transform_point3(rig.joints[1].head)).normalize()
        };
        // At the clip's rest the rig's arm points along the clip's (+x), not down.
        assert!(bone(0).distance(DVec3::X) < 1e-12, "{:?}", bone(0));
        // The clip lowers its arm by 90 degrees about z: the rig's points down.
        assert!(bone(1).distance(-DVec3::Y) < 1e-12, "{:?}", bone(1));
        // The hand keeps its rest relation to the arm (the arm's alignment): the finger follows it down.
        let (local, _) = map.rig_pose(&clip, &rig, &clip.frame(1));
        let t = rig.joint_transforms(&local, DVec3::ZERO);
        let finger = (t[3].transform_point3(rig.joints[3].head) - t[2].transform_point3(rig.joints[2].head)).normalize();
        assert!(finger.distance(bone(1)) < 1e-9, "{finger:?}");
    }

    #[test]
    fn the_root_moves_by_the_clip_s_travel_times_the_leg_ratio_from_where_the_rig_stands() {
        let clip = motion::parse(T_POSE_ARM).unwrap();
        let rig = a_pose_rig();
        let map = Retarget::parse(Path::new("map.toml"), MAP, &clip, &rig, 0.0).unwrap();
        let (_, d0) = map.rig_pose(&clip, &rig, &clip.frame(0));
        let (_, d1) = map.rig_pose(&clip, &rig, &clip.frame(1));
        // Frame 0 stands the rig where it is (its root at height 2 = 1 unit x 2).
        assert!((d0 * map.scale).length() < 1e-12, "{d0:?}");
        // Frame 1 walked (3, 0, 4) units: 10 m at 2 m per unit.
        assert!(((d1 - d0) * map.scale).distance(DVec3::new(6.0, 0.0, 8.0)) < 1e-12, "{d1:?}");
    }

    #[test]
    fn bad_maps_name_the_entry_and_what_was_expected() {
        let clip = motion::parse(T_POSE_ARM).unwrap();
        let rig = a_pose_rig();
        for (text, field, says) in [
            (MAP.replace("source = \"arm\"\nrig", "source = \"elbow\"\nrig"), "joint[1].source", "joint of the clip"),
            (MAP.replace("rig = \"upperarm\"\naim", "rig = \"shin\"\naim"), "joint[1].rig", "joint of the rig"),
            (MAP.replace("aim = [\"hand\", \"wrist\"]", "aim = [\"hand\", \"root\"]"), "joint[1].aim", "below"),
            (MAP.replace("rig = \"upperarm\"\naim = [\"hand\", \"wrist\"]", "rig = \"root\""), "joint[1].rig", "mapped twice"),
            (MAP.replace("rig = [\"upperarm\", \"wrist\"]", "rig = [\"wrist\", \"upperarm\"]"), "scale", "below its first"),
        ] {
            match Retarget::parse(Path::new("map.toml"), &text, &clip, &rig, 0.0) {
                Err(BodyError::Asset { field: f, message, .. }) => {
                    assert_eq!(f, field, "{message}");
                    assert!(message.contains(says), "{field}: {message}");
                }
                other => panic!("{field}: expected an error, got {:?}", other.map(|r| r.scale)),
            }
        }
    }
}
