//! The application: what the command line drives above single runs.
//! `dress` (a pattern to a dressed garment), `replay` (a recording re-run
//! and compared), `sweep` (many jobs, locally or on Ray), the exit codes
//! (`exit`) and the fuzzers' entry points (`fuzzing`).

pub mod dress;
pub mod exit;
#[doc(hidden)]
pub mod fuzzing;
pub mod replay;
pub mod sweep;
