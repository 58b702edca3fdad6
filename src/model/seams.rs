//! Seams as the step sees them: pairs of vertices pulled together, welded
//! into one point once closed (with every pair they share a vertex with: a
//! junction where seams meet), and the vertices of a longer side that have
//! no partner, held to the segment between their neighbours' partners.

use glam::DVec3;

/// Two vertices a seam pulls together, then holds together.
#[derive(Debug, Clone, Copy)]
pub struct SeamPair {
    pub a: u32,
    pub b: u32,
    /// N/m.
    pub stiffness: f64,
    /// m.
    pub tolerance: f64,
    /// Index of the scene's seam this pair belongs to.
    pub seam: u32,
}

/// Seam vertices that become one simulated point once closed: the two of a
/// pair, or every vertex of the pairs that share a vertex (where seams meet).
/// Open, each member is pulled towards every other; it closes once every two
/// members are closer than `tolerance`, and from then on every member holds
/// the members' mass-weighted mean position and velocity.
#[derive(Debug, Clone)]
pub struct WeldGroup {
    /// Vertex indices, ascending. The first is the group's root: every
    /// technique sums over the members from it, in this order, so all
    /// members compute the same mean to the bit.
    pub members: Vec<u32>,
    /// Its pairs (indices into `Model::seams`).
    pub pairs: Vec<u32>,
    /// N/m, each member towards each other member while open (the least of its pairs').
    pub stiffness: f64,
    /// m (the least of its pairs').
    pub tolerance: f64,
}

/// A vertex of a seam's longer side that has no partner on the shorter: its
/// target is the point `t` of the way from `a` to `b` (the partners of its
/// neighbours along the side). Open, it is pulled to the target; closed
/// (within `tolerance`), it is held there. Its pull is one-way: the shorter
/// side's vertices are held by their own pairs.
#[derive(Debug, Clone, Copy)]
pub struct SeamSlide {
    pub vertex: u32,
    pub a: u32,
    pub b: u32,
    /// Where between `a` (0) and `b` (1).
    pub t: f64,
    /// N/m.
    pub stiffness: f64,
    /// m.
    pub tolerance: f64,
    /// Index of the scene's seam it belongs to.
    pub seam: u32,
}

impl SeamSlide {
    /// The point of `v` (positions or velocities) it is held to.
    pub fn target(&self, v: &[DVec3]) -> DVec3 {
        v[self.a as usize].lerp(v[self.b as usize], self.t)
    }
}

/// Every seam constraint of a model.
#[derive(Debug, Clone, Default)]
pub struct Seams {
    pub pairs: Vec<SeamPair>,
    pub slides: Vec<SeamSlide>,
    pub groups: Vec<WeldGroup>,
    /// Per vertex, its weld group (`u32::MAX`: none).
    pub group_of: Vec<u32>,
}

/// A seam's default pull per unit of its pair's mass, N/m per kg (1/s²):
/// k = this x (m_a + m_b), so an open pair closes at the same rate
/// (ω = sqrt(2 x this) ≈ 550 rad/s for two equal masses) on any mesh, and
/// stays inside the explicit integrators' bound for dt up to about 3.6 ms.
pub const SEAM_STIFFNESS_PER_KG: f64 = 1.5e5;

/// One seam's two sides in order along it (already reversed where asked),
/// at rest positions, with the seam's constants.
pub struct SewnSides<'a> {
    pub a: &'a [u32],
    pub b: &'a [u32],
    /// N/m; `None`: per unit of each pair's mass (`SEAM_STIFFNESS_PER_KG`).
    pub stiffness: Option<f64>,
    pub tolerance: f64,
    /// Where three or more vertices weld (see `[[seam]] junction_tolerance`), m.
    pub junction_tolerance: f64,
    pub seam: u32,
}

impl Seams {
    /// Pairs (sides matched by order where their counts agree, else
    /// monotonically by normalised arclength), the slides of the longer
    /// sides' unmatched vertices, and the weld groups (union-find over all
    /// pairs). A vertex sewn in two seams is in both pairs (one group);
    /// an unmatched vertex that another seam pairs is welded there, not slid,
    /// and one unmatched in two seams slides in the first only.
    /// `mass`: each vertex's, kg (a seam without a stiffness takes it per unit of its pair's).
    pub fn build(sides: &[SewnSides], x: &[DVec3], mass: &[f64]) -> Seams {
        let per_mass = |given: Option<f64>, m: f64| given.unwrap_or(SEAM_STIFFNESS_PER_KG * m);
        let mut pairs: Vec<SeamPair> = Vec::new();
        let mut unmatched = Vec::new();
        let mut seen = std::collections::HashSet::new();
        for s in sides {
            let (a, b, slides) = match_sides(s.a, s.b, x);
            for (&va, &vb) in a.iter().zip(&b) {
                if va != vb && seen.insert((va.min(vb), va.max(vb))) {
                    let stiffness = per_mass(s.stiffness, mass[va as usize] + mass[vb as usize]);
                    pairs.push(SeamPair { a: va, b: vb, stiffness, tolerance: s.tolerance, seam: s.seam });
                }
            }
            unmatched.extend(slides.into_iter().map(|(vertex, a, b, t)| SeamSlide {
                vertex,
                a,
                b,
                t,
                // The slide's own mass and the point it is held to's.
                stiffness: per_mass(s.stiffness, mass[vertex as usize] + (1.0 - t) * mass[a as usize] + t * mass[b as usize]),
                tolerance: s.tolerance,
                seam: s.seam,
            }));
        }
        let (mut groups, group_of) = weld_groups(&pairs, x.len());
        for g in groups.iter_mut().filter(|g| g.members.len() >= 3) {
            let junction = |p: &u32| sides.iter().find(|s| s.seam == pairs[*p as usize].seam).map_or(f64::INFINITY, |s| s.junction_tolerance);
            g.tolerance = g.pairs.iter().map(junction).fold(f64::INFINITY, f64::min);
        }
        // A vertex slides in one seam at most: the GPU layouts hold one
        // slide a vertex, and a second (a side sewn in two seams) would only
        // overwrite the first's target.
        let mut slid = std::collections::HashSet::new();
        let slides = unmatched.into_iter().filter(|s| group_of[s.vertex as usize] == u32::MAX && slid.insert(s.vertex)).collect();
        Seams { pairs, slides, groups, group_of }
    }
}

/// Normalised arclength of each vertex along a side, at positions `x`.
fn arclength_fractions(side: &[u32], x: &[DVec3]) -> Vec<f64> {
    let mut s = vec![0.0; side.len()];
    for k in 1..side.len() {
        s[k] = s[k - 1] + (x[side[k] as usize] - x[side[k - 1] as usize]).length();
    }
    let total = s.last().copied().unwrap_or(0.0);
    s.iter().map(|v| if total > 0.0 { v / total } else { 0.0 }).collect()
}

/// The two sides as equal-length lists of partners, and the slides of the
/// longer side's unmatched vertices: (vertex, segment start, end, t).
#[allow(clippy::type_complexity)]
fn match_sides(a: &[u32], b: &[u32], x: &[DVec3]) -> (Vec<u32>, Vec<u32>, Vec<(u32, u32, u32, f64)>) {
    if a.len() == b.len() {
        return (a.to_vec(), b.to_vec(), Vec::new());
    }
    let swap = a.len() > b.len();
    let (few, many) = if swap { (b, a) } else { (a, b) };
    let (uf, um) = (arclength_fractions(few, x), arclength_fractions(many, x));
    let chosen = monotone_matches(&uf, &um);
    let picked: Vec<u32> = chosen.iter().map(|&k| many[k]).collect();
    let mut slides = Vec::new();
    for w in 0..chosen.len().saturating_sub(1) {
        let (k0, k1) = (chosen[w], chosen[w + 1]);
        for k in k0 + 1..k1 {
            let t = (um[k] - um[k0]) / (um[k1] - um[k0]).max(f64::MIN_POSITIVE);
            slides.push((many[k], few[w], few[w + 1], t.clamp(0.0, 1.0)));
        }
    }
    if swap {
        (picked, few.to_vec(), slides)
    } else {
        (few.to_vec(), picked, slides)
    }
}

/// For each of `few` (ascending fractions), the index of its partner in
/// `many` (`many.len() >= few.len()`): strictly increasing, so no two pairs
/// cross, and of least total |Δ fraction| among all such (dynamic
/// programming over (few, many) prefixes).
pub fn monotone_matches(few: &[f64], many: &[f64]) -> Vec<usize> {
    let (nf, nm) = (few.len(), many.len());
    assert!(nf <= nm, "the side with fewer vertices comes first");
    if nf == 0 {
        return Vec::new();
    }
    // cost[i][k]: least cost of matching few[..=i] with few[i] at many[k];
    // `from` the k of few[i - 1] it came from.
    let mut cost = vec![vec![f64::INFINITY; nm]; nf];
    let mut from = vec![vec![0usize; nm]; nf];
    for k in 0..=nm - nf {
        cost[0][k] = (few[0] - many[k]).abs();
    }
    for i in 1..nf {
        let (mut best, mut best_k) = (f64::INFINITY, 0);
        for k in i..=nm - nf + i {
            if cost[i - 1][k - 1] < best {
                (best, best_k) = (cost[i - 1][k - 1], k - 1);
            }
            cost[i][k] = best + (few[i] - many[k]).abs();
            from[i][k] = best_k;
        }
    }
    let mut k = (nf - 1..nm).min_by(|&p, &q| cost[nf - 1][p].total_cmp(&cost[nf - 1][q])).unwrap();
    let mut out = vec![0; nf];
    for i in (0..nf).rev() {
        out[i] = k;
        k = from[i][k];
    }
    out
}

/// Connected components of the pair graph, each with its members ascending.
fn weld_groups(pairs: &[SeamPair], vertices: usize) -> (Vec<WeldGroup>, Vec<u32>) {
    let mut parent: Vec<u32> = (0..vertices as u32).collect();
    fn find(parent: &mut [u32], mut v: u32) -> u32 {
        while parent[v as usize] != v {
            parent[v as usize] = parent[parent[v as usize] as usize];
            v = parent[v as usize];
        }
        v
    }
    for p in pairs {
        let (ra, rb) = (find(&mut parent, p.a), find(&mut parent, p.b));
        parent[ra.max(rb) as usize] = ra.min(rb);
    }
    let mut group_of = vec![u32::MAX; vertices];
    let mut groups: Vec<WeldGroup> = Vec::new();
    let mut root_group = std::collections::HashMap::new();
    for (pi, p) in pairs.iter().enumerate() {
        let root = find(&mut parent, p.a);
        let g = *root_group.entry(root).or_insert_with(|| {
            groups.push(WeldGroup { members: Vec::new(), pairs: Vec::new(), stiffness: f64::INFINITY, tolerance: f64::INFINITY });
            groups.len() - 1
        });
        let group = &mut groups[g];
        group.pairs.push(pi as u32);
        group.stiffness = group.stiffness.min(p.stiffness);
        group.tolerance = group.tolerance.min(p.tolerance);
        for v in [p.a, p.b] {
            if group_of[v as usize] == u32::MAX {
                group_of[v as usize] = g as u32;
                group.members.push(v);
            }
        }
    }
    for g in &mut groups {
        g.members.sort_unstable();
    }
    (groups, group_of)
}

impl WeldGroup {
    /// Whether every two members are closer than the tolerance.
    pub fn within_tolerance(&self, x: &[DVec3]) -> bool {
        let m = &self.members;
        (0..m.len()).all(|i| (i + 1..m.len()).all(|j| (x[m[i] as usize] - x[m[j] as usize]).length() < self.tolerance))
    }

    /// The members' common value of `v`: the first pinned member's (a pin
    /// never moves), else the mass-weighted mean (momentum kept), summed
    /// from the root in member order (kernels/cloth/cloth.cuh's `weld_mean`).
    pub fn mean(&self, v: &[DVec3], mass: &[f64], inv_mass: &[f64]) -> DVec3 {
        if let Some(&pin) = self.members.iter().find(|&&i| inv_mass[i as usize] == 0.0) {
            return v[pin as usize];
        }
        let (mut sum, mut total) = (DVec3::ZERO, 0.0);
        for &i in &self.members {
            sum += v[i as usize] * mass[i as usize];
            total += mass[i as usize];
        }
        sum / total
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unequal_sides_pair_without_crossing() {
        // Greedy nearest matching paired .45 with .5, then .55 with .3: crossed.
        let few = [0.0, 0.45, 0.55, 1.0];
        let many = [0.0, 0.3, 0.5, 0.9, 1.0];
        let m = monotone_matches(&few, &many);
        assert!(m.windows(2).all(|w| w[1] > w[0]), "pairs cross: {m:?}");
        assert_eq!(m, vec![0, 1, 2, 4]);
    }

    #[test]
    fn matches_are_least_cost_and_keep_the_ends() {
        let few: Vec<f64> = (0..11).map(|k| k as f64 / 10.0).collect();
        let many: Vec<f64> = (0..13).map(|k| k as f64 / 12.0).collect();
        let m = monotone_matches(&few, &many);
        assert_eq!((m[0], m[10]), (0, 12));
        assert!(m.windows(2).all(|w| w[1] > w[0]));
        // Any other monotone choice costs at least as much: try every single-index move.
        let cost = |m: &[usize]| few.iter().zip(m).map(|(u, &k)| (u - many[k]).abs()).sum::<f64>();
        for i in 0..m.len() {
            for d in [-1i64, 1] {
                let mut alt = m.clone();
                let k = alt[i] as i64 + d;
                if k < 0 || k >= many.len() as i64 {
                    continue;
                }
                alt[i] = k as usize;
                if alt.windows(2).all(|w| w[1] > w[0]) {
                    assert!(cost(&alt) >= cost(&m) - 1e-12);
                }
            }
        }
    }

    #[test]
    fn pairs_sharing_a_vertex_weld_into_one_group() {
        let x: Vec<DVec3> = (0..6).map(|i| DVec3::new(i as f64, 0.0, 0.0)).collect();
        let p = |a, b| SeamPair { a, b, stiffness: 1.0, tolerance: 0.1, seam: 0 };
        let (groups, of) = weld_groups(&[p(0, 3), p(3, 5), p(1, 4)], x.len());
        assert_eq!(groups.len(), 2);
        assert_eq!(groups[0].members, vec![0, 3, 5]);
        assert_eq!(groups[1].members, vec![1, 4]);
        assert_eq!((of[0], of[5], of[2]), (0, 0, u32::MAX));
    }

    /// Regression (issue 46): a side sewn in two seams left its vertices
    /// unmatched in both sliding twice, which the GPU layouts could not hold
    /// (one slide a vertex, the last kept) while the reference applied both.
    #[test]
    fn a_vertex_unmatched_in_two_seams_slides_in_the_first_only() {
        let x: Vec<DVec3> = (0..9)
            .map(|k| DVec3::new(k as f64 / 8.0, 0.0, 0.0))
            .chain((0..5).map(|k| DVec3::new(k as f64 / 4.0, 1.0, 0.0)))
            .chain((0..4).map(|k| DVec3::new(k as f64 / 3.0, -1.0, 0.0)))
            .collect();
        let (a, b, c): (Vec<u32>, Vec<u32>, Vec<u32>) = ((0..9).collect(), (9..14).collect(), (14..18).collect());
        let sides = [
            SewnSides { a: &a, b: &b, stiffness: Some(1.0), tolerance: 0.01, junction_tolerance: 0.01, seam: 0 },
            SewnSides { a: &a, b: &c, stiffness: Some(1.0), tolerance: 0.01, junction_tolerance: 0.01, seam: 1 },
        ];
        let seams = Seams::build(&sides, &x, &[1.0; 18]);
        let mut count = std::collections::HashMap::new();
        seams.slides.iter().for_each(|s| *count.entry(s.vertex).or_insert(0) += 1);
        assert!(count.values().all(|&n| n == 1), "slides per vertex: {count:?}");
        // a1 and a7 are unmatched by both (b pairs a0, a2, .., a8; c a0, a3, a5, a8): they slide on b.
        for v in [1, 7] {
            let s = seams.slides.iter().find(|s| s.vertex == v).expect("a1 and a7 slide");
            assert_eq!(s.seam, 0, "vertex {v} slides in the first seam");
        }
    }

    /// Where two seams meet (a shoulder: front, back and sleeve), the weld
    /// group of three closes at the seams' junction tolerance; a plain pair
    /// keeps its seam's own tolerance.
    #[test]
    fn a_junction_of_three_closes_at_the_junction_tolerance_a_pair_at_its_own() {
        // Seam 0 sews a0-b0 and a1-b1; seam 1 sews a0-c0: a0, b0 and c0 meet.
        let x: Vec<DVec3> = (0..5).map(|i| DVec3::new(i as f64 * 0.001, 0.0, 0.0)).collect();
        let (a, b, c): (Vec<u32>, Vec<u32>, Vec<u32>) = (vec![0, 1], vec![2, 3], vec![4]);
        let (a0, c0) = (vec![0], c);
        let sides = [
            SewnSides { a: &a, b: &b, stiffness: Some(1.0), tolerance: 0.004, junction_tolerance: 0.006, seam: 0 },
            SewnSides { a: &a0, b: &c0, stiffness: Some(1.0), tolerance: 0.004, junction_tolerance: 0.006, seam: 1 },
        ];
        let seams = Seams::build(&sides, &x, &[1.0; 5]);
        let group = |v: u32| &seams.groups[seams.group_of[v as usize] as usize];
        assert_eq!(group(0).members, vec![0, 2, 4]);
        assert_eq!(group(0).tolerance, 0.006);
        assert_eq!(group(1).members, vec![1, 3]);
        assert_eq!(group(1).tolerance, 0.004);
        // 0 and 4 are 4 mm apart: the junction is within its tolerance, not a pair's.
        assert!(group(0).within_tolerance(&x));
    }
}
