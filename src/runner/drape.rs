//! Judging a drape as GarmentCode's simulator judges it (its sim props,
//! assets/Sim_props/default_sim_props.yaml: `static_threshold` 0.03,
//! `non_static_percent` 1.5, `max_body_collisions` 35,
//! `max_self_collisions` 300): a run to rest stops once under 1.5% of the
//! cloth's vertices move faster than 0.03 m/s, after a minimum time; the
//! drape failed if it never came to rest or ends with more than 35 vertices
//! inside the body or more than 300 self-intersections; and, ours, if a
//! seam is still open at the end (a garment at rest with a gap in it is
//! not dressed, whatever else holds).

use crate::model::{Model, State};
use serde::Serialize;

/// When a run counts as at rest.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RestCriterion {
    /// A vertex faster than this is moving, m/s.
    pub speed: f64,
    /// At rest once fewer than this share of the vertices move.
    pub moving_share: f64,
    /// Not before this simulated time, s.
    pub min_time: f64,
}

/// GarmentCode's thresholds for a failed drape.
pub const MAX_BODY_COLLISIONS: usize = 35;
pub const MAX_SELF_INTERSECTIONS: usize = 300;

impl RestCriterion {
    /// GarmentCode's criterion, checked from `min_time` on (s).
    pub fn garmentcode(min_time: f64) -> Self {
        Self { speed: 0.03, moving_share: 0.015, min_time }
    }

    /// Whether `state` is at rest (a Verlet state's half-step velocities
    /// are as good a measure of motion as any).
    pub fn is_static(&self, model: &Model, state: &State) -> bool {
        let moving = state.v.iter().filter(|v| v.length() > self.speed).count();
        state.time + 0.5 * model.sim.dt >= self.min_time && (moving as f64) < self.moving_share * state.v.len() as f64
    }
}

/// The drape's verdict, beside the run's own measures.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Drape {
    /// It came to rest before the step limit.
    pub converged: bool,
    /// The step and simulated time it came to rest at (the last step when it did not).
    pub step: u64,
    pub time_s: f64,
    /// Wall time per simulated step, s: the steps alone.
    pub wall_s_per_step: f64,
    /// Wall time of the whole run, s: the steps and the judged steps (read
    /// back, ground truth, self-intersections, on the host), which on a GPU
    /// technique can cost more than the steps.
    pub wall_s: f64,
    /// Cloth vertices inside the body at the end (GarmentCode's body collisions).
    pub body_collisions: usize,
    /// Cloth edges through cloth triangles at the end.
    pub self_intersections: usize,
    /// Seam constraints (pairs and slides) still open at the end.
    pub seams_open: usize,
    /// Not converged, or past a threshold.
    pub failed: bool,
    /// Why it failed, one line each.
    pub reasons: Vec<String>,
}

impl Drape {
    /// `blown_up`: the step a numerical blow-up stopped the run at, if one
    /// did (the reason then, not "not at rest": the state is the last sound
    /// one). The seams still open are the state's.
    /// `wall_s`: the steps' wall time; `run_wall_s`: the whole run's.
    pub fn judge(
        converged: bool,
        blown_up: Option<u64>,
        state: &State,
        wall_s: f64,
        run_wall_s: f64,
        body_collisions: usize,
        self_intersections: usize,
    ) -> Self {
        let seams_open = state.seam_closed.iter().filter(|c| !**c).count();
        let mut reasons = Vec::new();
        match blown_up {
            Some(step) => reasons.push(format!("blew up at step {step} (the run's error says where)")),
            None if !converged => reasons.push("not at rest by the last step".to_string()),
            None => {}
        }
        if body_collisions > MAX_BODY_COLLISIONS {
            reasons.push(format!("{body_collisions} vertices inside the body (more than {MAX_BODY_COLLISIONS})"));
        }
        if self_intersections > MAX_SELF_INTERSECTIONS {
            reasons.push(format!("{self_intersections} self-intersections (more than {MAX_SELF_INTERSECTIONS})"));
        }
        if seams_open > 0 {
            reasons.push(format!("{seams_open} seam constraints still open"));
        }
        Drape {
            converged,
            step: state.step,
            time_s: state.time,
            wall_s_per_step: if state.step > 0 { wall_s / state.step as f64 } else { 0.0 },
            wall_s: run_wall_s,
            body_collisions,
            self_intersections,
            seams_open,
            failed: !reasons.is_empty(),
            reasons,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_drape_fails_past_garmentcode_s_thresholds_and_not_at_them() {
        let state = State { x: Vec::new(), v: Vec::new(), time: 1.0, step: 1000, seam_closed: Vec::new() };
        assert!(!Drape::judge(true, None, &state, 2.0, 3.0, MAX_BODY_COLLISIONS, MAX_SELF_INTERSECTIONS).failed);
        let d = Drape::judge(true, None, &state, 2.0, 3.0, MAX_BODY_COLLISIONS + 1, 0);
        assert!(d.failed && d.reasons[0].contains("36 vertices inside the body"), "{d:?}");
        let d = Drape::judge(false, None, &state, 2.0, 3.0, 0, MAX_SELF_INTERSECTIONS + 1);
        assert_eq!(d.reasons.len(), 2, "{d:?}");
        assert!((d.wall_s_per_step - 0.002).abs() < 1e-12);
    }

    /// GarmentCode's own judge does not look at seams: one at rest with 90
    /// pairs open passed it. Ours fails it.
    #[test]
    fn a_drape_at_rest_with_a_seam_open_fails() {
        let state = State { x: Vec::new(), v: Vec::new(), time: 1.0, step: 1000, seam_closed: vec![false; 90] };
        let d = Drape::judge(true, None, &state, 2.0, 3.0, 0, 0);
        assert!(d.failed && d.reasons == ["90 seam constraints still open"], "{d:?}");
    }

    /// Regression (issue 44): a sampled design that blew up at step 10 on t3
    /// was reported "not at rest by the last step; 379 seam constraints
    /// still open", as if it had run to its end.
    #[test]
    fn a_drape_that_blew_up_says_so_not_that_it_never_came_to_rest() {
        let state = State { x: Vec::new(), v: Vec::new(), time: 0.0, step: 0, seam_closed: vec![false; 379] };
        let d = Drape::judge(false, Some(10), &state, 0.0, 0.0, 0, 0);
        assert!(d.failed && d.reasons[0].starts_with("blew up at step 10") && !d.reasons.iter().any(|r| r.contains("not at rest")), "{d:?}");
    }
}
