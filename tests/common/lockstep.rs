//! Lockstep comparison of a GPU technique with the cpu reference (t1, t2, t3).
use super::load;
use clothbench::collision::Contacts;
use clothbench::model::Model;
use clothbench::scene::CollisionMethod;
use clothbench::technique::{step_from, Control, Technique};
use std::sync::Arc;

/// One step at a time from the same state: each step, t1 restarts from the
/// reference's state, so differences cannot grow and each step's contacts
/// are judged on their own.
#[derive(Debug)]
pub struct Lockstep {
    /// Largest one-step difference at a vertex neither run reported in
    /// contact (forces, velocity modification, integration): position (m)
    /// and velocity (m/s).
    pub max_free: (f64, f64),
    /// Vertex-steps reported in contact by either run.
    pub contact_vertex_steps: usize,
    /// Of those, how many differ by more than `ROUNDING`: the vertex sat on
    /// an f32 rounding edge of a decision the f64 reference took the other way.
    pub contact_edge_cases: usize,
    /// Largest one-step difference at a contact vertex: position (m), velocity (m/s).
    pub max_contact: (f64, f64),
    /// Largest difference between the positions t1 says its detection saw
    /// and those the reference's detection saw, m: what t1 hands the judge
    /// must be its detection's input, not a later state.
    pub max_detected: f64,
}

/// One-step differences up to these are f32 rounding: position (m), velocity (m/s).
pub const ROUNDING: (f64, f64) = (1e-5, 1e-3);

/// One image-space technique against the cpu reference (with the
/// technique's own maps), one step at a time from the reference's state.
pub fn lockstep_of(scene: &str, steps: u64, make: impl FnOnce(&Model) -> Box<dyn Technique>) -> Lockstep {
    lockstep_with(scene, steps, CollisionMethod::Image, make)
}

/// As `lockstep_of` with the reference detecting by `method`; a moving
/// body's velocity goes to both (the ray methods respond relative to it).
pub fn lockstep_with(scene: &str, steps: u64, method: CollisionMethod, make: impl FnOnce(&Model) -> Box<dyn Technique>) -> Lockstep {
    lockstep_on(&load(scene), steps, method, make)
}

/// `lockstep_with` on a loaded scene.
pub fn lockstep_on(loaded: &clothbench::scene::LoadedScene, steps: u64, method: CollisionMethod, make: impl FnOnce(&Model) -> Box<dyn Technique>) -> Lockstep {
    let scene = loaded.name.as_str();
    let model = Model::build(loaded).unwrap();
    let mut cpu = clothbench::cpu::CpuTechnique::new(&model, method);
    let mut t1 = make(&model);
    let mut a = model.initial_state();
    let (mut na, mut nb) = (a.clone(), a.clone());
    let (mut ca, mut cb) = (Contacts::default(), Contacts::default());
    let mut out = Lockstep { max_free: (0.0, 0.0), contact_vertex_steps: 0, contact_edge_cases: 0, max_contact: (0.0, 0.0), max_detected: 0.0 };
    let max2 = |m: (f64, f64), d: (f64, f64)| (m.0.max(d.0), m.1.max(d.1));
    let moving = !model.body.is_static();
    for k in 0..steps {
        let t = (k + 1) as f64 * model.sim.dt;
        let body = model.body.is_present().then(|| Arc::new(model.body.at(if moving { t } else { 0.0 })));
        let body_velocity =
            (moving && k > 0).then(|| clothbench::technique::body_velocity(&model.body.at(t - model.sim.dt), body.as_deref().unwrap(), model.sim.dt));
        let control = Control { body: body.map(Into::into), body_moved: moving, body_velocity, record_rays: false, readback: true };
        step_from(t1.as_mut(), &model, &a, &mut nb, &control, &mut cb).unwrap();
        if let Some(maps) = &cb.maps {
            cpu.use_maps(maps.clone());
        }
        step_from(&mut cpu, &model, &a, &mut na, &control, &mut ca).unwrap();
        assert_eq!(ca.positions.len(), cb.positions.len(), "{scene}: detected positions at step {}", k + 1);
        for (p, q) in ca.positions.iter().zip(&cb.positions) {
            out.max_detected = out.max_detected.max((*p - *q).length());
        }
        for i in 0..model.vertex_count() {
            let d = ((na.x[i] - nb.x[i]).length(), (na.v[i] - nb.v[i]).length());
            if ca.body[i].or(ca.cloth[i]).is_some() || cb.body[i].or(cb.cloth[i]).is_some() {
                out.contact_vertex_steps += 1;
                out.contact_edge_cases += (d.0 > ROUNDING.0 || d.1 > ROUNDING.1) as usize;
                out.max_contact = max2(out.max_contact, d);
            } else {
                out.max_free = max2(out.max_free, d);
            }
        }
        std::mem::swap(&mut a, &mut na);
    }
    out
}

impl Lockstep {
    /// Free vertices agree to f32 rounding; contact vertices too, but for
    /// at most `edge_share` of them, none further than `push` (m).
    pub fn assert_agrees(&self, scene: &str, edge_share: f64, push: f64) {
        assert!(self.max_detected < ROUNDING.0, "{scene}: the technique's detected positions differ from the reference's by {:.3e} m", self.max_detected);
        let what = format!(
            "{scene}: free vertices differ by up to {:.3e} m, {:.3e} m/s; {} of {} contact vertex-steps differ by more than {:e} m or {:e} m/s, by up to {:.3e} m, {:.3e} m/s",
            self.max_free.0,
            self.max_free.1,
            self.contact_edge_cases,
            self.contact_vertex_steps,
            ROUNDING.0,
            ROUNDING.1,
            self.max_contact.0,
            self.max_contact.1
        );
        eprintln!("lockstep {what}");
        assert!(self.contact_vertex_steps > 0, "no contacts: {what}");
        assert!(self.max_free.0 < ROUNDING.0 && self.max_free.1 < ROUNDING.1, "{what}");
        assert!(self.contact_edge_cases as f64 <= edge_share * self.contact_vertex_steps as f64, "{what}");
        assert!(self.max_contact.0 < push, "{what}");
    }
}

/// Batched steps in lockstep: from every state of `reference`'s run from
/// `start`, each of `others` takes one batched step (`advance` of one step
/// from that state; each first takes the first step alone, which makes the
/// maps). Per other: the vertex-steps beyond ROUNDING and the largest
/// one-step differences (m, m/s).
pub fn batched_lockstep(
    model: &Model,
    start: &clothbench::model::State,
    reference: &mut dyn Technique,
    others: &mut [Box<dyn Technique>],
    steps: u64,
    control: &Control,
) -> Vec<(usize, f64, f64)> {
    use clothbench::technique::advance_from;
    for t in others.iter_mut() {
        advance_from(t.as_mut(), model, &mut start.clone(), 1, control).unwrap();
    }
    let mut s = start.clone();
    advance_from(reference, model, &mut s, 1, control).unwrap();
    let mut differ = vec![(0usize, 0.0f64, 0.0f64); others.len()];
    for _ in 1..steps {
        let mut next = s.clone();
        advance_from(reference, model, &mut next, 1, control).unwrap();
        for (t, d) in others.iter_mut().zip(&mut differ) {
            let mut b = s.clone();
            advance_from(t.as_mut(), model, &mut b, 1, control).unwrap();
            for i in 0..model.vertex_count() {
                let (dx, dv) = ((next.x[i] - b.x[i]).length(), (next.v[i] - b.v[i]).length());
                d.0 += (dx > ROUNDING.0 || dv > ROUNDING.1) as usize;
                d.1 = d.1.max(dx);
                d.2 = d.2.max(dv);
            }
        }
        s = next;
    }
    differ
}
