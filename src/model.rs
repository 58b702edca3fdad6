//! The immutable cloth model built from a scene, the mutable state, and the
//! per-spring / per-vertex arithmetic every technique shares.

use crate::body::{BodyError, BodyModel};
use crate::scene::{CollisionSettings, Edge, LoadedScene, Simulation};
use glam::DVec3;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SpringKind {
    Stretch,
    Shear,
    Bend,
}

#[derive(Debug, Clone, Copy)]
pub struct Spring {
    pub i: u32,
    pub j: u32,
    /// Rest length L, m.
    pub rest: f64,
    /// Stiffness k, N/m.
    pub k: f64,
    pub kind: SpringKind,
}

/// A spring as seen from one of its ends, for the velocity-modification gather.
#[derive(Debug, Clone, Copy)]
pub struct LimitLink {
    pub other: u32,
    /// m.
    pub rest: f64,
}

/// One cloth piece's vertex range in the global arrays.
#[derive(Debug, Clone)]
pub struct Piece {
    pub name: String,
    pub first: u32,
    /// Grid size: m vertices along u (index i), n along v (index j).
    pub m: u32,
    pub n: u32,
}

impl Piece {
    pub fn index(&self, i: u32, j: u32) -> u32 {
        self.first + j * self.m + i
    }
}

/// Two vertices a seam pulls together, then holds together.
#[derive(Debug, Clone, Copy)]
pub struct SeamPair {
    pub a: u32,
    pub b: u32,
    /// N/m.
    pub stiffness: f64,
    /// m.
    pub tolerance: f64,
}

/// Everything about a run that does not change while it steps.
#[derive(Debug, Clone)]
pub struct Model {
    pub scene: LoadedScene,
    pub sim: Simulation,
    pub collision: CollisionSettings,
    pub pieces: Vec<Piece>,
    /// Initial positions, m.
    pub rest_positions: Vec<DVec3>,
    /// Vertex masses, kg.
    pub mass: Vec<f64>,
    /// Inverse masses, 1/kg; 0 for pinned vertices.
    pub inv_mass: Vec<f64>,
    /// Viscous damping c per vertex, N·s/m.
    pub damping: Vec<f64>,
    pub springs: Vec<Spring>,
    /// CSR adjacency: springs of vertex v are `adjacent[adjacent_offsets[v]..adjacent_offsets[v+1]]`.
    pub adjacent_offsets: Vec<u32>,
    pub adjacent: Vec<u32>,
    /// CSR of the springs velocity modification limits (stretch and shear),
    /// per vertex: the other end and the rest length.
    pub limit_offsets: Vec<u32>,
    pub limit_links: Vec<LimitLink>,
    /// The same springs once each: (i, j, rest length m).
    pub limited_springs: Vec<(u32, u32, f64)>,
    pub triangles: Vec<[u32; 3]>,
    /// Mesh edges (stretch springs plus the split diagonal of each quad).
    pub edges: Vec<[u32; 2]>,
    pub seams: Vec<SeamPair>,
    pub body: BodyModel,
}

#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error(transparent)]
    Body(#[from] BodyError),
}

impl Model {
    pub fn vertex_count(&self) -> usize {
        self.rest_positions.len()
    }

    pub fn is_pinned(&self, v: usize) -> bool {
        self.inv_mass[v] == 0.0
    }

    /// The explicit stability bound 2·sqrt(m/k_max), s (DESIGN.md section 1).
    pub fn stability_bound(&self) -> f64 {
        let k_max = self.springs.iter().map(|s| s.k).chain(self.seams.iter().map(|s| s.stiffness)).fold(0.0, f64::max);
        let m_min = self.mass.iter().copied().fold(f64::INFINITY, f64::min);
        if k_max > 0.0 {
            2.0 * (m_min / k_max).sqrt()
        } else {
            f64::INFINITY
        }
    }

    /// Builds the model from a validated scene.
    pub fn build(scene: &LoadedScene) -> Result<Model, ModelError> {
        let sc = &scene.scene;
        let mut pieces = Vec::new();
        let mut x = Vec::new();
        let mut mass = Vec::new();
        let mut damping = Vec::new();
        let mut pinned = Vec::new();
        let mut springs = Vec::new();
        let mut triangles = Vec::new();
        let mut edges = Vec::new();
        for cl in &sc.cloths {
            let (m, n) = (cl.grid[0], cl.grid[1]);
            let piece = Piece { name: cl.name.clone(), first: x.len() as u32, m, n };
            let u = DVec3::from(cl.u_axis).normalize();
            // Orthogonalise v against u so the rest grid is square.
            let v = (DVec3::from(cl.v_axis) - u * u.dot(DVec3::from(cl.v_axis))).normalize();
            let o = DVec3::from(cl.origin);
            let mv = cl.mass / (m as f64 * n as f64);
            for j in 0..n {
                for i in 0..m {
                    x.push(o + u * (i as f64 * cl.spacing) + v * (j as f64 * cl.spacing));
                    mass.push(mv);
                    damping.push(cl.damping);
                    pinned.push(false);
                }
            }
            for p in &cl.pins {
                pinned[piece.index(p[0], p[1]) as usize] = true;
            }
            let mut add = |a: u32, b: u32, k: f64, kind: SpringKind, x: &Vec<DVec3>| {
                let rest = (x[b as usize] - x[a as usize]).length();
                springs.push(Spring { i: a, j: b, rest, k, kind });
            };
            for j in 0..n {
                for i in 0..m {
                    let id = |a, b| piece.index(a, b);
                    if i + 1 < m {
                        add(id(i, j), id(i + 1, j), cl.stretch, SpringKind::Stretch, &x);
                        edges.push([id(i, j), id(i + 1, j)]);
                    }
                    if j + 1 < n {
                        add(id(i, j), id(i, j + 1), cl.stretch, SpringKind::Stretch, &x);
                        edges.push([id(i, j), id(i, j + 1)]);
                    }
                    if i + 1 < m && j + 1 < n {
                        add(id(i, j), id(i + 1, j + 1), cl.shear, SpringKind::Shear, &x);
                        add(id(i + 1, j), id(i, j + 1), cl.shear, SpringKind::Shear, &x);
                        triangles.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
                        triangles.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
                        edges.push([id(i, j), id(i + 1, j + 1)]);
                    }
                    if i + 2 < m {
                        add(id(i, j), id(i + 2, j), cl.bend, SpringKind::Bend, &x);
                    }
                    if j + 2 < n {
                        add(id(i, j), id(i, j + 2), cl.bend, SpringKind::Bend, &x);
                    }
                }
            }
            pieces.push(piece);
        }
        // Springs with zero stiffness do nothing: leave them out.
        springs.retain(|s| s.k > 0.0);

        let nv = x.len();
        let mut counts = vec![0u32; nv + 1];
        for s in &springs {
            counts[s.i as usize + 1] += 1;
            counts[s.j as usize + 1] += 1;
        }
        for v in 0..nv {
            counts[v + 1] += counts[v];
        }
        let mut fill = counts.clone();
        let mut adjacent = vec![0u32; counts[nv] as usize];
        for (si, s) in springs.iter().enumerate() {
            for v in [s.i, s.j] {
                adjacent[fill[v as usize] as usize] = si as u32;
                fill[v as usize] += 1;
            }
        }

        let limited_springs = springs.iter().filter(|s| s.kind != SpringKind::Bend).map(|s| (s.i, s.j, s.rest)).collect();
        let mut limit_offsets = vec![0u32; nv + 1];
        let limited = || springs.iter().filter(|s| s.kind != SpringKind::Bend);
        for s in limited() {
            limit_offsets[s.i as usize + 1] += 1;
            limit_offsets[s.j as usize + 1] += 1;
        }
        for v in 0..nv {
            limit_offsets[v + 1] += limit_offsets[v];
        }
        let mut fill = limit_offsets.clone();
        let mut limit_links = vec![LimitLink { other: 0, rest: 0.0 }; limit_offsets[nv] as usize];
        for s in limited() {
            for (a, b) in [(s.i, s.j), (s.j, s.i)] {
                limit_links[fill[a as usize] as usize] = LimitLink { other: b, rest: s.rest };
                fill[a as usize] += 1;
            }
        }

        let mut seams = Vec::new();
        for seam in &sc.seams {
            let side = |name: &str, edge: Edge| -> Vec<u32> {
                let p = pieces.iter().find(|p| p.name == name).expect("validated");
                match edge {
                    Edge::I0 => (0..p.n).map(|j| p.index(0, j)).collect(),
                    Edge::IMax => (0..p.n).map(|j| p.index(p.m - 1, j)).collect(),
                    Edge::J0 => (0..p.m).map(|i| p.index(i, 0)).collect(),
                    Edge::JMax => (0..p.m).map(|i| p.index(i, p.n - 1)).collect(),
                }
            };
            let a = side(&seam.a.cloth, seam.a.edge);
            let mut b = side(&seam.b.cloth, seam.b.edge);
            if seam.reverse {
                b.reverse();
            }
            for (va, vb) in a.into_iter().zip(b) {
                seams.push(SeamPair { a: va, b: vb, stiffness: seam.stiffness, tolerance: seam.tolerance });
            }
        }

        let inv_mass = mass.iter().zip(&pinned).map(|(m, p)| if *p { 0.0 } else { 1.0 / m }).collect();
        Ok(Model {
            scene: scene.clone(),
            sim: sc.simulation.clone(),
            collision: sc.collision.clone(),
            pieces,
            rest_positions: x,
            mass,
            inv_mass,
            damping,
            springs,
            adjacent_offsets: counts,
            adjacent,
            limit_offsets,
            limit_links,
            limited_springs,
            triangles,
            edges,
            seams,
            body: BodyModel::new(&sc.body, &scene.base_dir())?,
        })
    }

    /// Springs of vertex v.
    pub fn springs_of(&self, v: usize) -> &[u32] {
        &self.adjacent[self.adjacent_offsets[v] as usize..self.adjacent_offsets[v + 1] as usize]
    }

    /// Stretch and shear springs of vertex v, for velocity modification.
    pub fn limit_links_of(&self, v: usize) -> &[LimitLink] {
        &self.limit_links[self.limit_offsets[v] as usize..self.limit_offsets[v + 1] as usize]
    }

    /// Largest stretch-spring strain (|x_j − x_i| − L)/L for positions x.
    pub fn max_stretch_strain(&self, x: &[DVec3]) -> f64 {
        self.springs
            .iter()
            .filter(|s| s.kind == SpringKind::Stretch)
            .map(|s| ((x[s.j as usize] - x[s.i as usize]).length() - s.rest) / s.rest)
            .fold(0.0, f64::max)
    }

    /// Kinetic and potential (gravity + springs + open seams) energy, J.
    pub fn energy(&self, state: &State) -> (f64, f64) {
        let g = DVec3::from(self.sim.gravity);
        let kinetic: f64 = state.v.iter().zip(&self.mass).map(|(v, m)| 0.5 * m * v.length_squared()).sum();
        let mut potential: f64 = state.x.iter().zip(&self.mass).map(|(x, m)| -m * g.dot(*x)).sum();
        for s in &self.springs {
            let e = (state.x[s.j as usize] - state.x[s.i as usize]).length() - s.rest;
            potential += 0.5 * s.k * e * e;
        }
        for (p, closed) in self.seams.iter().zip(&state.seam_closed) {
            if !closed {
                potential += 0.5 * p.stiffness * (state.x[p.b as usize] - state.x[p.a as usize]).length_squared();
            }
        }
        (kinetic, potential)
    }

    pub fn initial_state(&self) -> State {
        State { x: self.rest_positions.clone(), v: vec![DVec3::ZERO; self.vertex_count()], time: 0.0, step: 0, seam_closed: vec![false; self.seams.len()] }
    }
}

/// What changes from step to step.
#[derive(Debug, Clone, PartialEq)]
pub struct State {
    /// Positions, m.
    pub x: Vec<DVec3>,
    /// Velocities, m/s (for Verlet: at the half step t − dt/2).
    pub v: Vec<DVec3>,
    /// Simulated time, s.
    pub time: f64,
    pub step: u64,
    /// Seams whose gap fell under the tolerance and are now held together.
    pub seam_closed: Vec<bool>,
}

// ---- Arithmetic shared by every technique (the GPU kernels mirror these) ----

/// Hooke force on vertex i from the spring to j: k (|d| − L) d/|d|, d = x_j − x_i.
#[inline]
pub fn spring_force(xi: DVec3, xj: DVec3, rest: f64, k: f64) -> DVec3 {
    let d = xj - xi;
    let l = d.length();
    if l < 1e-12 {
        return DVec3::ZERO;
    }
    d * (k * (l - rest) / l)
}

/// Under-relaxation of the velocity-modification Jacobi pass: a vertex gathers
/// up to eight springs' corrections at once, and taken whole they overshoot
/// (one unrelaxed pass blows up the `hang` scene). Symmetric, so momentum is kept.
pub const JACOBI_RELAXATION: f64 = 0.5;

/// Velocity modification against super-elasticity (Vassilev 2001), the part
/// for vertex i of spring (i, j): if the spring would end the step longer than
/// (1+τ)L, remove the excess relative velocity along it, shared by inverse
/// mass so momentum is kept. Calling it with (j, i) gives j's part.
#[inline]
#[allow(clippy::too_many_arguments)]
pub fn velocity_modification(xi: DVec3, xj: DVec3, vi: DVec3, vj: DVec3, wi: f64, wj: f64, rest: f64, tau: f64, dt: f64) -> DVec3 {
    let d = xj - xi;
    let limit = (1.0 + tau) * rest;
    // Early out without a square root: the predicted length bounds the
    // linearised one from above, so a spring predicted within the limit needs nothing.
    let predicted = d + (vj - vi) * dt;
    let w = wi + wj;
    if predicted.length_squared() <= limit * limit || w == 0.0 {
        return DVec3::ZERO;
    }
    let l = d.length();
    if l < 1e-12 {
        return DVec3::ZERO;
    }
    let u = d / l;
    let allowed = (limit - l) / dt;
    let relative = (vj - vi).dot(u);
    if relative > allowed {
        u * ((relative - allowed) * wi / w * JACOBI_RELAXATION)
    } else {
        DVec3::ZERO
    }
}

/// Velocity response to a contact of normal n: when moving into the surface,
/// v' = C_f v_t − C_r v_n.
#[inline]
pub fn collision_response(v: DVec3, n: DVec3, friction: f64, resilience: f64) -> DVec3 {
    let vn = v.dot(n);
    if vn < 0.0 {
        let normal = n * vn;
        (v - normal) * friction - normal * resilience
    } else {
        v
    }
}
