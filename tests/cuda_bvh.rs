//! t3's BVH arithmetic (kernels/bvh/bvh.cuh) compiled for the CPU by build.rs:
//! the tree Karras's construction and the refit make, the traversal against
//! brute force over the same watertight ray-triangle test, and that test on
//! rays through shared edges and vertices, parallel and degenerate cases.
mod common;
use clothbench::model::Model;
use common::*;
use glam::DVec3;

// kernels/host_check.cpp
extern "C" {
    fn cb_ray_target(o: *const f32, d: *const f32, t: f32, n: *const f32, offset: f32, out: *mut f32);
    fn cb_bitonic_sort(keys: *mut u32, values: *mut i32, n: u32);
    fn cb_surface_velocity(q: *const f32, a: *const f32, b: *const f32, c: *const f32, va: *const f32, vb: *const f32, vc: *const f32, out: *mut f32);
    fn cb_facing_normal(a: *const f32, b: *const f32, c: *const f32, d: *const f32, out: *mut f32);
    fn cb_ray_triangle(org: *const f32, dir: *const f32, a: *const f32, b: *const f32, c: *const f32, tmax: f32, t: *mut f32) -> i32;
    fn cb_bvh_trace(
        positions: *const f32,
        tris: *const u32,
        n_tris: i32,
        orgs: *const f32,
        dirs: *const f32,
        skips: *const i32,
        n_rays: i32,
        tmax: f32,
        hit: *mut i32,
        t: *mut f32,
        overflowed: *mut i32,
    ) -> i32;
}

struct Mesh {
    pos: Vec<[f32; 3]>,
    tris: Vec<[u32; 3]>,
}

fn body(scene: &str) -> Mesh {
    let m = Model::build(&load(scene)).unwrap();
    let b = m.body.at(0.0);
    Mesh { pos: b.mesh.positions.iter().map(|p| [p.x as f32, p.y as f32, p.z as f32]).collect(), tris: b.mesh.triangles.clone() }
}

fn ray_triangle(o: [f32; 3], d: [f32; 3], m: &Mesh, k: usize, tmax: f32) -> Option<f32> {
    let [a, b, c] = m.tris[k].map(|i| m.pos[i as usize]);
    let mut t = 0f32;
    // SAFETY: every pointer is to three live floats.
    (unsafe { cb_ray_triangle(o.as_ptr(), d.as_ptr(), a.as_ptr(), b.as_ptr(), c.as_ptr(), tmax, &mut t) } == 1).then_some(t)
}

/// Brute force: the nearest hit over every triangle not containing `skip`.
fn brute(o: [f32; 3], d: [f32; 3], m: &Mesh, tmax: f32, skip: i32) -> Option<(usize, f32)> {
    (0..m.tris.len())
        .filter(|&k| skip < 0 || !m.tris[k].contains(&(skip as u32)))
        .filter_map(|k| ray_triangle(o, d, m, k, tmax).map(|t| (k, t)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
}

/// The BVH's answer per ray (triangle, t), and the tree's depth.
fn traced(m: &Mesh, rays: &[([f32; 3], [f32; 3], i32)], tmax: f32) -> (Vec<Option<(usize, f32)>>, i32) {
    let orgs: Vec<f32> = rays.iter().flat_map(|r| r.0).collect();
    let dirs: Vec<f32> = rays.iter().flat_map(|r| r.1).collect();
    let skips: Vec<i32> = rays.iter().map(|r| r.2).collect();
    let (mut hit, mut t, mut over) = (vec![0i32; rays.len()], vec![0f32; rays.len()], vec![0i32; rays.len()]);
    let pos: Vec<f32> = m.pos.iter().flatten().copied().collect();
    let tris: Vec<u32> = m.tris.iter().flatten().copied().collect();
    // SAFETY: sizes as declared: 3 floats per position and per ray, 3 indices per triangle, one output each per ray.
    let depth = unsafe {
        cb_bvh_trace(
            pos.as_ptr(),
            tris.as_ptr(),
            m.tris.len() as i32,
            orgs.as_ptr(),
            dirs.as_ptr(),
            skips.as_ptr(),
            rays.len() as i32,
            tmax,
            hit.as_mut_ptr(),
            t.as_mut_ptr(),
            over.as_mut_ptr(),
        )
    };
    assert!(depth >= 0, "malformed tree: a primitive not in exactly one leaf, a child outside its parent's box or a wrong parent link");
    assert!(over.iter().all(|&o| o == 0), "a traversal overflowed its stack");
    (hit.iter().zip(&t).map(|(&h, &t)| (h >= 0).then_some((h as usize, t))).collect(), depth)
}

fn unit(r: &mut Lcg) -> [f32; 3] {
    let v = DVec3::new(r.next(), r.next(), r.next()).normalize_or(DVec3::X);
    [v.x as f32, v.y as f32, v.z as f32]
}

#[test]
fn the_bvh_finds_the_nearest_hit_brute_force_finds() {
    let mut r = Lcg(17);
    // The shipped bodies, and a soup of random triangles (overlapping, thin, any size).
    let mut soup = Mesh { pos: Vec::new(), tris: Vec::new() };
    for k in 0..600u32 {
        let c = DVec3::new(r.next(), r.next(), r.next());
        for _ in 0..3 {
            let p = c + DVec3::new(r.next(), r.next(), r.next()) * 0.1;
            soup.pos.push([p.x as f32, p.y as f32, p.z as f32]);
        }
        soup.tris.push([3 * k, 3 * k + 1, 3 * k + 2]);
    }
    for (name, m) in [("drop-sphere", body("drop-sphere")), ("occlusion", body("occlusion")), ("soup", soup)] {
        // Origins around the mesh; half the rays aimed near one of its vertices.
        let pts: Vec<DVec3> = m.pos.iter().map(|p| DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64)).collect();
        let (lo, hi) = pts.iter().fold((DVec3::splat(f64::MAX), DVec3::splat(f64::MIN)), |(a, b), p| (a.min(*p), b.max(*p)));
        let (centre, half) = ((lo + hi) * 0.5, (hi - lo) * 0.5);
        let rays: Vec<_> = (0..3000)
            .map(|k| {
                let o = centre + half * DVec3::new(r.next(), r.next(), r.next()) * 1.5;
                let d = if k % 2 == 0 {
                    let aim = pts[(r.next().abs() * (pts.len() - 1) as f64) as usize] + DVec3::new(r.next(), r.next(), r.next()) * 0.01;
                    let d = (aim - o).normalize_or(DVec3::X);
                    [d.x as f32, d.y as f32, d.z as f32]
                } else {
                    unit(&mut r)
                };
                ([o.x as f32, o.y as f32, o.z as f32], d, -1)
            })
            .collect();
        let (got, depth) = traced(&m, &rays, 10.0);
        let mut hits = 0;
        for (k, (ray, g)) in rays.iter().zip(&got).enumerate() {
            let want = brute(ray.0, ray.1, &m, 10.0, -1);
            match (g, want) {
                (Some((gi, gt)), Some((wi, wt))) => {
                    hits += 1;
                    // Ties between triangles at one t (a shared edge) may pick either.
                    assert!(*gi == wi || (gt - wt).abs() <= 1e-6 * wt.max(1.0), "{name} ray {k}: BVH triangle {gi} at {gt}, brute force {wi} at {wt}");
                }
                (None, None) => {}
                _ => panic!("{name} ray {k}: BVH {g:?}, brute force {want:?}"),
            }
        }
        assert!(hits > 100, "{name}: only {hits} rays hit: the test did not exercise hits");
        assert!(depth <= 62, "{name}: depth {depth} exceeds the bound the fixed stack relies on");
        eprintln!("{name}: {} triangles, depth {depth}, {hits} of {} rays hit", m.tris.len(), rays.len());
    }
}

/// Watertight: a closed mesh hit from outside at each of its vertices and
/// each shared edge's midpoint is hit (the f32 test of the CPU reference,
/// `det < 1e-18`, could slip between two triangles there).
#[test]
fn rays_through_shared_edges_and_vertices_hit_a_closed_mesh() {
    let m = body("drop-sphere");
    let centre = m.pos.iter().fold(DVec3::ZERO, |s, p| s + DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64)) / m.pos.len() as f64;
    let mut targets: Vec<DVec3> = m.pos.iter().map(|p| DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64)).collect();
    for t in &m.tris {
        for e in 0..3 {
            let (a, b) = (m.pos[t[e] as usize], m.pos[t[(e + 1) % 3] as usize]);
            targets.push(DVec3::new((a[0] + b[0]) as f64, (a[1] + b[1]) as f64, (a[2] + b[2]) as f64) * 0.5);
        }
    }
    let rays: Vec<_> = targets
        .iter()
        .map(|p| {
            let out = centre + (*p - centre) * 3.0;
            let d = (*p - out).normalize();
            ([out.x as f32, out.y as f32, out.z as f32], [d.x as f32, d.y as f32, d.z as f32], -1)
        })
        .collect();
    let (got, _) = traced(&m, &rays, 100.0);
    let missed: Vec<usize> = got.iter().enumerate().filter(|(_, g)| g.is_none()).map(|(k, _)| k).collect();
    assert!(missed.is_empty(), "{} of {} rays at vertices and edge midpoints slipped through: {:?}", missed.len(), rays.len(), &missed[..missed.len().min(10)]);
}

#[test]
fn parallel_and_degenerate_rays_miss_without_panicking() {
    let tri = Mesh { pos: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], tris: vec![[0, 1, 2]] };
    // In the triangle's plane, and parallel to it above.
    assert_eq!(ray_triangle([-1.0, 0.2, 0.0], [1.0, 0.0, 0.0], &tri, 0, 10.0), None);
    assert_eq!(ray_triangle([-1.0, 0.2, 0.5], [1.0, 0.0, 0.0], &tri, 0, 10.0), None);
    // A zero direction, a zero-area triangle.
    assert_eq!(ray_triangle([0.2, 0.2, 1.0], [0.0, 0.0, 0.0], &tri, 0, 10.0), None);
    let flat = Mesh { pos: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]], tris: vec![[0, 1, 2]] };
    assert_eq!(ray_triangle([0.5, 0.0, 1.0], [0.0, 0.0, -1.0], &flat, 0, 10.0), None);
    // Head-on, either side: hit at t = 1; beyond tmax: none; behind the origin: none.
    assert_eq!(ray_triangle([0.2, 0.2, 1.0], [0.0, 0.0, -1.0], &tri, 0, 10.0), Some(1.0));
    assert_eq!(ray_triangle([0.2, 0.2, -1.0], [0.0, 0.0, 1.0], &tri, 0, 10.0), Some(1.0));
    assert_eq!(ray_triangle([0.2, 0.2, 1.0], [0.0, 0.0, -1.0], &tri, 0, 0.5), None);
    assert_eq!(ray_triangle([0.2, 0.2, 1.0], [0.0, 0.0, 1.0], &tri, 0, 10.0), None);
    // A one-triangle tree.
    let (got, depth) = traced(&tri, &[([0.2, 0.2, 1.0], [0.0, 0.0, -1.0], -1)], 10.0);
    assert_eq!((got[0].map(|g| g.0), depth), (Some(0), 0));
}

/// No self hits: a cloth vertex's ray skips the triangles it belongs to.
#[test]
fn a_vertex_never_hits_its_own_triangles() {
    let m = Model::build(&load("hang")).unwrap();
    let cloth = Mesh { pos: m.rest_positions.iter().map(|p| [p.x as f32, p.y as f32, p.z as f32]).collect(), tris: m.triangles.clone() };
    let mut r = Lcg(23);
    let rays: Vec<_> = (0..cloth.pos.len()).step_by(7).map(|i| (cloth.pos[i], unit(&mut r), i as i32)).collect();
    let (got, _) = traced(&cloth, &rays, 0.05);
    for (ray, g) in rays.iter().zip(&got) {
        if let Some((k, _)) = g {
            assert!(!cloth.tris[*k].contains(&(ray.2 as u32)), "vertex {} hit its own triangle {k}", ray.2);
        }
        assert_eq!(g.map(|x| x.0), brute(ray.0, ray.1, &cloth, 0.05, ray.2).map(|x| x.0), "vertex {}", ray.2);
    }
    // Without the skip, a ray from a vertex touches its own triangles at t = 0, which the test excludes (t > 0).
}

fn f3(v: DVec3) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

fn d3(v: [f32; 3]) -> DVec3 {
    DVec3::new(v[0] as f64, v[1] as f64, v[2] as f64)
}

/// The hit surface's velocity and the cloth normal facing the ray, as the
/// reference (src/collision/rays.rs) computes them, on the moving body's
/// triangles and random points and velocities on them.
#[test]
fn surface_velocity_and_facing_normals_match_the_reference() {
    let m = Model::build(&load("moving-body")).unwrap();
    let (b0, b1) = (m.body.at(0.0), m.body.at(0.01));
    let vel: Vec<DVec3> = b1.mesh.positions.iter().zip(&b0.mesh.positions).map(|(p, q)| (*p - *q) / 0.01).collect();
    let mut r = Lcg(31);
    let mut checked = 0;
    for (k, t) in b1.mesh.triangles.iter().enumerate().step_by(5) {
        let [a, b, c] = t.map(|i| f3(b1.mesh.positions[i as usize]));
        let [va, vb, vc] = t.map(|i| f3(vel[i as usize]));
        // Degenerate triangles (a capsule's poles) fall back to the centroid
        // by different thresholds in f32 and f64: skipped.
        let (e0, e1) = (d3(b) - d3(a), d3(c) - d3(a));
        let longest = e0.length_squared().max(e1.length_squared());
        if e0.cross(e1).length_squared() <= 1e-5 * longest * longest {
            continue;
        }
        let (u, w) = (r.next().abs() * 0.5, r.next().abs() * 0.5);
        let q = f3(d3(a) + (d3(b) - d3(a)) * u + (d3(c) - d3(a)) * w);
        let mut out = [0f32; 3];
        // SAFETY: three live floats behind each pointer.
        unsafe { cb_surface_velocity(q.as_ptr(), a.as_ptr(), b.as_ptr(), c.as_ptr(), va.as_ptr(), vb.as_ptr(), vc.as_ptr(), out.as_mut_ptr()) };
        let positions = [d3(a), d3(b), d3(c)];
        let velocities = [d3(va), d3(vb), d3(vc)];
        let reference = clothbench::collision::rays::surface_velocity(&positions, &[[0, 1, 2]], &velocities, 0, d3(q));
        let scale = velocities.iter().map(|v| v.length()).fold(1e-3, f64::max);
        assert!((reference - d3(out)).length() <= 1e-4 * scale, "triangle {k}: {:?} vs {reference:?}", d3(out));
        let d = f3(DVec3::new(r.next(), r.next(), r.next()).normalize_or(DVec3::Y));
        // SAFETY: as above.
        unsafe { cb_facing_normal(a.as_ptr(), b.as_ptr(), c.as_ptr(), d.as_ptr(), out.as_mut_ptr()) };
        let mut n = (d3(b) - d3(a)).cross(d3(c) - d3(a)).normalize_or_zero();
        if n.dot(d3(d)) > 0.0 {
            n = -n;
        }
        assert!((n - d3(out)).length() < 1e-5, "triangle {k}: facing normal {:?} vs {n:?}", d3(out));
        assert!(d3(out).dot(d3(d)) <= 0.0);
        checked += 1;
    }
    assert!(checked > 100);
}

/// The device's sort (bitonic passes, run in their order on the CPU) sorts
/// codes with their primitives as a stable sort by (code, index) does,
/// for sizes that are and are not powers of two, with many equal codes.
#[test]
fn the_bitonic_passes_sort_codes_with_their_primitives() {
    let mut r = Lcg(41);
    for n in [1u32, 2, 3, 17, 64, 1000, 4096] {
        let mut keys: Vec<u32> = (0..n).map(|_| ((r.next().abs() * 50.0) as u32) << 20).collect();
        let mut values: Vec<i32> = (0..n as i32).collect();
        let mut want: Vec<(u32, i32)> = keys.iter().copied().zip(values.iter().copied()).collect();
        want.sort();
        // SAFETY: n keys and n values.
        unsafe { cb_bitonic_sort(keys.as_mut_ptr(), values.as_mut_ptr(), n) };
        let got: Vec<(u32, i32)> = keys.into_iter().zip(values).collect();
        assert_eq!(got, want, "n = {n}");
    }
}

/// Where a ray hit puts the vertex: approaching from outside (kept, or
/// lifted to the offset) and leaving through the surface (pushed out), as
/// the reference decides.
#[test]
fn ray_targets_match_the_reference() {
    let mut r = Lcg(43);
    let (mut outside, mut inside) = (0, 0);
    for k in 0..3000 {
        let o = DVec3::new(r.next(), r.next(), r.next());
        let d = DVec3::new(r.next(), r.next(), r.next()).normalize_or(DVec3::Y);
        let n = DVec3::new(r.next(), r.next(), r.next()).normalize_or(DVec3::X);
        let t = r.next().abs() * 0.01;
        let offset = 0.003;
        let (o32, d32, n32) = (f3(o), f3(d), f3(n));
        let mut out = [0f32; 3];
        // SAFETY: three live floats behind each pointer.
        unsafe { cb_ray_target(o32.as_ptr(), d32.as_ptr(), t as f32, n32.as_ptr(), offset as f32, out.as_mut_ptr()) };
        let reference = clothbench::collision::rays::ray_target(d3(o32), d3(d32), t as f32 as f64, d3(n32), offset as f32 as f64);
        // A ray grazing the surface (n.d near 0) may fall on either side in f32.
        if d3(n32).dot(d3(d32)).abs() < 1e-5 {
            continue;
        }
        if n.dot(d) < 0.0 {
            outside += 1;
        } else {
            inside += 1;
        }
        assert!((reference - d3(out)).length() < 1e-6, "case {k}: {:?} vs {reference:?}", d3(out));
    }
    assert!(outside > 500 && inside > 500);
}
