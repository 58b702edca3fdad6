//! The headless run loop: steps a technique, computes the ground truth and
//! metrics every step, detects blow-ups, and hands every step to an observer
//! (the recorder) without the technique knowing who listens.

mod body_feed;
pub mod drape;

use crate::body::{BodyPose, StepPose};
use crate::collision::Contacts;
use crate::metrics::{self, BlowUp, DetectionTruth, SelfIntersections};
use crate::model::{Model, State};
use crate::technique::{describe_stages, Control, Stage, StageTimes, Technique, TechniqueError};
use glam::DVec3;
use serde::Serialize;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// Scalars of one step (also the MCAP `/metrics` message, whose JSON
/// schema is derived from this type).
#[derive(Debug, Clone, Default, Serialize, PartialEq, schemars::JsonSchema)]
pub struct StepMetrics {
    pub step: u64,
    /// Simulated time at the end of the step, s.
    pub time: f64,
    /// Wall time of the technique's step, s.
    pub wall_s: f64,
    /// Vertices the method reported in contact with the body.
    pub reported: usize,
    /// Truly penetrating vertices after the response.
    pub penetrating: usize,
    /// Deepest penetration after the response, m.
    pub max_penetration_m: f64,
    pub misses: usize,
    pub false_hits: usize,
    /// Reported vertices the response left inside or moved to another side of the body.
    pub wrong_responses: usize,
    /// Largest stretch strain (ΔL/L).
    pub max_strain: f64,
    /// J.
    pub kinetic_energy: f64,
    /// J.
    pub potential_energy: f64,
    /// Cloth edges through cloth triangles (only computed with self-collision).
    pub self_intersections: Option<usize>,
    /// The ray method's collision buffer, counted (rays only).
    pub ray_hits: Option<crate::collision::RayHitCounts>,
    /// What the cloth's proximity contact did this step (`collision.self_contact`).
    pub self_contact: Option<crate::collision::proximity::SelfContactCounts>,
    /// Seam pairs not yet closed (0 without seams).
    pub seams_open: usize,
}

/// Everything one step produced, for observers.
pub struct Frame<'a> {
    pub model: &'a Model,
    pub state: &'a State,
    pub contacts: &'a Contacts,
    pub truth: &'a DetectionTruth,
    pub metrics: &'a StepMetrics,
    pub times: &'a StageTimes,
    /// The body at this step's end, when it moved this step (or on the first step).
    pub body_update: Option<&'a BodyPose>,
}

/// Receives every step of a run (recorders). Errors stop the run.
pub trait Observer {
    fn begin(&mut self, _model: &Model, _technique: &dyn Technique, _initial: &State, _body: Option<&BodyPose>) -> anyhow::Result<()> {
        Ok(())
    }
    /// Whether this step's frame is wanted (so rays are kept only then).
    fn wants(&self, _step: u64) -> bool {
        false
    }
    /// Whether this step's depth/normal maps (if it made any) should be handed over.
    fn wants_maps(&self, _step: u64) -> bool {
        false
    }
    fn step(&mut self, _frame: &Frame) -> anyhow::Result<()> {
        Ok(())
    }
    fn end(&mut self, _summary: &RunSummary) -> anyhow::Result<()> {
        Ok(())
    }
}

/// Observer that records nothing.
pub struct NoObserver;
impl Observer for NoObserver {}

#[derive(Debug, Clone, Serialize)]
pub struct MsPerIteration {
    pub min: f64,
    pub median: f64,
}

/// A checked step's count of cloth edges through cloth triangles.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CrossingStep {
    pub step: u64,
    pub time_s: f64,
    pub count: usize,
}

/// One seam with constraints still open at the last step.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct OpenSeam {
    /// The scene's `[[seam]]` index.
    pub seam: u32,
    /// Its two sides, `piece.edge` each (`piece[first corner-last corner]` for a run of corners).
    pub sides: [String; 2],
    /// Its constraints still open.
    pub open: usize,
    /// Its widest open gap, m.
    pub gap_m: f64,
    /// The middle of that gap, m.
    pub at: [f64; 3],
}

/// The figures a run reports (`--json` prints this).
#[derive(Debug, Clone, Serialize)]
pub struct RunSummary {
    pub scene: String,
    pub technique: String,
    pub collision: String,
    pub device: String,
    /// The card the run was on (name, PCI bus id, UUID, how its wgpu adapter
    /// was matched, the CUDA_VISIBLE_DEVICES it was given); none on the host.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub card: Option<crate::gpu::card::CardInUse>,
    pub integrator: String,
    pub dt: f64,
    pub stability_bound_s: f64,
    pub steps_requested: u64,
    /// Steps done (fewer than requested after a blow-up or an interrupt).
    pub steps: u64,
    /// Cloth pieces (a garment's panels).
    pub pieces: usize,
    pub vertices: usize,
    pub ms_per_iteration: MsPerIteration,
    /// Max stretch strain over the whole run.
    pub max_strain: f64,
    /// At the last step.
    pub penetrating: usize,
    pub max_penetration_m: f64,
    /// Summed over the checked steps of the run.
    pub misses: u64,
    pub false_hits: u64,
    pub wrong_responses: u64,
    pub reported_collisions: u64,
    /// Missed vertices integrated over simulated time, per simulated second:
    /// Σ misses·(checked interval) / time checked, i.e. the mean number of
    /// missed vertices, which compares across dt (a sum over steps grows as
    /// dt falls).
    pub misses_per_s: f64,
    pub false_hits_per_s: f64,
    pub wrong_responses_per_s: f64,
    /// At the last step.
    pub self_intersections: usize,
    /// Where the checked steps counted crossings (self-collision scenes and
    /// garments): the first checked step with one (none: never one), and
    /// the checked step with the most (the first of equals).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub first_self_intersection: Option<CrossingStep>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub worst_self_intersection: Option<CrossingStep>,
    /// The cloth's proximity contact, summed over the checked steps:
    /// repulsions, pairs caught crossing during a step, and pairs still
    /// crossing after the continuous test's last sweep (`collision.self_contact`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub self_contact: Option<crate::collision::proximity::SelfContactCounts>,
    /// Largest stretch strain at the last step (the garment at rest, when the run is long enough).
    pub final_strain: f64,
    /// Seam constraints: vertex pairs the seams pull together, and the
    /// longer sides' vertices without a partner (slides).
    pub seam_pairs: usize,
    /// Seam constraints still open at the last step.
    pub seams_open: usize,
    /// The scene's seams (`[[seam]]` indices) with a pair still open at the last step.
    pub open_seams: Vec<u32>,
    /// Widest gap of an open seam pair at the last step, m (0 when all are closed).
    pub seam_gap_m: f64,
    /// Each seam still open at the last step: which edges, how many of its
    /// constraints, its widest gap and where (so a user can find it).
    pub open_seam_detail: Vec<OpenSeam>,
    /// Simulated time at the first checked step with every seam closed, s
    /// (`None`: no seams, or some still open).
    pub seams_closed_s: Option<f64>,
    /// Wall time of the technique's steps up to then, s.
    pub seams_closed_wall_s: Option<f64>,
    pub kinetic_energy_j: f64,
    pub potential_energy_j: f64,
    pub stable: bool,
    pub interrupted: bool,
    /// The blow-up message when one stopped the run.
    pub blowup: Option<String>,
    pub stages: Vec<String>,
    /// Mean milliseconds per step of each stage, over the checked steps.
    pub stage_ms: Vec<(Stage, f64)>,
    /// The scene's dt, s, when `simulation.fit_dt` lowered it to `dt` to fit the stability bound.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dt_lowered_from: Option<f64>,
    /// The collapsed start (GarmentCode's), where seams asked for it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub collapsed_start: Option<crate::model::collapse::CollapsedStart>,
    /// Garment panels moved out at the start to begin clear of the body.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub placement_moves: Vec<crate::model::placement::PlacementMove>,
    /// Garments lifted at the start so their seams' lines clear the body.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub seam_lifts: Vec<crate::model::placement::SeamLift>,
    /// Garment panels rolled round the body at the start (`wrap_round_body`).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub panel_wraps: Vec<crate::model::body_wrap::PanelWrap>,
    /// A run to rest's verdict (`run --until-rest`), GarmentCode's way.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub drape: Option<drape::Drape>,
}

pub struct RunOptions {
    pub steps: u64,
    /// Called after every step with (done, total).
    pub progress: Option<Box<dyn FnMut(u64, u64)>>,
    /// Set from a Ctrl-C handler to stop after the current step.
    pub stop: Option<Arc<AtomicBool>>,
    /// Read the state back, check it and compute the ground truth every
    /// `check_every` steps (1 = every step; GPU techniques skip the round trip between).
    pub check_every: u64,
    /// Keep every checked step's metrics in `RunOutcome::history` (tests and
    /// reports; the CLI's runs, which may be long, keep only the summary).
    pub keep_history: bool,
    /// Stop at the first checked step at rest, and judge the drape (`RunSummary::drape`).
    pub until_rest: Option<drape::RestCriterion>,
}

/// At most this many time-per-iteration samples are kept for the median.
pub const WALL_SAMPLES: usize = 1 << 16;

impl RunOptions {
    pub fn new(steps: u64) -> Self {
        Self { steps, progress: None, stop: None, check_every: 1, keep_history: true, until_rest: None }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Technique(#[from] TechniqueError),
    #[error("recording failed: {0:#}")]
    Observer(anyhow::Error),
}

/// Result of a run: the summary, the final (last good) state, and the blow-up if any.
pub struct RunOutcome {
    pub summary: RunSummary,
    pub state: State,
    pub blowup: Option<BlowUp>,
    pub history: Vec<StepMetrics>,
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// One step of `technique`; a technique that splits its step leaves the
/// positions detection ran on in `detected`. Whether it split.
fn step_technique(technique: &mut dyn Technique, model: &Model, control: &Control, detected: &mut Vec<glam::DVec3>) -> Result<bool, RunError> {
    match technique.split() {
        Some(sp) => {
            let predicted = sp.predict(model)?;
            detected.clear();
            detected.extend_from_slice(predicted);
            sp.correct(model, control)?;
            Ok(true)
        }
        None => {
            technique.step(model, control)?;
            Ok(false)
        }
    }
}

/// Whether the observer takes step `step`; maps remade every step go out
/// only where wanted (files stay small), else they are dropped here.
fn observed(observer: &dyn Observer, step: u64, contacts: &mut Contacts) -> bool {
    let maps_wanted = contacts.maps.is_some() && observer.wants_maps(step);
    let wanted = observer.wants(step) || maps_wanted;
    if wanted && !maps_wanted {
        contacts.maps = None;
    }
    wanted
}

pub fn run(model: &Model, technique: &mut dyn Technique, observer: &mut dyn Observer, mut opts: RunOptions) -> Result<RunOutcome, RunError> {
    let mut state = model.initial_state();
    let mut next = state.clone();
    let mut contacts = Contacts::default();
    let method = technique.collision();
    let mut feed = body_feed::BodyFeed::new(model, crate::registry::find(technique.name()).is_ok_and(|s| s.state_on_device));
    let mut judge = Judge::new(model, method);
    // Positions detection runs on, owned here for techniques that split their step.
    let mut detected: Vec<glam::DVec3> = Vec::new();
    observer.begin(model, technique, &state, feed.pose()).map_err(RunError::Observer)?;
    technique.upload(model, &state)?;

    let reserve = opts.steps.min(4096) as usize;
    let mut clock = WallClock::new(reserve);
    let mut totals = Totals::default();
    let mut history = Vec::with_capacity(if opts.keep_history { reserve } else { 0 });
    let (mut blowup, mut interrupted, mut at_rest) = (None, false, false);
    let mut last = StepMetrics::default();

    for k in 0..opts.steps {
        if opts.stop.as_ref().is_some_and(|s| s.load(Ordering::Relaxed)) {
            interrupted = true;
            // Steps since the last check stayed with the technique.
            if state.step != k {
                technique.download(model, &mut state, &mut contacts)?;
            }
            break;
        }
        let t_end = state.time + model.sim.dt;
        let readback = (k + 1) % opts.check_every.max(1) == 0 || k + 1 == opts.steps || observer.wants(k + 1);
        let body_feed::StepBody { pose: body, moved, velocity: body_velocity } = feed.step(model, t_end, readback);
        let control = Control { body: body.clone(), body_moved: moved, body_velocity, record_rays: observer.wants(k + 1), readback };
        let t0 = Instant::now();
        let split = step_technique(technique, model, &control, &mut detected)?;
        clock.add_step(t0.elapsed().as_secs_f64());
        if !readback {
            // The technique kept its state to itself this step.
            if let Some(p) = opts.progress.as_mut() {
                p(k + 1, opts.steps);
            }
            continue;
        }

        technique.download(model, &mut next, &mut contacts)?;
        if let Some(b) = metrics::check_blowup(model, &next) {
            blowup = Some(b.with_contact(&contacts));
            break;
        }
        let (wall, interval_steps) = clock.close_interval();
        // The judge sees the positions detection ran on: the runner's own copy
        // where the technique splits its step, else what the technique reports
        // (the GPU techniques' lockstep tests guard that).
        let seen = if split { &detected } else { &contacts.positions };
        let (m, truth) = judge.step(model, body.as_ref().and_then(StepPose::whole), seen, &contacts, &next, wall);
        totals.add(model, &m, &last, interval_steps, clock.total_s, technique.stage_times());
        if observed(observer, next.step, &mut contacts) {
            let body_update = if moved || k == 0 { body.as_ref().and_then(StepPose::whole) } else { None };
            let frame = Frame { model, state: &next, contacts: &contacts, truth: &truth, metrics: &m, times: technique.stage_times(), body_update };
            observer.step(&frame).map_err(RunError::Observer)?;
        }
        if opts.keep_history {
            history.push(m.clone());
        }
        last = m;
        std::mem::swap(&mut state, &mut next);
        if checked(&mut opts, model, &state, k) {
            at_rest = true;
            break;
        }
    }

    let self_intersections = last.self_intersections.unwrap_or_else(|| if state.step > 0 { judge.self_x.count(model, &state.x) } else { 0 });
    let penetration = feed.judged_at(model, state.time).map_or((0, 0.0), |b| metrics::penetration(b, &state.x));
    let blown_up = blowup.as_ref().map(|b| b.step);
    let drape = opts.until_rest.map(|_| drape::Drape::judge(at_rest, blown_up, &state, clock.total_s, clock.run_s(), penetration.0, self_intersections));
    let end = RunEnd { state: &state, self_intersections, penetration, blowup: blowup.as_ref(), interrupted, steps_requested: opts.steps, drape };
    let summary = summarize(model, technique, &end, &totals, &clock);
    observer.end(&summary).map_err(RunError::Observer)?;
    Ok(RunOutcome { summary, state, blowup, history })
}

/// After checked step `k`: reports progress; whether a run to rest is at rest.
fn checked(opts: &mut RunOptions, model: &Model, state: &State, k: u64) -> bool {
    if let Some(p) = opts.progress.as_mut() {
        p(k + 1, opts.steps);
    }
    opts.until_rest.is_some_and(|r| r.is_static(model, state))
}

/// Time per iteration, one sample per checked interval: steps that skip the
/// readback only submit work, so their own wall time would mean nothing.
/// Nothing is sized from the step count (400 million steps asked 41 GB up
/// front): the samples are thinned so they stay under WALL_SAMPLES however
/// long the run.
struct WallClock {
    samples: Vec<f64>,
    stride: u64,
    seen: u64,
    interval_s: f64,
    interval_steps: u64,
    /// Wall time of every step so far, s.
    total_s: f64,
    /// When the run began: its whole wall time counts the judged steps too.
    started: Instant,
}

impl WallClock {
    fn new(reserve: usize) -> Self {
        Self { samples: Vec::with_capacity(reserve), stride: 1, seen: 0, interval_s: 0.0, interval_steps: 0, total_s: 0.0, started: Instant::now() }
    }

    /// Wall time since the run began, s.
    fn run_s(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }

    fn add_step(&mut self, wall_s: f64) {
        self.interval_s += wall_s;
        self.total_s += wall_s;
        self.interval_steps += 1;
    }

    /// Ends a checked interval: its wall time per step (kept as a sample)
    /// and how many steps it held.
    fn close_interval(&mut self) -> (f64, u64) {
        let steps = self.interval_steps;
        let wall = self.interval_s / steps as f64;
        if self.seen.is_multiple_of(self.stride) {
            self.samples.push(wall);
            if self.samples.len() >= WALL_SAMPLES {
                // Keep every other sample and take half as many from now on.
                self.samples = self.samples.iter().step_by(2).copied().collect();
                self.stride *= 2;
            }
        }
        self.seen += 1;
        (self.interval_s, self.interval_steps) = (0.0, 0);
        (wall, steps)
    }

    fn ms_per_iteration(&self) -> MsPerIteration {
        let min = self.samples.iter().copied().fold(f64::INFINITY, f64::min);
        MsPerIteration { min: if self.samples.is_empty() { 0.0 } else { min * 1e3 }, median: median(&mut self.samples.clone()) * 1e3 }
    }
}

/// Judges a checked step: detection against the ground truth, penetration,
/// strain, energy, self-intersections, seams; its scratch lives here.
struct Judge {
    count_crossings: bool,
    self_x: SelfIntersections,
    /// Each vertex's nearest body triangle at the last check.
    hints: Vec<u32>,
}

impl Judge {
    fn new(model: &Model, method: crate::scene::CollisionMethod) -> Self {
        Self {
            // Counted at every checked step where cloth can meet itself: the
            // paper's self-collision (rays), and every garment (its panels
            // meet at the seams), so a run says when crossings came, not only how many are left.
            count_crossings: (model.collision.self_collision && method == crate::scene::CollisionMethod::Rays)
                || model.self_contact()
                || !model.seams.is_empty()
                || !model.seam_slides.is_empty(),
            self_x: SelfIntersections::default(),
            hints: Vec::new(),
        }
    }

    /// The step's metrics and the detection truth behind them (`seen`: the
    /// positions detection ran on; `wall`: s per step of the interval).
    fn step(
        &mut self,
        model: &Model,
        body: Option<&BodyPose>,
        seen: &[glam::DVec3],
        contacts: &Contacts,
        next: &State,
        wall: f64,
    ) -> (StepMetrics, DetectionTruth) {
        let (truth, (pen, depth)) = match body {
            Some(b) if !contacts.positions.is_empty() => metrics::judge(model, b, seen, &contacts.body, &next.x, &next.v, &mut self.hints),
            Some(b) => (DetectionTruth::default(), metrics::penetration(b, &next.x)),
            None => (DetectionTruth::default(), (0, 0.0)),
        };
        let (ke, pe) = model.energy(next);
        let m = StepMetrics {
            step: next.step,
            time: next.time,
            wall_s: wall,
            reported: contacts.reported_count(),
            penetrating: pen,
            max_penetration_m: depth,
            misses: truth.misses.len(),
            false_hits: truth.false_hits.len(),
            wrong_responses: truth.wrong_responses.len(),
            max_strain: model.max_stretch_strain(&next.x),
            kinetic_energy: ke,
            potential_energy: pe,
            self_intersections: self.count_crossings.then(|| self.self_x.count(model, &next.x)),
            ray_hits: contacts.ray_hits,
            self_contact: contacts.self_contact,
            seams_open: next.seam_closed.iter().filter(|c| !**c).count(),
        };
        (m, truth)
    }
}

/// Running totals over the checked steps.
#[derive(Default)]
struct Totals {
    misses: u64,
    false_hits: u64,
    wrong_responses: u64,
    reported: u64,
    /// Vertex-seconds: each checked step's count times the time it stands for.
    misses_vs: f64,
    false_hits_vs: f64,
    wrong_vs: f64,
    max_strain: f64,
    /// Simulated time the checked steps stand for, s.
    checked_time: f64,
    checked_steps: u64,
    stage_sum: StageTimes,
    /// When every seam had closed: (simulated, wall) s.
    seams_closed: Option<(f64, f64)>,
    first_crossing: Option<CrossingStep>,
    worst_crossing: Option<CrossingStep>,
    self_contact: Option<crate::collision::proximity::SelfContactCounts>,
}

impl Totals {
    /// Adds checked step `m` (the last checked one before it: `last`), which
    /// ends an interval of `steps` steps; `wall_total`: s of wall time so far.
    fn add(&mut self, model: &Model, m: &StepMetrics, last: &StepMetrics, steps: u64, wall_total: f64, times: &StageTimes) {
        self.checked_time += steps as f64 * model.sim.dt;
        self.checked_steps += 1;
        self.stage_sum.accumulate(times);
        self.max_strain = self.max_strain.max(m.max_strain);
        if m.seams_open == 0 && !model.seams.is_empty() && self.seams_closed.is_none() {
            self.seams_closed = Some((m.time, wall_total));
        }
        self.misses += m.misses as u64;
        self.false_hits += m.false_hits as u64;
        self.wrong_responses += m.wrong_responses as u64;
        let interval = m.time - last.time;
        self.misses_vs += m.misses as f64 * interval;
        self.false_hits_vs += m.false_hits as f64 * interval;
        self.wrong_vs += m.wrong_responses as f64 * interval;
        self.reported += m.reported as u64;
        if let Some(c) = m.self_contact {
            let t = self.self_contact.get_or_insert_with(Default::default);
            t.repulsions += c.repulsions;
            t.impacts += c.impacts;
            t.unresolved += c.unresolved;
            t.untangled += c.untangled;
        }
        if let Some(count) = m.self_intersections {
            let here = CrossingStep { step: m.step, time_s: m.time, count };
            if count > 0 && self.first_crossing.is_none() {
                self.first_crossing = Some(here);
            }
            if self.worst_crossing.is_none_or(|w| count > w.count) {
                self.worst_crossing = Some(here);
            }
        }
    }

    fn per_s(&self, vertex_seconds: f64) -> f64 {
        if self.checked_time > 0.0 {
            vertex_seconds / self.checked_time
        } else {
            0.0
        }
    }
}

/// How a run ended, for its summary.
struct RunEnd<'a> {
    state: &'a State,
    self_intersections: usize,
    /// (vertices, deepest m) inside the body at the end.
    penetration: (usize, f64),
    blowup: Option<&'a BlowUp>,
    interrupted: bool,
    steps_requested: u64,
    drape: Option<drape::Drape>,
}

/// Each open seam constraint's scene seam and its two ends: a pair's two
/// vertices, a slide's vertex and its target.
fn open_seam_ends<'a>(model: &'a Model, state: &'a State) -> impl Iterator<Item = (u32, DVec3, DVec3)> + 'a {
    let closed = &state.seam_closed;
    let pairs = model.seams.iter().zip(closed).filter(|(_, c)| !**c).map(|(p, _)| (p.seam, state.x[p.a as usize], state.x[p.b as usize]));
    let slides = model.seam_slides.iter().enumerate().filter(|(k, _)| !closed[model.slide_flag(*k)]);
    pairs.chain(slides.map(|(_, s)| (s.seam, state.x[s.vertex as usize], s.target(&state.x))))
}

/// Each open seam constraint's scene seam and gap (m).
fn open_seam_gaps<'a>(model: &'a Model, state: &'a State) -> impl Iterator<Item = (u32, f64)> + 'a {
    open_seam_ends(model, state).map(|(seam, a, b)| (seam, (a - b).length()))
}

/// The open seams, one entry each, in seam order.
fn open_seam_detail(model: &Model, state: &State) -> Vec<OpenSeam> {
    let mut by_seam: std::collections::BTreeMap<u32, OpenSeam> = Default::default();
    let seams = &model.scene.scene.seams;
    let side = |s: &crate::scene::SeamSide| match (&s.edge, s.corners) {
        (Some(edge), _) => format!("{}.{edge}", s.cloth),
        (None, Some([a, b])) => format!("{}[{a}-{b}]", s.cloth),
        (None, None) => s.cloth.clone(),
    };
    for (seam, a, b) in open_seam_ends(model, state) {
        let gap = (a - b).length();
        let entry = by_seam.entry(seam).or_insert_with(|| OpenSeam {
            seam,
            sides: seams.get(seam as usize).map(|s| [side(&s.a), side(&s.b)]).unwrap_or_default(),
            open: 0,
            gap_m: -1.0,
            at: [0.0; 3],
        });
        entry.open += 1;
        if gap > entry.gap_m {
            entry.gap_m = gap;
            entry.at = ((a + b) * 0.5).to_array();
        }
    }
    by_seam.into_values().collect()
}

fn summarize(model: &Model, technique: &dyn Technique, end: &RunEnd, totals: &Totals, clock: &WallClock) -> RunSummary {
    let state = end.state;
    let (ke, pe) = model.energy(state);
    let open_gaps = || open_seam_gaps(model, state);
    let mut open_seams: Vec<u32> = open_gaps().map(|(seam, _)| seam).collect();
    open_seams.sort_unstable();
    open_seams.dedup();
    RunSummary {
        scene: model.scene.name.clone(),
        technique: technique.name().to_string(),
        collision: technique.collision().name().to_string(),
        device: technique.device(),
        card: crate::gpu::card::opened().cloned(),
        integrator: model.sim.integrator.name().to_string(),
        dt: model.sim.dt,
        stability_bound_s: model.stability_bound(),
        placement_moves: model.placement_moves.clone(),
        seam_lifts: model.seam_lifts.clone(),
        panel_wraps: model.panel_wraps.clone(),
        collapsed_start: model.collapsed_start.clone(),
        dt_lowered_from: model.dt_lowered_from,
        steps_requested: end.steps_requested,
        steps: state.step,
        pieces: model.pieces.len(),
        vertices: model.vertex_count(),
        ms_per_iteration: clock.ms_per_iteration(),
        max_strain: model.max_stretch_strain(&state.x).max(totals.max_strain),
        penetrating: end.penetration.0,
        max_penetration_m: end.penetration.1,
        misses: totals.misses,
        false_hits: totals.false_hits,
        wrong_responses: totals.wrong_responses,
        reported_collisions: totals.reported,
        misses_per_s: totals.per_s(totals.misses_vs),
        false_hits_per_s: totals.per_s(totals.false_hits_vs),
        wrong_responses_per_s: totals.per_s(totals.wrong_vs),
        self_intersections: end.self_intersections,
        first_self_intersection: totals.first_crossing,
        worst_self_intersection: totals.worst_crossing,
        self_contact: totals.self_contact,
        final_strain: model.max_stretch_strain(&state.x),
        seam_pairs: model.seams.len() + model.seam_slides.len(),
        seams_open: state.seam_closed.iter().filter(|c| !**c).count(),
        open_seams,
        seam_gap_m: open_gaps().map(|(_, gap)| gap).fold(0.0, f64::max),
        open_seam_detail: open_seam_detail(model, state),
        seams_closed_s: totals.seams_closed.map(|s| s.0),
        seams_closed_wall_s: totals.seams_closed.map(|s| s.1),
        kinetic_energy_j: ke,
        potential_energy_j: pe,
        stable: end.blowup.is_none(),
        interrupted: end.interrupted,
        blowup: end.blowup.map(|b| b.to_string()),
        stages: describe_stages(&technique.stages()),
        // Stage times are summed on checked steps only: average over those.
        drape: end.drape.clone(),
        stage_ms: totals.stage_sum.0.iter().map(|(s, t)| (*s, if totals.checked_steps > 0 { t / totals.checked_steps as f64 * 1e3 } else { 0.0 })).collect(),
    }
}
