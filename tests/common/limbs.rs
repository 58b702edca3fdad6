//! The skinned body's limbs, for checks that it does not pass through itself.

use clothbench::body::skin::Rig;
use glam::DVec3;

/// The body-mesh vertices whose strongest skinning joint's name starts with one of `prefixes`.
pub fn dominant(rig: &Rig, prefixes: &[&str]) -> Vec<usize> {
    (0..rig.influences.len())
        .filter(|&v| {
            let (j, _) = rig.influences[v].iter().copied().fold((0, -1.0), |a, b| if b.1 > a.1 { b } else { a });
            prefixes.iter().any(|p| rig.joints[j as usize].name.starts_with(p))
        })
        .collect()
}

/// The vertex sets a walk must keep apart: each leg, each forearm, the torso.
pub struct Limbs {
    pub left_leg: Vec<usize>,
    pub right_leg: Vec<usize>,
    pub left_forearm: Vec<usize>,
    pub right_forearm: Vec<usize>,
    pub torso: Vec<usize>,
}

impl Limbs {
    pub fn of(rig: &Rig) -> Self {
        let leg = |s: &str| {
            dominant(
                rig,
                &[&format!("upperleg01.{s}"), &format!("upperleg02.{s}"), &format!("lowerleg01.{s}"), &format!("lowerleg02.{s}"), &format!("foot.{s}")],
            )
        };
        let forearm = |s: &str| dominant(rig, &[&format!("lowerarm01.{s}"), &format!("lowerarm02.{s}"), &format!("wrist.{s}")]);
        Limbs {
            left_leg: leg("L"),
            right_leg: leg("R"),
            left_forearm: forearm("L"),
            right_forearm: forearm("R"),
            torso: dominant(rig, &["spine", "pelvis", "root"]),
        }
    }

    /// At positions `p` (m): how far apart the legs are, and the nearer forearm from the torso.
    pub fn clearances(&self, p: &[DVec3]) -> (f64, f64) {
        let legs = nearest(p, &self.left_leg, &self.right_leg);
        let arms = nearest(p, &self.left_forearm, &self.torso).min(nearest(p, &self.right_forearm, &self.torso));
        (legs, arms)
    }
}

/// The least distance from every third vertex of `a` to the vertices of `b`, m.
pub fn nearest(p: &[DVec3], a: &[usize], b: &[usize]) -> f64 {
    let mut d = f64::INFINITY;
    for &i in a.iter().step_by(3) {
        for &j in b {
            d = d.min((p[i] - p[j]).length_squared());
        }
    }
    d.sqrt()
}
