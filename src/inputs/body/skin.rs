//! Linear-blend skinning in f64: the reference the GPU skinning kernels
//! (shaders/gpu/skin.wgsl, kernels/skin.cu) are checked against.
//!
//! Convention (that of BVH files): each joint's rest frame is aligned with
//! the world axes at its head; a joint's local rotation turns everything
//! below it about its head, in its parent's rotated frame. A joint's rigid
//! transform is `T_j = T_parent · (head_j + R_j · (x − head_j))` and a
//! vertex moves to `Σ_k w_k T_{j_k}(x)` (weights summing to 1).

use glam::{DAffine3, DMat3, DQuat, DVec3};

/// Influences kept per vertex: the rig file's largest, padded with weight 0.
pub const MAX_INFLUENCES: usize = 8;

#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    pub name: String,
    /// Index of the parent joint; parents come before their children.
    pub parent: Option<usize>,
    /// Head (pivot) at rest, m.
    pub head: DVec3,
}

/// One vertex's influences: (joint index, weight), weights summing to 1.
pub type Influences = [(u32, f64); MAX_INFLUENCES];

#[derive(Debug, Clone, Default)]
pub struct Rig {
    pub joints: Vec<Joint>,
    /// Per mesh vertex.
    pub influences: Vec<Influences>,
}

impl Rig {
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// Each joint's rigid transform for the local rotations `local` (one per
    /// joint) and a displacement of the root (m).
    pub fn joint_transforms(&self, local: &[DQuat], root_displacement: DVec3) -> Vec<DAffine3> {
        let mut out: Vec<DAffine3> = Vec::with_capacity(self.joints.len());
        for (j, joint) in self.joints.iter().enumerate() {
            let own = DAffine3::from_translation(joint.head) * DAffine3::from_quat(local[j]) * DAffine3::from_translation(-joint.head);
            let t = match joint.parent {
                Some(p) => out[p] * own,
                None => DAffine3::from_translation(root_displacement) * own,
            };
            out.push(t);
        }
        out
    }

    /// The skinned positions of `rest` (one per vertex of the rig's mesh).
    pub fn skin(&self, rest: &[DVec3], transforms: &[DAffine3]) -> Vec<DVec3> {
        rest.iter().zip(&self.influences).map(|(&x, inf)| skin_vertex(x, inf, transforms)).collect()
    }

    /// The skinned normals of `rest_normals`: each turned by its vertex's
    /// blended matrix and normalised (as the GPU kernels do, so their maps
    /// and the reference's agree).
    pub fn skin_normals(&self, rest_normals: &[DVec3], transforms: &[DAffine3]) -> Vec<DVec3> {
        rest_normals.iter().zip(&self.influences).map(|(&n, inf)| (blended_matrix(inf, transforms) * n).normalize_or_zero()).collect()
    }

    /// The skinned positions and normals of a mesh at once: each vertex's
    /// blended matrix made once for both, vertices in parallel (a walking
    /// human's judge skins 13,380 vertices every step). The same arithmetic
    /// as `skin` and `skin_normals`, so the same bits.
    pub fn skin_with_normals(&self, rest: &[DVec3], rest_normals: &[DVec3], transforms: &[DAffine3]) -> (Vec<DVec3>, Vec<DVec3>) {
        use rayon::prelude::*;
        rest.par_iter()
            .zip(rest_normals.par_iter())
            .zip(self.influences.par_iter())
            .with_min_len(1024)
            .map(|((&x, &n), inf)| {
                let m = blended_matrix(inf, transforms);
                (m * x + blended_translation(inf, transforms), (m * n).normalize_or_zero())
            })
            .unzip()
    }

    /// The influences as the GPU kernels read them: per vertex 8 joint
    /// indices, then 8 weights (f32 bits), 16 words.
    pub fn gpu_influences(&self) -> Vec<u32> {
        self.influences.iter().flat_map(|inf| inf.iter().map(|&(j, _)| j).chain(inf.iter().map(|&(_, w)| (w as f32).to_bits())).collect::<Vec<_>>()).collect()
    }

    /// The rig scaled about the origin (a body of another height).
    pub fn scaled(mut self, s: f64) -> Self {
        for j in &mut self.joints {
            j.head *= s;
        }
        self
    }
}

/// One vertex's blend: the weighted sum of its joints' transforms applied to it.
pub fn skin_vertex(x: DVec3, influences: &Influences, transforms: &[DAffine3]) -> DVec3 {
    blended_matrix(influences, transforms) * x + blended_translation(influences, transforms)
}

/// The weighted sum of a vertex's joints' translations.
fn blended_translation(influences: &Influences, transforms: &[DAffine3]) -> DVec3 {
    let mut t = DVec3::ZERO;
    for &(j, w) in influences {
        if w != 0.0 {
            t += DVec3::from(transforms[j as usize].translation) * w;
        }
    }
    t
}

/// The weighted sum of a vertex's joints' linear parts.
fn blended_matrix(influences: &Influences, transforms: &[DAffine3]) -> DMat3 {
    let mut m = DMat3::ZERO;
    for &(j, w) in influences {
        if w != 0.0 {
            m += DMat3::from(transforms[j as usize].matrix3) * w;
        }
    }
    m
}

/// Joint transforms as the GPU kernels read them: per joint the three rows
/// of its 3x4 matrix, f32.
pub fn gpu_joint_matrices(transforms: &[DAffine3]) -> Vec<f32> {
    transforms
        .iter()
        .flat_map(|a| {
            let (m, t) = (a.matrix3, a.translation);
            [m.x_axis.x, m.y_axis.x, m.z_axis.x, t.x, m.x_axis.y, m.y_axis.y, m.z_axis.y, t.y, m.x_axis.z, m.y_axis.z, m.z_axis.z, t.z].map(|v| v as f32)
        })
        .collect()
}

/// Rotation from `[x, y, z]` degrees, the one convention of every angle
/// triple in a scene: about x first, then y, then z, each about the fixed
/// axes of the parent's frame (the world's for a rigid body), so
/// R = Rz·Ry·Rx (a BVH frame with channels `Zrotation Yrotation Xrotation`).
/// Worked example (docs/guide/scenes.md): [90, 0, 90] takes (x, y, z) to (z, x, y).
pub fn rotation_xyz_degrees(a: [f64; 3]) -> DQuat {
    DQuat::from_rotation_z(a[2].to_radians()) * DQuat::from_rotation_y(a[1].to_radians()) * DQuat::from_rotation_x(a[0].to_radians())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two_bone() -> Rig {
        // A shoulder at the origin and an elbow 1 m along +x.
        Rig {
            joints: vec![Joint { name: "upper".into(), parent: None, head: DVec3::ZERO }, Joint { name: "fore".into(), parent: Some(0), head: DVec3::X }],
            influences: vec![inf(&[(0, 1.0)]), inf(&[(1, 1.0)]), inf(&[(0, 0.5), (1, 0.5)])],
        }
    }

    fn inf(pairs: &[(u32, f64)]) -> Influences {
        let mut a = [(0, 0.0); MAX_INFLUENCES];
        a[..pairs.len()].copy_from_slice(pairs);
        a
    }

    /// The judge's fused, parallel skinning gives the bits of the plain one.
    #[test]
    fn skinning_positions_and_normals_at_once_gives_the_same_bits() {
        let rig = two_bone();
        let rest = [DVec3::new(0.5, 0.1, 0.0), DVec3::new(2.0, 0.0, 0.3), DVec3::new(1.0, -0.2, 0.1)];
        let normals = [DVec3::Y, DVec3::Z, DVec3::new(0.6, 0.8, 0.0)];
        let t = rig.joint_transforms(&[rotation_xyz_degrees([10.0, 20.0, 30.0]), rotation_xyz_degrees([0.0, 0.0, 75.0])], DVec3::new(0.1, 0.0, 0.0));
        let (p, n) = rig.skin_with_normals(&rest, &normals, &t);
        assert_eq!(p, rig.skin(&rest, &t));
        assert_eq!(n, rig.skin_normals(&normals, &t));
    }

    #[test]
    fn rest_pose_skins_every_vertex_to_itself() {
        let rig = two_bone();
        let rest = [DVec3::new(0.5, 0.1, 0.0), DVec3::new(2.0, 0.0, 0.3), DVec3::new(1.0, -0.2, 0.1)];
        let t = rig.joint_transforms(&[DQuat::IDENTITY; 2], DVec3::ZERO);
        for (a, b) in rig.skin(&rest, &t).iter().zip(&rest) {
            assert!((*a - *b).length() < 1e-15, "{a} != {b}");
        }
    }

    #[test]
    fn two_bone_chain_matches_the_hand_computed_positions() {
        // Shoulder turned 90° about z (x -> y), elbow a further 90° about z in
        // the shoulder's frame; a displacement of the root by (0, 0, 1).
        let rig = two_bone();
        let q = DQuat::from_rotation_z(std::f64::consts::FRAC_PI_2);
        let t = rig.joint_transforms(&[q, q], DVec3::Z);
        let rest = [DVec3::new(0.5, 0.0, 0.0), DVec3::new(2.0, 0.0, 0.0), DVec3::new(1.0, 0.0, 0.0)];
        let out = rig.skin(&rest, &t);
        // Upper-arm vertex: (0.5,0,0) -> (0,0.5,0) + z.
        assert!((out[0] - DVec3::new(0.0, 0.5, 1.0)).length() < 1e-12, "{}", out[0]);
        // Elbow moves to (0,1,0); the forearm (pointing +x at rest) now
        // points -x: (2,0,0) -> (0,1,0) + (-1,0,0), then + z.
        assert!((out[1] - DVec3::new(-1.0, 1.0, 1.0)).length() < 1e-12, "{}", out[1]);
        // Half and half on the elbow itself: both transforms take it to (0,1,1).
        assert!((out[2] - DVec3::new(0.0, 1.0, 1.0)).length() < 1e-12, "{}", out[2]);
    }

    #[test]
    fn blended_vertex_is_the_weighted_mean_of_its_joints_images() {
        let rig = two_bone();
        let t = rig.joint_transforms(&[DQuat::IDENTITY, DQuat::from_rotation_y(0.7)], DVec3::ZERO);
        let x = DVec3::new(1.5, 0.2, -0.1);
        let blended = skin_vertex(x, &inf(&[(0, 0.25), (1, 0.75)]), &t);
        let expected = t[0].transform_point3(x) * 0.25 + t[1].transform_point3(x) * 0.75;
        assert!((blended - expected).length() < 1e-14);
    }

    #[test]
    fn xyz_degrees_rotates_about_x_first() {
        // [90, 0, 90]: +y goes to +z about x, then stays (z axis) -> +z.
        let q = rotation_xyz_degrees([90.0, 0.0, 90.0]);
        assert!((q * DVec3::Y - DVec3::Z).length() < 1e-12);
        // +x: unmoved by x, then to +y by z.
        assert!((q * DVec3::X - DVec3::Y).length() < 1e-12);
    }
}
