//! Building the cloth pieces of a model: grid pieces (Provot's springs on an
//! m×n grid) and pattern pieces (meshed outlines with springs on triangle
//! edges and across shared edges), and the seams that join them.

use super::seams::{Seams, SewnSides};
use super::{Piece, PieceShape, Spring, SpringKind};
use crate::body::BodyPose;
use crate::pattern::{self, mesher::default_steps, mesher::is_short_edge, Outline, Placement};
use crate::scene::{ClothPiece, Edge, LoadedScene, SeamSide};
use glam::DVec3;

/// What the pieces add to the model's arrays.
#[derive(Default)]
pub(super) struct Assembly {
    pub pieces: Vec<Piece>,
    pub x: Vec<DVec3>,
    pub mass: Vec<f64>,
    pub damping: Vec<f64>,
    pub pinned: Vec<bool>,
    pub flat: Vec<glam::DVec2>,
    pub springs: Vec<Spring>,
    pub triangles: Vec<[u32; 3]>,
    pub edges: Vec<[u32; 2]>,
    /// Held vertices and the unit axis each is held along (`held_edges`).
    pub holds: Vec<(u32, DVec3)>,
}

/// A pattern piece could not be built; `field` names the scene key.
#[derive(Debug, Clone, thiserror::Error)]
#[error("{file}: {field}: {message}")]
pub struct PieceError {
    pub file: String,
    pub field: String,
    pub message: String,
}

impl Assembly {
    /// The first edge of one piece that passes through a triangle of
    /// another: (its piece, the triangle's piece, the edge), or None when
    /// the pieces start apart.
    pub fn first_overlap(&self) -> Option<(usize, usize, [u32; 2])> {
        if self.pieces.len() < 2 {
            return None;
        }
        let piece_of = |v: u32| self.pieces.iter().position(|p| v >= p.first && v < p.first + p.count).unwrap_or(0);
        let bvh = crate::geometry::Bvh::build(&self.x, &self.triangles);
        let mut candidates = Vec::new();
        for e in &self.edges {
            let (p, q) = (self.x[e[0] as usize], self.x[e[1] as usize]);
            let mut b = crate::geometry::Aabb::EMPTY;
            b.grow(p);
            b.grow(q);
            bvh.overlapping(&b, &mut candidates);
            let mine = piece_of(e[0]);
            let hit = candidates.iter().map(|&t| self.triangles[t as usize]).find(|tri| {
                let [a, b, c] = tri.map(|i| self.x[i as usize]);
                piece_of(tri[0]) != mine && crate::geometry::segment_crosses_triangle(p, q, a, b, c)
            });
            if let Some(tri) = hit {
                return Some((mine, piece_of(tri[0]), *e));
            }
        }
        None
    }

    fn add_spring(&mut self, a: u32, b: u32, rest: f64, k: f64, kind: SpringKind, colour: u32) {
        self.springs.push(Spring { i: a, j: b, rest, k, kind, colour: colour as u8 });
    }

    pub fn add_grid(&mut self, cl: &ClothPiece) {
        let (m, n) = (cl.grid[0], cl.grid[1]);
        let first = self.x.len() as u32;
        let piece = Piece { name: cl.name.clone(), first, count: m * n, m, n, shape: PieceShape::Grid };
        let u = DVec3::from(cl.u_axis).normalize();
        // Orthogonalise v against u so the rest grid is square.
        let v = (DVec3::from(cl.v_axis) - u * u.dot(DVec3::from(cl.v_axis))).normalize();
        let o = DVec3::from(cl.origin);
        let mv = cl.mass / (m as f64 * n as f64);
        for j in 0..n {
            for i in 0..m {
                self.x.push(o + u * (i as f64 * cl.spacing) + v * (j as f64 * cl.spacing));
                self.flat.push(glam::DVec2::new(i as f64, j as f64) * cl.spacing);
                self.mass.push(mv);
                self.damping.push(cl.damping);
                self.pinned.push(false);
            }
        }
        for p in &cl.pins {
            self.pinned[piece.index(p[0], p[1]) as usize] = true;
        }
        let rest = |s: &Self, a: u32, b: u32| (s.x[b as usize] - s.x[a as usize]).length();
        for j in 0..n {
            for i in 0..m {
                let id = |a, b| piece.index(a, b);
                let add = |s: &mut Self, a: u32, b: u32, k: f64, kind: SpringKind, colour: u32| {
                    let r = rest(s, a, b);
                    s.add_spring(a, b, r, k, kind, colour);
                };
                if i + 1 < m {
                    add(self, id(i, j), id(i + 1, j), cl.stretch, SpringKind::Stretch, 1 + i % 2);
                    self.edges.push([id(i, j), id(i + 1, j)]);
                }
                if j + 1 < n {
                    add(self, id(i, j), id(i, j + 1), cl.stretch, SpringKind::Stretch, 3 + j % 2);
                    self.edges.push([id(i, j), id(i, j + 1)]);
                }
                if i + 1 < m && j + 1 < n {
                    add(self, id(i, j), id(i + 1, j + 1), cl.shear, SpringKind::Shear, 5 + i % 2);
                    add(self, id(i + 1, j), id(i, j + 1), cl.shear, SpringKind::Shear, 7 + i % 2);
                    self.triangles.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
                    self.triangles.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
                    self.edges.push([id(i, j), id(i + 1, j + 1)]);
                }
                if i + 2 < m {
                    add(self, id(i, j), id(i + 2, j), cl.bend, SpringKind::Bend, 0);
                }
                if j + 2 < n {
                    add(self, id(i, j), id(i, j + 2), cl.bend, SpringKind::Bend, 0);
                }
            }
        }
        self.pieces.push(piece);
    }

    /// A pattern piece: meshed with `steps` fixing seamed edges' boundary
    /// steps, placed, springs with rest lengths from the flat pattern.
    /// `body`: the body at t = 0, which a wrap's `clearance` fits the cylinder
    /// to. An error names the key at fault (`pattern`, `wrap.clearance`).
    pub fn add_pattern(&mut self, cl: &ClothPiece, outline: &Outline, steps: &[Option<usize>], body: Option<&BodyPose>) -> Result<(), (&'static str, String)> {
        let spec = cl.pattern.as_ref().expect("a pattern piece");
        let mesh = pattern::mesh(outline, spec.edge_length, steps, spec.boundary_rows()).map_err(|e| ("pattern", format!("piece `{}`: {e}", cl.name)))?;
        let mut place = placement(cl, outline);
        if let (Some(clearance), Some(body)) = (cl.wrap.as_ref().and_then(|w| w.clearance), body) {
            let fitted = pattern::fit_radius(&place, &mesh.points, clearance, |p| body.query(p).map(|q| q.distance))
                .ok_or_else(|| ("wrap.clearance", format!("no cylinder radius up to 3 m keeps piece `{}` {clearance} m clear of the body", cl.name)))?;
            if let pattern::Placement::Wrap { radius, .. } = &mut place {
                *radius = fitted;
            }
        }
        if let pattern::Placement::Wrap { radius, .. } = place {
            let (lo, hi) = crate::geometry::span(mesh.points.iter().map(|p| p.x));
            let arc = ((hi - lo) / radius).to_degrees();
            if arc > 360.0 {
                let key = if cl.wrap.as_ref().is_some_and(|w| w.clearance.is_some()) { "wrap.clearance" } else { "wrap.radius" };
                return Err((
                    key,
                    format!("piece `{}` is {:.3} m wide: wrapped at radius {radius:.3} m its arc is {arc:.0} deg, more than 360 (it would overlap itself); give a larger radius or a narrower piece", cl.name, hi - lo),
                ));
            }
        }
        let first = self.x.len() as u32;
        let g = |v: u32| first + v;
        self.x.extend(mesh.points.iter().map(|p| place.place(*p)));
        self.flat.extend_from_slice(&mesh.points);
        let masses = pattern::vertex_masses(&mesh.points, &mesh.triangles, spec.density, spec.edge_length, spec.mass_floor);
        // Damping per unit area: c = (N*s/m^3) x the area the vertex stands for (m / density).
        self.damping.extend(masses.iter().map(|m| spec.damping_per_area.map_or(cl.damping, |c| c * m / spec.density)));
        self.mass.extend(masses);
        self.pinned.extend(std::iter::repeat_n(false, mesh.points.len()));
        for &c in &spec.pins {
            self.pinned[g(mesh.edge_vertices[c][0]) as usize] = true;
        }
        for name in &spec.pinned_edges {
            for e in pattern::run_edges(mesh.edge_vertices.len(), spec.edges[name]) {
                mesh.edge_vertices[e].iter().for_each(|&v| self.pinned[g(v) as usize] = true);
            }
        }
        for h in &spec.held_edges {
            let axis = DVec3::from(h.axis).normalize();
            for &v in &mesh.edge_vertices[h.edge] {
                // A corner two held edges share is held once; a pin needs no hold.
                if !self.pinned[g(v) as usize] && !self.holds.iter().any(|(u, _)| *u == g(v)) {
                    self.holds.push((g(v), axis));
                }
            }
        }
        let (stretch, bend) = pattern::mesh_springs(&mesh.triangles);
        let bend_area = pattern::bend_areas(&mesh.points, &mesh.triangles, &bend);
        let colours = pattern::colour_springs(&stretch, mesh.points.len());
        let flat = |[a, b]: [u32; 2]| (mesh.points[b as usize] - mesh.points[a as usize]).length();
        let fitted = spec.stretch_modulus.map(|e| pattern::membrane::edge_stiffness(&mesh.points, &mesh.triangles, &stretch, e));
        for (k_index, (pair, c)) in stretch.iter().zip(&colours).enumerate() {
            let l = flat(*pair);
            // From the modulus: fitted per triangle (pattern::membrane), else the piece's per-spring key.
            let k = fitted.as_ref().map_or(cl.stretch, |f| f[k_index]);
            self.add_spring(g(pair[0]), g(pair[1]), l, k, SpringKind::Stretch, 1 + *c as u32);
            self.edges.push([g(pair[0]), g(pair[1])]);
        }
        for (pair, area) in bend.iter().zip(&bend_area) {
            let d = flat(*pair);
            let k = spec.bend_modulus.map_or(cl.bend, |b| b * area / d.powi(4));
            self.add_spring(g(pair[0]), g(pair[1]), d, k, SpringKind::Bend, 0);
        }
        let start = self.triangles.len();
        self.triangles.extend(mesh.triangles.iter().map(|t| t.map(g)));
        if let Some(body) = body {
            face_away_from(body, &self.x, &mut self.triangles[start..]);
        }
        let edge_vertices = mesh.edge_vertices.iter().map(|e| e.iter().map(|&v| g(v)).collect()).collect();
        self.pieces.push(Piece { name: cl.name.clone(), first, count: mesh.points.len() as u32, m: 0, n: 0, shape: PieceShape::Pattern { edge_vertices } });
        Ok(())
    }
}

/// Winds a pattern piece's triangles so that its normals face away from
/// the body (by the area-weighted vote of its triangles, at the body's pose
/// at t = 0). The ray method casts its second ray opposite the cloth normal:
/// a piece whose normals face the body (GarmentCode places back panels
/// unrotated, facing +z as the front ones do) would cast it away from the
/// body, so its resting vertices would find the body only while moving into
/// it, and jitter. Nothing else reads the winding.
fn face_away_from(body: &BodyPose, x: &[DVec3], triangles: &mut [[u32; 3]]) {
    let vote: f64 = triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|v| x[v as usize]);
            let centre = (a + b + c) / 3.0;
            let away = body.query(centre).map_or(DVec3::ZERO, |q| (centre - q.point).normalize_or_zero());
            (b - a).cross(c - a).dot(away)
        })
        .sum();
    if vote < 0.0 {
        triangles.iter_mut().for_each(|t| t.swap(1, 2));
    }
}

/// A seam side as outer edges of a pattern piece, or a grid edge.
#[derive(Debug, Clone)]
enum SideRun {
    Grid(Edge),
    Pattern { edges: Vec<usize> },
}

fn side_run(cl: &ClothPiece, side: &SeamSide, outline: Option<&Outline>) -> SideRun {
    match (cl.pattern.as_ref(), outline) {
        (Some(spec), Some(o)) => {
            let run = side.corners.unwrap_or_else(|| spec.edges[side.edge.as_deref().expect("validated")]);
            SideRun::Pattern { edges: pattern::run_edges(o.outer.corners.len(), run) }
        }
        _ => SideRun::Grid(Edge::parse(side.edge.as_deref().expect("validated")).expect("validated")),
    }
}

/// Boundary steps of every pattern piece's outer edges that seams fix: both
/// sides of a seam get the same number of steps (the larger of the two
/// sides' own at their edge lengths, or a grid side's), spread over a
/// side's edges by length. Indexed like the scene's cloth pieces.
pub(super) fn seam_steps(scene: &LoadedScene, outlines: &[Option<Outline>]) -> Result<Vec<Vec<Option<usize>>>, PieceError> {
    let sc = &scene.scene;
    let mut steps: Vec<Vec<Option<usize>>> = outlines.iter().map(|o| o.as_ref().map(|o| vec![None; o.outer.corners.len()]).unwrap_or_default()).collect();
    let err = |field: String, message: String| PieceError { file: scene.path.display().to_string(), field, message };
    for (si, seam) in sc.seams.iter().enumerate() {
        if !seam.match_vertices {
            // Each side keeps its own edge length's steps.
            continue;
        }
        let sides = [&seam.a, &seam.b].map(|s| {
            let ci = sc.cloths.iter().position(|c| c.name == s.cloth).expect("validated");
            (ci, side_run(&sc.cloths[ci], s, outlines[ci].as_ref()))
        });
        let mut fixed = None;
        let mut natural = 1;
        for (ci, run) in &sides {
            match run {
                SideRun::Grid(e) => {
                    let cl = &sc.cloths[*ci];
                    fixed = Some(match e {
                        Edge::I0 | Edge::IMax => cl.grid[1] - 1,
                        Edge::J0 | Edge::JMax => cl.grid[0] - 1,
                    } as usize);
                }
                SideRun::Pattern { edges } => {
                    let o = outlines[*ci].as_ref().unwrap();
                    let h = sc.cloths[*ci].pattern.as_ref().unwrap().edge_length;
                    let len: f64 = edges.iter().map(|&k| o.outer.edge_length(k)).sum();
                    natural = natural.max(default_steps(len, h).max(long_edges(o, edges, h)));
                }
            }
        }
        // A seam whose every side is short (two 1 mm edges where curves
        // meet) is one vertex a side: a step would be a spring of no length.
        let all_short = sides.iter().all(|(ci, run)| match run {
            SideRun::Grid(_) => false,
            SideRun::Pattern { edges } => {
                let o = outlines[*ci].as_ref().unwrap();
                is_short_edge(edges.iter().map(|&k| o.outer.edge_length(k)).sum(), sc.cloths[*ci].pattern.as_ref().unwrap().edge_length)
            }
        });
        let count = if all_short { 0 } else { fixed.unwrap_or(natural) };
        for (k, (ci, run)) in sides.iter().enumerate() {
            let SideRun::Pattern { edges } = run else { continue };
            let field = format!("seam[{si}].{}", if k == 0 { "a" } else { "b" });
            let o = outlines[*ci].as_ref().unwrap();
            let h = sc.cloths[*ci].pattern.as_ref().unwrap().edge_length;
            let long = long_edges(o, edges, h);
            if count < long {
                return Err(err(field, format!("the grid side gives {count} steps, fewer than the {long} outline edges of this side")));
            }
            let lens: Vec<f64> = edges.iter().map(|&e| o.outer.edge_length(e)).collect();
            for (e, n) in edges.iter().zip(split_steps(count, &lens, h)) {
                if steps[*ci][*e].is_some() {
                    return Err(err(field, format!("outline edge {e} of `{}` is already in another seam (an edge can be in one seam)", sc.cloths[*ci].name)));
                }
                steps[*ci][*e] = Some(n);
            }
        }
    }
    Ok(steps)
}

/// How many of a seam side's outline edges need a step of their own (the
/// short ones join their neighbours).
fn long_edges(o: &Outline, edges: &[usize], h: f64) -> usize {
    edges.iter().filter(|&&k| !is_short_edge(o.outer.edge_length(k), h)).count()
}

/// `count` steps over edges of the given lengths by largest remainder,
/// at least one an edge but none needed for a short one
/// ([`is_short_edge`]: it joins the edge before it, as a free edge does).
fn split_steps(count: usize, lens: &[f64], h: f64) -> Vec<usize> {
    let least: Vec<usize> = lens.iter().map(|&l| usize::from(!is_short_edge(l, h))).collect();
    let extra = count - least.iter().sum::<usize>();
    let total: f64 = lens.iter().sum();
    let share: Vec<f64> = lens.iter().map(|l| if total > 0.0 { extra as f64 * l / total } else { 0.0 }).collect();
    let mut n: Vec<usize> = share.iter().zip(&least).map(|(s, l)| l + s.floor() as usize).collect();
    // The remainder goes to the edges that have steps (to any where none has).
    let mut order: Vec<usize> = (0..lens.len()).filter(|&i| least[i] > 0 || least.iter().all(|&l| l == 0)).collect();
    order.sort_by(|&a, &b| (share[b] - share[b].floor()).total_cmp(&(share[a] - share[a].floor())));
    let mut left = count - n.iter().sum::<usize>();
    for &i in order.iter().cycle() {
        if left == 0 {
            break;
        }
        n[i] += 1;
        left -= 1;
    }
    n
}

/// The vertices of a seam side in order along it.
fn side_vertices(piece: &Piece, run: &SideRun) -> Vec<u32> {
    match (run, &piece.shape) {
        (SideRun::Grid(edge), _) => match edge {
            Edge::I0 => (0..piece.n).map(|j| piece.index(0, j)).collect(),
            Edge::IMax => (0..piece.n).map(|j| piece.index(piece.m - 1, j)).collect(),
            Edge::J0 => (0..piece.m).map(|i| piece.index(i, 0)).collect(),
            Edge::JMax => (0..piece.m).map(|i| piece.index(i, piece.n - 1)).collect(),
        },
        (SideRun::Pattern { edges }, PieceShape::Pattern { edge_vertices }) => {
            let mut v: Vec<u32> = Vec::new();
            for &e in edges {
                let ids = &edge_vertices[e];
                v.extend_from_slice(if v.is_empty() { ids } else { &ids[1..] });
            }
            v
        }
        _ => unreachable!("a pattern run on a grid piece"),
    }
}

/// The model's seams: each scene seam's two sides in order along them
/// (the second reversed where asked), sewn by [`Seams::build`].
pub(super) fn seams(scene: &LoadedScene, pieces: &[Piece], outlines: &[Option<Outline>], x: &[DVec3], mass: &[f64]) -> Seams {
    let sc = &scene.scene;
    let side = |s: &SeamSide| {
        let ci = sc.cloths.iter().position(|c| c.name == s.cloth).expect("validated");
        side_vertices(&pieces[ci], &side_run(&sc.cloths[ci], s, outlines[ci].as_ref()))
    };
    let runs: Vec<(Vec<u32>, Vec<u32>)> = sc
        .seams
        .iter()
        .map(|seam| {
            let mut b = side(&seam.b);
            if seam.reverse {
                b.reverse();
            }
            (side(&seam.a), b)
        })
        .collect();
    let sides: Vec<SewnSides> = runs
        .iter()
        .zip(&sc.seams)
        .enumerate()
        .map(|(si, ((a, b), seam))| SewnSides {
            a,
            b,
            stiffness: seam.stiffness,
            tolerance: seam.tolerance,
            junction_tolerance: seam.junction_tolerance.unwrap_or(seam.tolerance),
            seam: si as u32,
        })
        .collect();
    Seams::build(&sides, x, mass)
}

/// Where a piece starts: flat by its origin/u/v, or wrapped by `wrap` (a
/// `clearance` instead of a radius is resolved against the body by
/// [`fit_radius`]; here it is left at 0).
fn placement(cl: &ClothPiece, outline: &Outline) -> Placement {
    match &cl.wrap {
        None => {
            let u = DVec3::from(cl.u_axis).normalize();
            let v = (DVec3::from(cl.v_axis) - u * u.dot(DVec3::from(cl.v_axis))).normalize();
            Placement::Flat { origin: DVec3::from(cl.origin), u, v }
        }
        Some(w) => {
            let axis = DVec3::from(w.axis).normalize();
            let front = DVec3::from(w.front);
            let front = (front - axis * axis.dot(front)).normalize();
            let pts = outline.outer.points();
            let (lo, hi) = crate::geometry::span(pts.iter().map(|p| p.x));
            Placement::Wrap {
                origin: DVec3::from(w.origin),
                axis,
                front,
                radius: w.radius.unwrap_or(0.0),
                angle: w.angle.to_radians(),
                centre_x: 0.5 * (lo + hi),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_split_by_length_and_sum_to_the_count() {
        let n = split_steps(10, &[1.0, 3.0, 0.1], 0.02);
        assert_eq!(n.iter().sum::<usize>(), 10);
        assert!(n.iter().all(|&k| k >= 1));
        assert!(n[1] > n[0]);
    }

    #[test]
    fn a_short_edge_of_a_seam_side_gets_no_step_of_its_own() {
        // 1 mm where GarmentCode's curves meet, at a 2 cm edge length.
        let n = split_steps(10, &[0.1, 0.001, 0.1], 0.02);
        assert_eq!(n, vec![5, 0, 5]);
        // A side of short edges only keeps its steps.
        assert_eq!(split_steps(1, &[0.001, 0.0015], 0.02).iter().sum::<usize>(), 1);
    }
}
