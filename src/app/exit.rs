//! The CLI's exit codes (docs/guide/running.md), chosen from what ended the
//! command: an outcome (a replay that diverged, a blow-up, an interrupt) or
//! an error's type, never its wording.

use crate::record::RecordError;
use crate::replay::{ReplayError, ReplayReport};
use crate::runner::{RunError, RunOutcome};
use crate::technique::TechniqueError;

/// What the process exits with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exit {
    Done = 0,
    /// A replay diverged from its recording (or stopped before its end).
    Diverged = 1,
    /// Bad input: the message names file, line and field, or the option.
    BadInput = 2,
    /// A numerical blow-up stopped the run (everything before it is kept).
    BlowUp = 3,
    /// The technique or its device is unavailable here.
    Unavailable = 4,
    /// A failure while running: a file that could not be written, a device error.
    Failed = 5,
    /// `dress`: the garment did not dress (not at rest, a seam open, or past
    /// GarmentCode's collision thresholds); everything was written.
    NotDressed = 6,
    /// Ctrl-C.
    Interrupted = 130,
}

impl Exit {
    pub fn code(self) -> i32 {
        self as i32
    }

    /// How a run ended.
    pub fn of_run(outcome: &RunOutcome) -> Exit {
        if outcome.blowup.is_some() {
            Exit::BlowUp
        } else if outcome.summary.interrupted {
            Exit::Interrupted
        } else {
            Exit::Done
        }
    }

    /// How a replay ended.
    pub fn of_replay(report: &ReplayReport) -> Exit {
        if report.first_divergence.is_some() || !report.missing_steps.is_empty() {
            Exit::Diverged
        } else {
            Exit::Done
        }
    }

    /// The exit for an error, by its type (errors are typed where they
    /// arise; an `anyhow` message from the command line's own checks is bad input).
    pub fn of_error(e: &anyhow::Error) -> Exit {
        let technique = |t: &TechniqueError| match t {
            TechniqueError::Unavailable { .. } => Exit::Unavailable,
            TechniqueError::Failed { .. } | TechniqueError::NoState { .. } => Exit::Failed,
            TechniqueError::Unknown { .. } => Exit::BadInput,
        };
        let run = |r: &RunError| match r {
            RunError::Technique(t) => technique(t),
            RunError::Observer(_) => Exit::Failed,
        };
        if let Some(t) = e.downcast_ref::<TechniqueError>() {
            return technique(t);
        }
        if e.downcast_ref::<crate::scene::SceneError>().is_some()
            || e.downcast_ref::<crate::dress::DressError>().is_some()
            || e.downcast_ref::<crate::scene::OverrideError>().is_some()
            || e.downcast_ref::<crate::model::ModelError>().is_some()
            || e.downcast_ref::<crate::gpu::card::CardError>().is_some()
        {
            return Exit::BadInput;
        }
        if let Some(r) = e.downcast_ref::<RunError>() {
            return run(r);
        }
        if let Some(r) = e.downcast_ref::<ReplayError>() {
            return match r {
                ReplayError::Technique(t) => technique(t),
                ReplayError::Run(r) => run(r),
                _ => Exit::BadInput,
            };
        }
        if let Some(g) = e.downcast_ref::<crate::gpu::GpuError>() {
            return technique(&g.clone().for_technique("the GPU"));
        }
        if let Some(r) = e.downcast_ref::<RecordError>() {
            // Reading what the user named is input; writing is the run's own work.
            return match r {
                RecordError::Format { .. } | RecordError::Read { .. } => Exit::BadInput,
                RecordError::Output(o) if o.bad_path => Exit::BadInput,
                _ => Exit::Failed,
            };
        }
        if let Some(r) = e.downcast_ref::<crate::report::ReportError>() {
            return match r {
                crate::report::ReportError::Io { .. } => Exit::Failed,
                _ => Exit::BadInput,
            };
        }
        if let Some(s) = e.downcast_ref::<crate::sweep::SweepError>() {
            return match s {
                crate::sweep::SweepError::Invalid { .. } => Exit::BadInput,
                crate::sweep::SweepError::Unavailable(_) => Exit::Unavailable,
                crate::sweep::SweepError::Io { .. } => Exit::Failed,
            };
        }
        if let Some(o) = e.downcast_ref::<crate::output::OutputError>() {
            return if o.bad_path { Exit::BadInput } else { Exit::Failed };
        }
        if e.downcast_ref::<std::io::Error>().is_some() {
            return Exit::Failed;
        }
        Exit::BadInput
    }
}

#[cfg(test)]
mod tests {
    /// The sweep's retry rule names exit codes by number (it sits below
    /// this module): they must be these.
    #[test]
    fn the_sweeps_retried_codes_are_the_failures_to_get_a_result() {
        assert_eq!(crate::sweep::results::RETRIED_EXIT_CODES, [super::Exit::Failed.code()]);
        let r = crate::sweep::JobResult::of_process(0, Some(super::Exit::Interrupted.code()), None, "", "", 0.0);
        assert!(r.interrupted_by_user(true) && !r.interrupted_by_user(false));
    }
}
