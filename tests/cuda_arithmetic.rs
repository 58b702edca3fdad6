//! The per-vertex arithmetic the CUDA kernels run (kernels/cloth/cloth.cuh),
//! compiled for the CPU by build.rs, against the Rust reference on the
//! shipped scenes: f32 against f64, so within f32 tolerance.
mod common;
use clothbench::collision::image::DepthNormalMaps;
use clothbench::model::{self, Model};
use common::*;
use glam::DVec3;

// kernels/host_check.cpp
extern "C" {
    fn cb_layout_sizes(out: *mut u32);
    fn cb_spring_force(xi: *const f32, xj: *const f32, rest: f32, k: f32, out: *mut f32);
    fn cb_velocity_modification(
        xi: *const f32,
        xj: *const f32,
        vi: *const f32,
        vj: *const f32,
        wi: f32,
        wj: f32,
        rest: f32,
        tau: f32,
        dt: f32,
        tether: i32,
        out: *mut f32,
    );
    fn cb_collision_response(v: *const f32, n: *const f32, mu: f32, resilience: f32, out: *mut f32);
    fn cb_bounded_seam_force(f: *const f32, v: *const f32, inv_mass: f32, kick: f32, closing_speed: f32, out: *mut f32);
    fn cb_hold_force(x: *const f32, v: *const f32, axis: *const f32, at: f32, mass: f32, rate: f32, out: *mut f32);
    fn cb_seam(x: *const f32, vp: *const std::ffi::c_void, seam_closed: *const u32, i: u32, force: *mut f32, value: *mut f32) -> i32;
    fn cb_image_contact(
        front_depth: *const f32,
        back_depth: *const f32,
        front_normal: *const u8,
        back_normal: *const u8,
        front_velocity: *const f32,
        back_velocity: *const f32,
        resolution: u32,
        view_axis: u32,
        box_min: *const f32,
        box_max: *const f32,
        p: *const f32,
        offset: f32,
        band: f32,
        normal: *mut f32,
        target: *mut f32,
        surface_velocity: *mut f32,
    ) -> i32;
}

fn f(v: DVec3) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

fn d(v: [f32; 3]) -> DVec3 {
    DVec3::new(v[0] as f64, v[1] as f64, v[2] as f64)
}

/// |a - b| within f32 rounding of quantities of size `scale`.
fn close(a: DVec3, b: DVec3, scale: f64, what: &str) {
    let tol = 2e-5 * scale.max(1e-6);
    assert!((a - b).length() <= tol, "{what}: CUDA header {b:?} vs reference {a:?} (tolerance {tol:e})");
}

const SCENES: &[&str] = &["hang", "drop-sphere", "occlusion", "moving-body", "skirt", "stiff"];

#[test]
fn spring_forces_match_the_reference_on_the_shipped_scenes() {
    let mut r = Lcg(7);
    for scene in SCENES {
        let m = Model::build(&load(scene)).unwrap();
        let s = m.initial_state();
        for sp in &m.springs {
            // Stretched or compressed by up to 20%, so the force is not zero.
            let xi = s.x[sp.i as usize];
            let xj = xi + (s.x[sp.j as usize] - xi) * (1.0 + 0.2 * r.next());
            let (xi32, xj32) = (f(xi), f(xj));
            let mut out = [0f32; 3];
            // SAFETY: the pointers are to live arrays of three floats.
            unsafe { cb_spring_force(xi32.as_ptr(), xj32.as_ptr(), sp.rest as f32, sp.k as f32, out.as_mut_ptr()) };
            let reference = model::spring_force(d(xi32), d(xj32), sp.rest as f32 as f64, sp.k as f32 as f64);
            close(reference, d(out), sp.k * sp.rest, &format!("{scene}: spring ({}, {})", sp.i, sp.j));
        }
    }
}

#[test]
fn velocity_modification_matches_the_reference() {
    let mut r = Lcg(11);
    let (tau, dt) = (0.1, 1e-3);
    for k in 0..2000 {
        let xi = DVec3::new(r.next(), r.next(), r.next()) * 0.1;
        let xj = xi + DVec3::new(r.next(), r.next(), r.next()).normalize() * 0.02;
        let (vi, vj) = (DVec3::new(r.next(), r.next(), r.next()), DVec3::new(r.next(), r.next(), r.next()) * 3.0);
        let (wi, wj) = (if k % 7 == 0 { 0.0 } else { 1.0 + r.next().abs() }, 1.0 + r.next().abs());
        let rest = 0.015;
        let tether = k % 3 == 0;
        let (a, b, c, e) = (f(xi), f(xj), f(vi), f(vj));
        let mut out = [0f32; 3];
        // SAFETY: live arrays of three floats.
        unsafe {
            cb_velocity_modification(
                a.as_ptr(),
                b.as_ptr(),
                c.as_ptr(),
                e.as_ptr(),
                wi as f32,
                wj as f32,
                rest as f32,
                tau as f32,
                dt as f32,
                tether as i32,
                out.as_mut_ptr(),
            )
        };
        let (xi, xj, vi, vj) = (d(a), d(b), d(c), d(e));
        let reference = if tether {
            model::tether_modification(xi, xj, vi, vj, wi as f32 as f64, wj as f32 as f64, rest as f32 as f64, tau as f32 as f64, dt as f32 as f64)
        } else {
            model::velocity_modification(xi, xj, vi, vj, wi as f32 as f64, wj as f32 as f64, rest as f32 as f64, tau as f32 as f64, dt as f32 as f64)
        };
        // Velocity changes of up to |Δx|/dt: relative f32 tolerance of that.
        close(reference, d(out), 0.05 / dt, &format!("case {k} (tether {tether})"));
    }
}

/// A Jacobi pass's per-vertex correction (kernels/cloth/cloth.cuh,
/// jacobi_correction, every colour class's link of the vertex) against the
/// reference's pass (cpu::velocity_modification_jacobi) on hang (tethers)
/// and the T-shirt (a pattern's colouring), their springs stretched past
/// the limit all over.
#[test]
fn jacobi_corrections_match_the_reference_pass() {
    let mut r = Lcg(45);
    for name in ["hang", "tshirt"] {
        let mut scene = load(name);
        scene.scene.simulation.velocity_modification = clothbench::scene::VelocityModification::Jacobi;
        let m = Model::build(&scene).unwrap();
        let layout = clothbench::gpu::layout::ClothLayout::build(&m).unwrap();
        let x: Vec<DVec3> = m.initial_state().x.iter().map(|p| d(f(*p + DVec3::new(r.next(), r.next(), r.next()) * 0.006))).collect();
        let v: Vec<DVec3> = (0..x.len()).map(|_| d(f(DVec3::new(r.next(), r.next(), r.next())))).collect();
        let (mut xr, mut vr) = (x.clone(), v.clone());
        assert!(clothbench::cpu::velocity_modification_jacobi(&m, &mut xr, &mut vr), "{name}: nothing to correct");
        let x4 = clothbench::gpu::layout::positions(&x, &m);
        let v4: Vec<[f32; 4]> = v.iter().map(|p| [p.x as f32, p.y as f32, p.z as f32, 0.0]).collect();
        let (tau, dt) = (m.sim.tau as f32, m.sim.dt as f32);
        let mut corrected = 0;
        for i in 0..x.len() {
            let out = host_kernels::jacobi_correction(&x4, &v4, &layout.limit_links, m.limit_classes(), i, tau, dt, dt);
            corrected += (out != [0.0; 3]) as usize;
            close(vr[i] - v[i], d(out), 0.05 / m.sim.dt, &format!("{name}: vertex {i}"));
        }
        assert!(corrected > x.len() / 4, "{name}: only {corrected} of {} vertices corrected", x.len());
    }
}

/// The open seam's bounded pull (kernels/cloth/cloth.cuh) against the reference,
/// over pulls from far below to far above the bound and vertices moving with
/// and against them (some already faster than the bound: no pull at all).
#[test]
fn bounded_seam_forces_match_the_reference() {
    let mut r = Lcg(13);
    let mut bounded = 0;
    for k in 0..2000 {
        let force = DVec3::new(r.next(), r.next(), r.next()) * 10f64.powf(3.0 * r.next());
        let v = DVec3::new(r.next(), r.next(), r.next()) * 2.0;
        let (inv_mass, kick, speed) = (1e3 * (1.0 + r.next().abs()), 3e-4, 1.0);
        let (f32_, v32) = (f(force), f(v));
        let mut out = [0f32; 3];
        // SAFETY: live arrays of three floats.
        unsafe { cb_bounded_seam_force(f32_.as_ptr(), v32.as_ptr(), inv_mass as f32, kick as f32, speed as f32, out.as_mut_ptr()) };
        let reference = model::vertex_update::bounded_seam_force(d(f32_), d(v32), inv_mass as f32 as f64, kick as f32 as f64, speed as f32 as f64);
        bounded += ((reference - d(f32_)).length() > 1e-9) as usize;
        close(reference, d(out), force.length().max(1.0), &format!("bounded seam force {k}"));
    }
    assert!(bounded > 200 && bounded < 1800, "{bounded} of 2000 pulls bounded: both sides of the bound must be exercised");
}

/// A held vertex's spring (GarmentCode's attachment) on positions about a
/// metre out, a few millimetres off their hold, moving either way along
/// and across the axis; released (rate 0) it is no force.
#[test]
fn hold_forces_match_the_reference() {
    let mut r = Lcg(49);
    for k in 0..2000 {
        let axis = DVec3::new(r.next(), r.next(), r.next()).normalize();
        let x = DVec3::new(r.next(), 1.0 + r.next(), r.next());
        let at = axis.dot(x) + 0.005 * r.next();
        let v = DVec3::new(r.next(), r.next(), r.next()) * 0.5;
        let (mass, rate) = (5e-5 * (1.0 + r.next().abs()), if k % 10 == 0 { 0.0 } else { 300.0 });
        let (x32, v32, a32) = (f(x), f(v), f(axis));
        let mut out = [0f32; 3];
        // SAFETY: live arrays of three floats.
        unsafe { cb_hold_force(x32.as_ptr(), v32.as_ptr(), a32.as_ptr(), at as f32, mass as f32, rate as f32, out.as_mut_ptr()) };
        let reference = model::vertex_update::hold_force(d(x32), d(v32), d(a32), at as f32 as f64, mass as f32 as f64, rate as f32 as f64);
        if rate == 0.0 {
            assert_eq!(d(out), DVec3::ZERO, "released {k}");
        }
        // The coordinate along the axis, about a metre, rounds to 1e-7 m in f32: m ω² times that, within 2e-5 of this scale.
        close(reference, d(out), reference.length() + mass * rate * rate * 1e-2, &format!("hold force {k}"));
    }
}

#[test]
fn collision_responses_match_the_reference() {
    let mut r = Lcg(3);
    for k in 0..2000 {
        let v = DVec3::new(r.next(), r.next(), r.next()) * 4.0;
        let n = DVec3::new(r.next(), r.next(), r.next()).normalize();
        let (mu, cr) = (r.next().abs(), 0.5 * r.next().abs());
        let (v32, n32) = (f(v), f(n));
        let mut out = [0f32; 3];
        // SAFETY: live arrays of three floats.
        unsafe { cb_collision_response(v32.as_ptr(), n32.as_ptr(), mu as f32, cr as f32, out.as_mut_ptr()) };
        let reference = model::collision_response(d(v32), d(n32), mu as f32 as f64, cr as f32 as f64);
        close(reference, d(out), 4.0, &format!("response {k}"));
    }
}

/// Two grid strips sewn side to side, 13 vertices to 11: pairs and slides.
fn unequal() -> String {
    let seam = "[[seam]]\na = { cloth = \"a\", edge = \"j0\" }\nb = { cloth = \"b\", edge = \"j_max\" }\nmatch_vertices = false\n";
    let (a, b) = (grid_strip("a", [13, 3], 0.025, [0.0, 0.0, 0.0]), grid_strip("b", [11, 3], 0.036, [0.0, -0.1, 0.0]));
    format!("description = \"two strips sewn 13 vertices to 11\"\n[simulation]\ndt = 0.001\nsteps = 10\n{a}{b}{seam}")
}

/// The seams' force, closed value and closing test (kernels/cloth/cloth.cuh) on
/// the T-shirt's weld groups (junctions of three and four), the skirt's
/// (pinned ends) and a strip sewn 13 to 11 (slides), against the reference,
/// at positions pulled part-way together so that some groups close and some do not.
#[test]
fn seam_forces_values_and_closing_match_the_reference_on_junctions_and_slides() {
    let mut r = Lcg(5);
    let scenes = [load("tshirt"), load("skirt"), from_text(&unequal())];
    for scene in &scenes {
        let m = Model::build(scene).unwrap();
        assert!(!m.weld_groups.is_empty());
        let layout = clothbench::gpu::layout::ClothLayout::build(&m).unwrap();
        let mut x = m.initial_state().x;
        for g in &m.weld_groups {
            let centre = g.mean(&x, &m.mass, &m.inv_mass);
            let pull = if r.next() > 0.0 { 1.0 - 1e-4 } else { 0.5 };
            for &v in &g.members {
                x[v as usize] = x[v as usize].lerp(centre, pull);
            }
        }
        let x: Vec<DVec3> = x.iter().map(|p| d(f(*p))).collect();
        let closed = vec![false; m.seams.len() + m.seam_slides.len()];
        let mut force = vec![DVec3::ZERO; x.len()];
        // A kick of 0 s bounds nothing: the raw pull, as cb_seam's seam_force
        // (the bound on its own: bounded_seam_forces_match_the_reference).
        let v = vec![DVec3::ZERO; x.len()];
        clothbench::cpu::add_seam_forces(&m, &closed, &x, &v, 0.0, &mut force);
        let x4 = clothbench::gpu::layout::positions(&x, &m);
        let flags = vec![0u32; x.len()];
        let check = |v: u32, value: DVec3, closes: bool| {
            let (mut fo, mut va) = ([0f32; 3], [0f32; 3]);
            // SAFETY: x4, the params and the flags hold one entry per vertex; v is a vertex.
            let c = unsafe { cb_seam(x4.as_ptr().cast(), layout.vertex_params.as_ptr().cast(), flags.as_ptr(), v, fo.as_mut_ptr(), va.as_mut_ptr()) };
            close(force[v as usize], d(fo), 1.0, &format!("{}: seam force on {v}", m.scene.name));
            close(value, d(va), 1.0, &format!("{}: seam value of {v}", m.scene.name));
            assert_eq!(c == 1, closes, "{}: vertex {v} closes", m.scene.name);
        };
        let mut closing = 0;
        for g in &m.weld_groups {
            let (value, closes) = (g.mean(&x, &m.mass, &m.inv_mass), g.within_tolerance(&x));
            closing += closes as usize;
            g.members.iter().for_each(|&v| check(v, value, closes));
        }
        assert!(closing > 0 && closing < m.weld_groups.len(), "{}: {closing} of {} groups close", m.scene.name, m.weld_groups.len());
        // A slide closes near its target, or once both its segment's ends weld.
        let welds = |v: u32| m.weld_groups[m.weld_group_of[v as usize] as usize].within_tolerance(&x);
        for sl in &m.seam_slides {
            check(sl.vertex, sl.target(&x), (sl.target(&x) - x[sl.vertex as usize]).length() < sl.tolerance || (welds(sl.a) && welds(sl.b)));
        }
        if m.scene.name == "test" {
            assert_eq!(m.seam_slides.len(), 2);
        }
    }
    // The T-shirt's seams meet: some of its groups are junctions.
    let tshirt = Model::build(&scenes[0]).unwrap();
    assert!(tshirt.weld_groups.iter().any(|g| g.members.len() > 2));
}

/// Regression (issue 46): a slide whose segment end is in no weld group (a
/// vertex of no seam, or a slide itself) made the device walk a ring from
/// `seam_b = -1` (vertex 0xFFFFFFFF) or from a slide's segment end; the
/// reference's `welded()` says such an end is not welded. Here, with every
/// weld group within its tolerance, each slide closes on the device exactly
/// when the reference's close_seams closes it.
#[test]
fn a_slide_end_in_no_weld_group_is_not_welded_as_on_the_reference() {
    let mut m = Model::build(&from_text(&unequal())).unwrap();
    assert_eq!(m.seam_slides.len(), 2);
    let free = (0..m.vertex_count() as u32).find(|&v| m.weld_group_of[v as usize] == u32::MAX && m.seam_slides.iter().all(|s| s.vertex != v)).unwrap();
    // Slide 0's start: a vertex of no seam; slide 1's end: slide 0's vertex.
    m.seam_slides[0].a = free;
    m.seam_slides[1].b = m.seam_slides[0].vertex;
    let layout = clothbench::gpu::layout::ClothLayout::build(&m).unwrap();
    let mut x = m.initial_state().x;
    for g in &m.weld_groups {
        let centre = g.mean(&x, &m.mass, &m.inv_mass);
        g.members.iter().for_each(|&v| x[v as usize] = centre);
    }
    let x: Vec<DVec3> = x.iter().map(|p| d(f(*p))).collect();
    let mut closed = vec![false; m.seams.len() + m.seam_slides.len()];
    clothbench::cpu::close_seams(&m, &mut x.clone(), &mut vec![DVec3::ZERO; x.len()], &mut closed);
    let x4 = clothbench::gpu::layout::positions(&x, &m);
    let flags = vec![0u32; x.len()];
    for (k, sl) in m.seam_slides.iter().enumerate() {
        let (mut fo, mut va) = ([0f32; 3], [0f32; 3]);
        // SAFETY: x4, the params and the flags hold one entry per vertex; the slide's vertex is one.
        let c = unsafe { cb_seam(x4.as_ptr().cast(), layout.vertex_params.as_ptr().cast(), flags.as_ptr(), sl.vertex, fo.as_mut_ptr(), va.as_mut_ptr()) };
        assert!(!closed[m.slide_flag(k)], "slide {k} is not near its target, and one of its ends is in no group: the reference keeps it open");
        assert_eq!(c == 1, closed[m.slide_flag(k)], "slide {k}: the device closes it as the reference does");
    }
}

/// Regression (issue 46): a vertex slid in two seams kept only its last
/// slide on the device; the layout now refuses a model with two seam
/// constraints on one vertex, naming it (Seams::build makes none).
#[test]
fn the_gpu_layout_refuses_a_vertex_in_two_seam_constraints() {
    let mut m = Model::build(&from_text(&unequal())).unwrap();
    let mut twice = m.seam_slides[0];
    twice.a = m.seam_slides[0].b;
    m.seam_slides.push(twice);
    let err = clothbench::gpu::layout::ClothLayout::build(&m).err().expect("refused");
    assert!(err.contains(&format!("vertex {}", twice.vertex)) && err.contains("two seam constraints"), "{err}");
}

/// Image-space detection on the maps the CPU rasterises for each scene's
/// body, at random points of the camera box and just inside and outside the
/// body's surface, against DepthNormalMaps::test; the moving body's with
/// its velocity maps (the surface velocity each contact carries).
#[test]
fn image_contacts_match_the_reference_maps_test() {
    let mut r = Lcg(5);
    for scene in ["drop-sphere", "occlusion", "moving-body"] {
        let m = Model::build(&load(scene)).unwrap();
        let t0 = if m.body.is_static() { 0.0 } else { 0.4 };
        let body = m.body.at(t0 + m.sim.dt);
        let velocity = (!m.body.is_static()).then(|| clothbench::technique::body_velocity_over(&m, &m.body.at(t0), &body, t0).per_vertex(&body.mesh));
        let bounds = clothbench::collision::image::camera_box(&body, m.collision.offset);
        let maps = DepthNormalMaps::render_moving(&body.mesh, velocity.as_deref(), bounds, m.view_axis, m.collision.map_resolution);
        assert_eq!(maps.front_velocity.is_empty(), m.body.is_static());
        // The device's velocity planes: 4 floats a texel.
        let plane = |v: &[[f32; 3]]| v.iter().flat_map(|u| [u[0], u[1], u[2], 0.0]).collect::<Vec<f32>>();
        let (front_velocity, back_velocity) = (plane(&maps.front_velocity), plane(&maps.back_velocity));
        let velocity_ptr = |p: &Vec<f32>| if p.is_empty() { std::ptr::null() } else { p.as_ptr() };
        let mut moving_hits = 0;
        let (lo, hi) = (f(maps.bounds.min), f(maps.bounds.max));
        let (mut hits, mut agree, mut edge) = (0, 0, 0);
        let mut points: Vec<DVec3> = (0..3000)
            .map(|_| {
                let t = DVec3::new(r.next(), r.next(), r.next()) * 0.5 + DVec3::splat(0.5);
                maps.bounds.min + (maps.bounds.max - maps.bounds.min) * t
            })
            .collect();
        // Jittered: a mesh's symmetric vertex rings lie exactly midway
        // between its front and back surfaces, a tie rounding decides.
        for (p, n) in body.mesh.positions.iter().zip(&body.mesh.normals) {
            let jitter = DVec3::new(r.next(), r.next(), r.next()) * 1e-3;
            points.push(*p - *n * 0.005 + jitter);
            points.push(*p + *n * 0.005 + jitter);
            // Within the offset outside: in contact by the within-offset test only.
            points.push(*p + *n * (0.5 * m.collision.offset) + jitter);
        }
        let n = points.len();
        // The paper's inside test and the within-offset one (clothbench::scene::ImageContactTest).
        let within = clothbench::scene::ImageContactTest::WithinOffset.band(m.collision.offset) as f32;
        let mut outside_hits = 0;
        for (x, band) in points.iter().map(|x| (x, 0.0f32)).chain(points.iter().map(|x| (x, within))) {
            {
                let p = f(*x);
                let (mut normal, mut target, mut surface) = ([0f32; 3], [0f32; 3], [0f32; 3]);
                // SAFETY: the map pointers cover resolution² texels each (4 bytes per normal
                // texel, 4 floats per velocity texel, or null), the others three floats.
                let hit = unsafe {
                    cb_image_contact(
                        maps.front_depth.as_ptr(),
                        maps.back_depth.as_ptr(),
                        maps.front_normal.as_ptr() as *const u8,
                        maps.back_normal.as_ptr() as *const u8,
                        velocity_ptr(&front_velocity),
                        velocity_ptr(&back_velocity),
                        maps.resolution,
                        maps.view_axis as u32,
                        lo.as_ptr(),
                        hi.as_ptr(),
                        p.as_ptr(),
                        m.collision.offset as f32,
                        band,
                        normal.as_mut_ptr(),
                        target.as_mut_ptr(),
                        surface.as_mut_ptr(),
                    )
                } == 1;
                let reference = maps.test(d(p), m.collision.offset as f32 as f64, band as f64);
                outside_hits += (band > 0.0 && reference.is_some() && maps.test(d(p), m.collision.offset as f32 as f64, 0.0).is_none()) as usize;
                match (hit, reference) {
                    (true, Some(c)) => {
                        hits += 1;
                        // Midway between front and back surfaces the nearer one is a rounding decision.
                        let midway = (c.normal - d(normal)).length() > 1e-3;
                        if midway {
                            edge += 1;
                        } else {
                            close(c.normal, d(normal), 1.0, &format!("{scene}: normal at {p:?}"));
                            close(c.target, d(target), 1.0, &format!("{scene}: target at {p:?}"));
                            close(c.surface_velocity, d(surface), 1.0, &format!("{scene}: surface velocity at {p:?}"));
                            moving_hits += (c.surface_velocity != DVec3::ZERO) as usize;
                            agree += 1;
                        }
                    }
                    (false, None) => agree += 1,
                    // A point within f32 rounding of a pixel or depth edge may fall either way.
                    _ => edge += 1,
                }
            }
        }
        assert!(hits > n / 20, "{scene}: only {hits} of {n} points inside: the test did not exercise contacts");
        assert!(m.body.is_static() || moving_hits > hits / 2, "{scene}: {moving_hits} of {hits} contacts carry the body's velocity");
        assert!(edge * 500 <= 2 * n, "{scene}: {edge} of {} tests decided differently (more than rounding edges)", 2 * n);
        assert_eq!(agree + edge, 2 * n);
        assert!(outside_hits > n / 100, "{scene}: only {outside_hits} contacts outside the body: the within-offset test was not exercised");
    }
}

/// The structs the host fills have the kernels' layout (sizes and offsets
/// as the C++ compiler lays out kernels/cloth/cloth.cuh).
#[test]
fn host_structs_have_the_kernels_layout() {
    let mut c = [0u32; 8];
    // SAFETY: cb_layout_sizes writes eight u32s.
    unsafe { cb_layout_sizes(c.as_mut_ptr()) };
    use clothbench::cuda::{MapParams, StepParams};
    use clothbench::gpu::layout::{LimitLink, Link, VertexParams};
    use std::mem::{offset_of, size_of};
    assert_eq!(c[0] as usize, size_of::<StepParams>(), "StepParams");
    assert_eq!(c[1] as usize, size_of::<MapParams>(), "MapParams");
    assert_eq!(c[2] as usize, size_of::<VertexParams>(), "VertexParams");
    assert_eq!(c[3] as usize, size_of::<Link>(), "Link");
    assert_eq!(c[4] as usize, size_of::<LimitLink>(), "LimitLink");
    assert_eq!(c[5] as usize, offset_of!(StepParams, n));
    assert_eq!(c[6] as usize, offset_of!(MapParams, box_max));
    assert_eq!(c[7] as usize, offset_of!(MapParams, front_velocity));
}

extern "C" {
    fn cb_skin_vertex(rest: *const f32, influences: *const u32, joints: *const f32, out: *mut f32);
}

/// t3's skinning of the walking body (kernels/bvh/skin.cuh, run by bvh.cu's
/// skin_body) against the f64 reference, mid-stride: every vertex within f32 rounding.
#[test]
fn cuda_skinning_matches_the_reference_on_the_walking_body() {
    let model = Model::build(&load("human-walk")).unwrap();
    let h = model.body.human.as_ref().unwrap();
    let pose = model.body.at(0.4);
    let joints = clothbench::body::skin::gpu_joint_matrices(&pose.joint_transforms);
    let influences = h.rig.gpu_influences();
    let mut worst = 0f64;
    let mut moved = 0f64;
    for (v, rest) in h.rest.positions.iter().enumerate() {
        let r = [rest.x as f32, rest.y as f32, rest.z as f32];
        let mut out = [0f32; 3];
        // SAFETY: r and out hold 3 floats, influences 16 words for vertex v,
        // joints 12 floats for each joint index they name.
        unsafe { cb_skin_vertex(r.as_ptr(), influences[16 * v..].as_ptr(), joints.as_ptr(), out.as_mut_ptr()) };
        let got = DVec3::new(out[0] as f64, out[1] as f64, out[2] as f64);
        worst = worst.max((got - pose.mesh.positions[v]).length());
        moved = moved.max((pose.mesh.positions[v] - *rest).length());
    }
    assert!(moved > 0.05, "the walk should move the body ({moved} m at most)");
    assert!(worst < 2e-6, "CUDA skinning differs from the reference by {worst} m");
}
