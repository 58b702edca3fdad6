//! Outputs: what a run leaves behind. Recordings (`record`: .rrd and .mcap
//! sinks behind one trait, and their reader), OBJ exports (`export`), the
//! reports made from runs (`report`: bench, accuracy, stability, renders),
//! and the atomic writes every file goes through (`output`).

pub mod export;
pub mod output;
pub mod record;
pub mod report;
