//! t3's per-vertex detection (kernels/bvh/rays.cuh, the very code its
//! `ray_contacts` kernel runs) compiled for the CPU by build.rs, against the
//! f64 reference `collision::rays::detect` on the same inputs: the states
//! of the scenes t3 is judged on, at steps with contacts, and vertices put
//! inside the body (the inside test and closest-point recovery). Runs in CI.
mod common;
use clothbench::collision::{self, rays::RayScene, Contacts, RayKind};
use clothbench::cpu::{cloth_step, RayDetection};
use clothbench::geometry::{vertex_normals, TriMesh};
use clothbench::model::{Model, State};
use clothbench::scene::{CollisionMethod, RayLengthMode};
use clothbench::technique::{body_velocity, step_from, Control, StageTimes};
use common::lockstep::lockstep_on;
use common::*;
use glam::DVec3;
use std::sync::Arc;

// kernels/host_check.cpp
extern "C" {
    fn cb_ray_layout_sizes(out: *mut u32);
    fn cb_ray_contacts(
        body_pos: *const f32,
        body_tris: *const u32,
        n_body_tris: u32,
        body_vel: *const f32,
        part_starts: *const u32,
        n_starts: u32,
        x: *const f32,
        v: *const f32,
        normals: *const f32,
        n: u32,
        cloth_tris: *const u32,
        n_cloth_tris: u32,
        ray_length: f32,
        swept: i32,
        dt: f32,
        offset: f32,
        weld_root: *const u32,
        kind: *mut i32,
        ray: *mut i32,
        normal: *mut f32,
        distance: *mut f32,
        target: *mut f32,
        surface: *mut f32,
        rays: *mut f32,
    ) -> i32;
}

/// What the header found for every vertex.
struct Found {
    kind: Vec<i32>,
    ray: Vec<i32>,
    normal: Vec<DVec3>,
    distance: Vec<f64>,
    target: Vec<DVec3>,
    surface: Vec<DVec3>,
    /// Per vertex, two rays: (direction, length, hit), a zero direction when not cast.
    rays: Vec<[(DVec3, f64, f64); 2]>,
    overflowed: i32,
}

fn f3(v: &[DVec3]) -> Vec<f32> {
    v.iter().flat_map(|p| [p.x as f32, p.y as f32, p.z as f32]).collect()
}

fn f4(v: &[DVec3], w: impl Fn(usize) -> f32) -> Vec<f32> {
    v.iter().enumerate().flat_map(|(i, p)| [p.x as f32, p.y as f32, p.z as f32, w(i)]).collect()
}

fn d3(f: &[f32]) -> Vec<DVec3> {
    f.chunks_exact(3).map(|q| DVec3::new(q[0] as f64, q[1] as f64, q[2] as f64)).collect()
}

/// The header's contacts for positions `x`, velocities `v` after integration.
fn header_contacts(model: &Model, control: &Control, x: &[DVec3], v: &[DVec3], normals: &[DVec3]) -> Found {
    let velocity = control.body_velocity.as_deref().map(|v| v.as_slice());
    header_contacts_on(model, control.body_pose().map(|b| &b.mesh), velocity, x, v, normals)
}

/// `header_contacts` with the body's mesh (none, or empty: no body) and velocity given.
fn header_contacts_on(model: &Model, body: Option<&TriMesh>, body_velocity: Option<&[DVec3]>, x: &[DVec3], v: &[DVec3], normals: &[DVec3]) -> Found {
    let n = x.len();
    let body_pos = body.map_or(Vec::new(), |m| f3(&m.positions));
    let body_tris: Vec<u32> = body.map_or(Vec::new(), |m| m.triangles.iter().flatten().copied().collect());
    let body_vel = body_velocity.map(f3);
    let starts = body.map_or(Vec::new(), |m| m.part_starts.clone());
    let xs = f4(x, |i| model.inv_mass[i] as f32);
    let vs = f4(v, |_| 0.0);
    let ns = f4(normals, |_| 0.0);
    let self_collision = model.collision.self_collision;
    let cloth_tris: Vec<u32> = model.triangles.iter().flatten().copied().collect();
    let (mut kind, mut ray, mut distance) = (vec![0i32; n], vec![0i32; n], vec![0f32; n]);
    let (mut normal, mut target, mut surface, mut rays) = (vec![0f32; 3 * n], vec![0f32; 3 * n], vec![0f32; 3 * n], vec![0f32; 10 * n]);
    let col = &model.collision;
    let weld_root: Vec<u32> = (0..n as u32).map(|v| model.weld_root(v)).collect();
    // SAFETY: every pointer is to a live buffer of the length cb_ray_contacts reads or writes.
    let overflowed = unsafe {
        cb_ray_contacts(
            body_pos.as_ptr(),
            body_tris.as_ptr(),
            (body_tris.len() / 3) as u32,
            body_vel.as_ref().map_or(std::ptr::null(), |v| v.as_ptr()),
            starts.as_ptr(),
            starts.len() as u32,
            xs.as_ptr(),
            vs.as_ptr(),
            ns.as_ptr(),
            n as u32,
            cloth_tris.as_ptr(),
            if self_collision { model.triangles.len() as u32 } else { 0 },
            col.ray_length as f32,
            (col.ray_mode == RayLengthMode::Swept) as i32,
            model.sim.dt as f32,
            col.offset as f32,
            weld_root.as_ptr(),
            kind.as_mut_ptr(),
            ray.as_mut_ptr(),
            normal.as_mut_ptr(),
            distance.as_mut_ptr(),
            target.as_mut_ptr(),
            surface.as_mut_ptr(),
            rays.as_mut_ptr(),
        )
    };
    let rays = rays
        .chunks_exact(10)
        .map(|r| {
            let one = |o: &[f32]| (DVec3::new(o[0] as f64, o[1] as f64, o[2] as f64), o[3] as f64, o[4] as f64);
            [one(&r[0..5]), one(&r[5..10])]
        })
        .collect();
    Found {
        kind,
        ray,
        normal: d3(&normal),
        distance: distance.iter().map(|d| *d as f64).collect(),
        target: d3(&target),
        surface: d3(&surface),
        rays,
        overflowed,
    }
}

impl Found {
    /// The contacts the response takes, into `contacts` (reset to the vertex count).
    fn fill(&self, contacts: &mut Contacts) {
        assert_eq!(self.overflowed, 0, "a query overflowed");
        for i in 0..self.kind.len() {
            let c = collision::Contact { normal: self.normal[i], target: self.target[i], surface_velocity: self.surface[i] };
            match self.kind[i] {
                1 => contacts.body[i] = Some(c),
                2 => contacts.cloth[i] = Some(c),
                _ => {}
            }
        }
    }
}

/// The reference's contacts for the same inputs.
fn reference_contacts(model: &Model, control: &Control, x: &[DVec3], v: &[DVec3], normals: &[DVec3]) -> Contacts {
    let mut scene = RayScene::default();
    let empty = Default::default();
    let body = control.body_pose().map_or(&empty, |b| &b.mesh);
    scene.build_body(body);
    if model.collision.self_collision {
        scene.update_cloth(model, x);
    }
    let mut contacts = Contacts::default();
    contacts.reset(x.len());
    collision::rays::detect(model, &scene, body, control.body_velocity.as_deref().map(|v| v.as_slice()), x, v, normals, &mut contacts, true);
    contacts
}

/// How the two agree over some inputs.
#[derive(Default, Debug)]
struct Agreement {
    vertices: usize,
    body: usize,
    cloth: usize,
    inside: usize,
    /// Vertices where one found a contact the other did not, or another kind.
    decided_otherwise: usize,
    /// Contacts on another triangle at the same distance (an edge's tie).
    other_triangle: usize,
    max_target: f64,
    max_normal: f64,
    max_distance: f64,
    max_surface: f64,
    max_ray_direction: f64,
    max_ray_length: f64,
    rays: usize,
    rays_otherwise: usize,
}

fn compare(model: &Model, control: &Control, x: &[DVec3], v: &[DVec3], into: &mut Agreement) {
    let mut normals = Vec::new();
    vertex_normals(x, &model.triangles, &mut normals);
    let found = header_contacts(model, control, x, v, &normals);
    let reference = reference_contacts(model, control, x, v, &normals);
    assert_eq!(found.overflowed, 0, "a query overflowed");
    into.vertices += x.len();
    for i in 0..x.len() {
        let (b, c) = (reference.body[i], reference.cloth[i]);
        let want = if b.is_some() {
            1
        } else if c.is_some() {
            2
        } else {
            0
        };
        if want != found.kind[i] {
            into.decided_otherwise += 1;
            continue;
        }
        let Some(r) = b.or(c) else { continue };
        match want {
            1 => into.body += 1,
            _ => into.cloth += 1,
        }
        into.inside += (found.ray[i] == 2) as usize;
        into.max_distance = into.max_distance.max((reference.buffer[i][3] - found.distance[i]).abs());
        if (r.normal - found.normal[i]).length() > 1e-4 {
            // The same distance, another triangle: the ray went through an
            // edge (or the nearest point is on one) that f32 and f64 give to
            // different neighbours.
            into.other_triangle += 1;
            continue;
        }
        into.max_target = into.max_target.max((r.target - found.target[i]).length());
        into.max_normal = into.max_normal.max((r.normal - found.normal[i]).length());
        into.max_surface = into.max_surface.max((r.surface_velocity - found.surface[i]).length());
    }
    // The rays each vertex cast, in order, as the recordings log them.
    let mut cast: Vec<Vec<_>> = vec![Vec::new(); x.len()];
    for r in &reference.rays {
        cast[r.vertex as usize].push(*r);
    }
    for (i, want) in cast.iter().enumerate() {
        let got: Vec<_> = found.rays[i].iter().enumerate().filter(|(_, r)| r.0 != DVec3::ZERO).collect();
        into.rays += want.len();
        if got.len() != want.len() {
            into.rays_otherwise += 1;
            continue;
        }
        for (w, (k, g)) in want.iter().zip(got) {
            let kind = if k == 0 { RayKind::Velocity } else { RayKind::AntiNormal };
            if w.kind != kind || w.hit.is_some() != (g.2 >= 0.0) {
                into.rays_otherwise += 1;
                continue;
            }
            into.max_ray_direction = into.max_ray_direction.max((w.direction - g.0).length());
            into.max_ray_length = into.max_ray_length.max((w.length - g.1).abs());
        }
    }
}

/// The control of step k+1 (body at its end, its velocity when it moves).
fn control_at(model: &Model, k: u64) -> Control {
    let t = (k + 1) as f64 * model.sim.dt;
    let moving = model.body.is_present() && !model.body.is_static();
    let body = model.body.is_present().then(|| Arc::new(model.body.at(if moving { t } else { 0.0 })));
    let velocity = (moving && k > 0).then(|| body_velocity(&model.body.at(t - model.sim.dt), body.as_deref().unwrap(), model.sim.dt));
    Control { body: body.map(Into::into), body_moved: moving, body_velocity: velocity, record_rays: false, readback: true }
}

/// The state after integration of step k+1 from `s`: what detection sees.
fn predicted(model: &Model, s: &State) -> State {
    let mut out = State::default();
    cloth_step(model, s, &mut out, &mut Vec::new(), &mut StageTimes::default());
    out
}

/// Runs the reference with rays to `last` and compares the header with it
/// at every step from `first`.
fn agreement_over(scene: &str, first: u64, last: u64, every: u64) -> Agreement {
    let model = Model::build(&load(scene)).unwrap();
    let mut cpu = clothbench::cpu::CpuTechnique::new(&model, CollisionMethod::Rays);
    let mut s = model.initial_state();
    let mut next = s.clone();
    let mut agreement = Agreement::default();
    for k in 0..last {
        let control = control_at(&model, k);
        if k >= first && (k - first) % every == 0 {
            let p = predicted(&model, &s);
            compare(&model, &control, &p.x, &p.v, &mut agreement);
        }
        step_from(&mut cpu, &model, &s, &mut next, &control, &mut Contacts::default()).unwrap();
        std::mem::swap(&mut s, &mut next);
    }
    agreement
}

fn assert_agrees(scene: &str, a: &Agreement, share: f64) {
    eprintln!("{scene}: {a:?}");
    let contacts = a.body + a.cloth;
    assert!(contacts > 0, "{scene}: no contacts to compare: {a:?}");
    // f32 against f64: a vertex on a decision's edge may go the other way.
    assert!(a.decided_otherwise as f64 <= share * contacts as f64, "{scene}: {} vertices decided otherwise: {a:?}", a.decided_otherwise);
    assert!(a.rays_otherwise as f64 <= share * a.rays.max(1) as f64, "{scene}: {a:?}");
    assert!(a.other_triangle as f64 <= share * contacts as f64, "{scene}: {} contacts on another triangle: {a:?}", a.other_triangle);
    assert!(a.max_target < 1e-5, "{scene}: targets differ by {:e} m", a.max_target);
    assert!(a.max_normal < 1e-4, "{scene}: normals differ by {:e}", a.max_normal);
    assert!(a.max_distance < 1e-5, "{scene}: distances differ by {:e} m", a.max_distance);
    assert!(a.max_surface < 1e-3, "{scene}: surface velocities differ by {:e} m/s", a.max_surface);
    assert!(a.max_ray_direction < 1e-4 && a.max_ray_length < 1e-6, "{scene}: rays differ: {a:?}");
}

#[test]
fn ray_structs_match_the_kernels_layout() {
    let mut s = [0u32; 3];
    // SAFETY: writes 3 values.
    unsafe { cb_ray_layout_sizes(s.as_mut_ptr()) };
    assert_eq!(s[0] as usize, std::mem::size_of::<clothbench::cuda::bvh::RayParams>());
    assert_eq!(s[1] as usize, std::mem::size_of::<clothbench::cuda::bvh::Box3>());
    assert_eq!(s[2] as usize, 4 * clothbench::cuda::bvh::NODE_FLOATS);
}

/// The scenes t3's GPU tests judge it on, at their contact steps (drop-sphere
/// from step 188, occlusion 60, moving-body 414 with the body's velocity,
/// human-walk's skirt on the walking body from step 20, a sixth of its
/// contacts vertices the legs carried inside: there t3 in lockstep
/// parts from the reference beyond rounding on the GPU, and this says the
/// detection given the host's body is not where).
#[test]
fn t3_detection_agrees_with_the_reference_on_the_judged_scenes() {
    for (scene, first, last, every) in [("drop-sphere", 180, 320, 7), ("occlusion", 50, 260, 7), ("moving-body", 400, 560, 8), ("human-walk", 20, 300, 10)] {
        assert_agrees(scene, &agreement_over(scene, first, last, every), 0.02);
    }
}

/// Cloth-cloth: self-fold folds onto itself; the header's cloth BVH is
/// built over the positions detection sees, as the device's is refit to them.
#[test]
fn t3_detection_finds_the_cloth_cloth_contacts_the_reference_finds() {
    let a = agreement_over("self-fold", 200, 1400, 25);
    assert!(a.cloth > 0, "no cloth-cloth contact: {a:?}");
    assert_agrees("self-fold", &a, 0.02);
}

/// Vertices already inside the body go to the nearest surface of the part
/// they are in: drop-sphere's sphere and the mannequin's parts (occlusion).
#[test]
fn t3_recovers_vertices_inside_the_body_as_the_reference_does() {
    for scene in ["drop-sphere", "occlusion"] {
        let model = Model::build(&load(scene)).unwrap();
        let control = control_at(&model, 0);
        let body = control.body_pose().unwrap();
        // Every body triangle's centroid pushed 2 mm inside along its
        // normal (a face nearest, no tie between neighbours), and a cloth
        // of those points.
        let c = body.mesh.bounds().center();
        let mut x: Vec<DVec3> = body
            .mesh
            .triangles
            .iter()
            .map(|t| {
                let [a, b, d] = t.map(|i| body.mesh.positions[i as usize]);
                (a + b + d) / 3.0 - (b - a).cross(d - a).normalize_or_zero() * 0.002
            })
            .collect();
        x.truncate(model.vertex_count());
        while x.len() < model.vertex_count() {
            x.push(c + DVec3::new(0.0, 10.0, 0.0));
        }
        let v = vec![DVec3::new(0.0, -0.3, 0.0); x.len()];
        let mut a = Agreement::default();
        compare(&model, &control, &x, &v, &mut a);
        assert!(a.inside > 10, "{scene}: only {} inside recoveries: {a:?}", a.inside);
        assert_agrees(scene, &a, 0.02);
    }
}

extern "C" {
    fn cb_bvh_refit_areas(a: *const f32, b: *const f32, tris: *const u32, n_tris: i32, out: *mut f64);
}

/// Internal-node areas (m²) of the tree built on `a` and refit to `b`, and
/// of a tree built on `b`.
fn refit_areas(model: &Model, a: &[DVec3], b: &[DVec3]) -> [f64; 2] {
    let tris: Vec<u32> = model.triangles.iter().flatten().copied().collect();
    let (fa, fb) = (f3(a), f3(b));
    let mut out = [0f64; 2];
    // SAFETY: a and b hold 3 floats per vertex the triangles index; out 2 values.
    unsafe { cb_bvh_refit_areas(fa.as_ptr(), fb.as_ptr(), tris.as_ptr(), model.triangles.len() as i32, out.as_mut_ptr()) };
    out
}

/// t3's rebuild rule (t3::REBUILD_RATIO on the internal-node area) measured
/// on the CPU with the device's build and refit: on self-fold the cloth tree
/// built at rest and refit every step stays about as good as a fresh build
/// and the rule never fires, while a motion that tears neighbours apart
/// (half the sheet moved 1 m up) degrades the refit tree and trips it.
#[test]
fn the_cloth_bvh_rebuild_rule_keeps_a_folding_cloth_and_rebuilds_a_torn_one() {
    let model = Model::build(&load("self-fold")).unwrap();
    let mut cpu = clothbench::cpu::CpuTechnique::new(&model, CollisionMethod::Rays);
    let rest = model.rest_positions.clone();
    let a0 = refit_areas(&model, &rest, &rest)[0];
    let mut s = model.initial_state();
    let mut next = s.clone();
    let (mut worst_rule, mut worst_fresh): (f64, f64) = (0.0, 0.0);
    let mut trace = Vec::new();
    for k in 0..1500u64 {
        if k % clothbench::cuda_rays::CHECK_EVERY == 0 {
            let r = refit_areas(&model, &rest, &s.x);
            worst_rule = worst_rule.max(r[0] / a0);
            worst_fresh = worst_fresh.max(r[0] / r[1]);
            trace.push(format!("{k}: {:.3} ({:.3} of a fresh build)", r[0] / a0, r[0] / r[1]));
        }
        step_from(&mut cpu, &model, &s, &mut next, &control_at(&model, k), &mut Contacts::default()).unwrap();
        std::mem::swap(&mut s, &mut next);
    }
    eprintln!("self-fold: refit tree's internal-node area over that after the build, every {} steps: {}", clothbench::cuda_rays::CHECK_EVERY, trace.join(", "));
    assert!(worst_rule < clothbench::cuda_rays::REBUILD_RATIO, "a folding cloth would be rebuilt: ratio {worst_rule:.3}");
    assert!(worst_fresh < 1.1, "the refit tree of a folding cloth is {worst_fresh:.3}x a fresh build's area");
    let mid = 0.5 * (rest.iter().map(|p| p.x).fold(f64::MAX, f64::min) + rest.iter().map(|p| p.x).fold(f64::MIN, f64::max));
    let torn: Vec<DVec3> = rest.iter().map(|p| if p.x > mid { *p + DVec3::new(0.0, 1.0, 0.0) } else { *p }).collect();
    let r = refit_areas(&model, &rest, &torn);
    eprintln!("half the sheet 1 m up: {:.3} of the area after the build, {:.3} of a fresh build", r[0] / a0, r[0] / r[1]);
    assert!(r[0] / r[1] > 1.2, "the torn sheet's refit tree is as good as a fresh build: the case tests nothing");
    assert!(r[0] / a0 > clothbench::cuda_rays::REBUILD_RATIO, "the rule keeps a degraded tree: ratio {:.3}", r[0] / a0);
}

/// A whole run of `model` with the reference's step but for detection,
/// which `detect` makes from (control, positions, velocities, normals):
/// the most edges through triangles at any checked step (every 10th), and
/// the first checked step with any (u64::MAX: none).
fn run_with_detection(model: &Model, steps: u64, detect: impl Fn(&Control, &[DVec3], &[DVec3], &[DVec3]) -> Contacts) -> (usize, u64) {
    let control = control_at(model, 0);
    let mut s = model.initial_state();
    let mut crossings = clothbench::metrics::SelfIntersections::default();
    let (mut worst, mut first) = (0, u64::MAX);
    for k in 0..steps {
        let mut p = predicted(model, &s);
        let mut normals = Vec::new();
        vertex_normals(&p.x, &model.triangles, &mut normals);
        let contacts = detect(&control, &p.x, &p.v, &normals);
        collision::respond(model, &contacts, &mut p.x, &mut p.v);
        clothbench::cpu::modify_velocities(model, &mut p.x, &mut p.v, None, model.sim.velocity_passes);
        s = p;
        if (k + 1) % 10 == 0 {
            let n = crossings.count(model, &s.x);
            worst = worst.max(n);
            if n > 0 {
                first = first.min(k + 1);
            }
        }
    }
    (worst, first)
}

/// Issue 37's t3 finding without a GPU: whole runs of self-fold where every
/// step's detection is the kernels' own f32 header (kernels/bvh/rays.cuh; the
/// rest of the step the f64 reference's), beside the same runs with the
/// reference's f64 detection. The reference itself lets the landed fold
/// through at step 465 (a vertex within the offset of a triangle other than
/// its one contact's; edges crossing edges, which no vertex ray sees), and
/// the count after is chaotic; the kernels' detection must not let it
/// through earlier, nor much more (3x the reference's worst, plus 10).
#[test]
fn self_fold_with_the_kernels_detection_passes_through_no_more_than_the_reference() {
    let model = Model::build(&load("self-fold")).unwrap();
    let steps = 1500;
    let reference = run_with_detection(&model, steps, |control, x, v, normals| reference_contacts(&model, control, x, v, normals));
    let header = run_with_detection(&model, steps, |control, x, v, normals| {
        let mut contacts = Contacts::default();
        contacts.reset(x.len());
        header_contacts(&model, control, x, v, normals).fill(&mut contacts);
        contacts
    });
    eprintln!("self-fold over {steps} steps, (most edges through triangles, first step with any): f64 reference detection {reference:?}, the kernels' f32 detection {header:?}");
    assert!(reference.1 >= 400, "the reference let the cloth through before the fold landed: {reference:?}");
    assert!(header.0 <= 3 * reference.0 + 10, "the kernels' detection let {} edges through, the reference {}", header.0, reference.0);
    assert!(header.1.saturating_add(50) >= reference.1, "the kernels' detection let the cloth through at step {}, the reference at {}", header.1, reference.1);
}

/// The reference's step with t3's detection (kernels/bvh/rays.cuh built for
/// the host) in place of its own; everything else the f64 reference's.
fn with_header_detection(model: &Model) -> Box<dyn clothbench::technique::Technique> {
    let detect: RayDetection = Box::new(|model, input, contacts| {
        let body = (!input.body.triangles.is_empty()).then_some(input.body);
        header_contacts_on(model, body, input.body_velocity, input.x, input.v, input.normals).fill(contacts)
    });
    Box::new(clothbench::cpu::CpuTechnique::new(model, CollisionMethod::Rays).with_ray_detection(detect))
}

/// Issue 46 item 4, decided on the CPU: on human-walk t3 in lockstep
/// differed from the reference beyond rounding at 4% of its contact
/// vertex-steps (H200). The reference's step with only its detection
/// replaced by t3's own header showed where: with no passes the two agreed
/// (1.5e-7 m), with the scene's 16 they differed at 330 of 74,380 contact
/// vertex-steps by up to 0.17 mm, every one a vertex inside the body whose
/// nearest point was on an edge, given to one face in f32 and the other in
/// f64: its target, offset along that face's normal, 0.36 mm apart, the
/// passes carrying it on. Recovery along the direction to the nearest point
/// (`rays::recovery_normal`) left 7, by up to 1.1e-5 m (dev machine).
#[test]
fn human_walk_with_the_kernels_detection_keeps_lockstep_with_the_reference() {
    for passes in [16, 0] {
        let mut loaded = load("human-walk");
        loaded.scene.simulation.velocity_passes = passes;
        let l = lockstep_on(&loaded, 300, CollisionMethod::Rays, with_header_detection);
        l.assert_agrees(&format!("human-walk with {passes} passes, the kernels' detection"), 0.001, 1e-4);
    }
}

/// Issue 46 item 4's moving bodies, on the CPU: t3 left the reference on
/// them (H200: the shipped moving-body ended with 91 vertices inside the
/// sphere and strain 0.203 where the reference ends with 0 and 0.173; the
/// sheet fell off the sliding sphere, mean x 0.112 m where the reference
/// rides 0.294 m). Whole runs of the reference's step with t3's own
/// detection header end as the reference does (dev machine: the sliding
/// sphere 9e-6 m from it; moving-body 1.7 cm, where the reference rounded
/// to f32, its body too, parts from itself by 7.6 cm; none inside on
/// either): the detection's arithmetic is not where t3 parts from it.
#[test]
fn moving_bodies_with_the_kernels_detection_end_as_the_reference_does() {
    use clothbench::runner::{self, NoObserver, RunOptions};
    for (loaded, steps) in [(load("moving-body"), 1500), (from_text(SLIDING_SPHERE), 1700)] {
        let model = Model::build(&loaded).unwrap();
        let run = |t: &mut dyn clothbench::technique::Technique| runner::run(&model, t, &mut NoObserver, RunOptions::new(steps)).unwrap();
        let a = run(&mut clothbench::cpu::CpuTechnique::new(&model, CollisionMethod::Rays));
        let b = run(with_header_detection(&model).as_mut());
        let floor = run(&mut F32Rounded::with_f32_body(Box::new(clothbench::cpu::CpuTechnique::new(&model, CollisionMethod::Rays))));
        let (floor_mean, _) = distances(&a.state, &floor.state);
        let mean = |x: &[DVec3]| x.iter().copied().sum::<DVec3>() / x.len() as f64;
        let (ma, mb) = (mean(&a.state.x), mean(&b.state.x));
        let (dmean, dworst) = distances(&a.state, &b.state);
        let what = format!(
            "{} after {steps} steps: the reference {} inside, strain {:.4}, mean {ma:.4}; with the kernels' detection {} inside, strain {:.4}, mean {mb:.4}; apart by mean {dmean:.2e} m, worst {dworst:.2e} m; the reference rounded to f32 to itself {floor_mean:.2e} m (its mean {:.4})",
            loaded.name,
            a.summary.penetrating,
            a.summary.max_strain,
            b.summary.penetrating,
            b.summary.max_strain,
            mean(&floor.state.x)
        );
        eprintln!("{what}");
        assert!(b.summary.stable && b.summary.penetrating <= a.summary.penetrating, "{what}");
        // moving-body is chaotic once the sphere lifts the sheet (its f32
        // floor 1.9 cm); the sliding sphere is not (7e-6 m): t3's own bound.
        assert!(dmean <= 3.0 * floor_mean + 1e-4, "{what}");
        assert!((b.summary.max_strain - a.summary.max_strain).abs() < 0.05, "{what}");
    }
}
