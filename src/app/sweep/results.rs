//! What a sweep writes, as jobs finish: DIR/results.csv (one row per job,
//! appended and flushed as it finishes: the axis values, the job's identity,
//! the job's JSON fields flattened, exit_code, error, tries), DIR/jobs/ID.json
//! (and its recording, jobs/ID.mcap), and at the end DIR/summary.md with SVG
//! plots, rebuilt from every row. A folder that already holds rows is
//! resumed: a job whose identity has a row is not run again.

use super::jobs::Job;
use super::SweepError;
use crate::report::plot::{self, Series};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap};
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// Exit codes that are not a job's result but a failure to get one: a
/// device or I/O failure (5, exit::Exit::Failed; sweep sits below exit,
/// which maps its errors). A blow-up (3), refused input (2) or an
/// unavailable technique (4) is a result and is not tried again.
pub const RETRIED_EXIT_CODES: [i32; 1] = [5];
/// A job's exit on Ctrl-C (exit::Exit::Interrupted).
const INTERRUPTED: i32 = 130;

/// One try of a job that was tried again.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Try {
    pub exit_code: Option<i32>,
    pub signal: Option<i32>,
    pub error: String,
    pub wall_s: f64,
}

/// One finished job.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct JobResult {
    pub index: usize,
    /// The process's exit code (`None`: it could not start, a signal ended it, or its time ran out).
    pub exit_code: Option<i32>,
    /// The signal that ended the process, if one did.
    #[serde(default)]
    pub signal: Option<i32>,
    /// Ended at the sweep's `timeout_s`.
    #[serde(default)]
    pub timed_out: bool,
    /// Empty on success; else the job's last error line.
    pub error: String,
    /// The run summary or bench row it printed.
    pub output: Option<serde_json::Value>,
    pub wall_s: f64,
    /// When its process started (Unix seconds): with wall_s, which jobs ran at once (a card's jobs one at a time).
    #[serde(default)]
    pub started_unix_s: Option<f64>,
    /// The tries before this one that were not results (killed, worker lost, exit 5).
    #[serde(default)]
    pub earlier_tries: Vec<Try>,
}

impl JobResult {
    pub fn failed(&self) -> bool {
        self.exit_code != Some(0)
    }

    /// A job that never ran (no process, or none the executor could place).
    pub fn not_run(index: usize, error: String) -> Self {
        Self { index, exit_code: None, signal: None, timed_out: false, error, output: None, wall_s: 0.0, started_unix_s: None, earlier_tries: Vec::new() }
    }

    /// A job's result from its process's exit (or the signal that ended it), stdout and stderr.
    pub fn of_process(index: usize, exit_code: Option<i32>, signal: Option<i32>, stdout: &str, stderr: &str, wall_s: f64) -> Self {
        let output = stdout.lines().rev().find(|l| l.trim_start().starts_with('{')).and_then(|l| serde_json::from_str(l).ok());
        let error = if exit_code == Some(0) {
            String::new()
        } else {
            let last = stderr.lines().rev().find(|l| !l.trim().is_empty()).unwrap_or("").trim();
            match (exit_code, signal) {
                (Some(c), _) => format!("exit {c}: {last}"),
                (None, Some(s)) => format!("ended by signal {s}: {last}"),
                (None, None) => format!("ended without an exit code: {last}"),
            }
        };
        Self { index, exit_code, signal, timed_out: false, error, output, wall_s, started_unix_s: None, earlier_tries: Vec::new() }
    }

    /// The same process ended at the time limit.
    pub fn timed_out(mut self, limit_s: f64) -> Self {
        self.timed_out = true;
        self.error = format!("timed out: ended after {limit_s} s (timeout_s)");
        self
    }

    /// Whether this ending is a failure to get a result (tried again) rather than a result.
    pub fn worth_retrying(&self) -> bool {
        !self.timed_out && (self.signal.is_some() || self.exit_code.is_some_and(|c| RETRIED_EXIT_CODES.contains(&c)))
    }

    /// Ended by the user's own interrupt: no result, no row (a rerun runs it).
    pub fn interrupted_by_user(&self, stopping: bool) -> bool {
        stopping && (self.signal.is_some() || self.exit_code == Some(INTERRUPTED))
    }

    fn as_try(&self) -> Try {
        Try { exit_code: self.exit_code, signal: self.signal, error: self.error.clone(), wall_s: self.wall_s }
    }

    pub fn tries(&self) -> usize {
        self.earlier_tries.len() + 1
    }
}

/// Runs `attempt` until it gives a result or `retries` tries after the
/// first are spent; `stopping()` says the user interrupted the sweep (a
/// job ended by that interrupt is no result: `None`, and no further try).
pub fn with_retries(retries: u32, stopping: impl Fn() -> bool, mut attempt: impl FnMut() -> JobResult) -> Option<JobResult> {
    let mut earlier = Vec::new();
    loop {
        let mut r = attempt();
        if r.interrupted_by_user(stopping()) {
            return None;
        }
        if !r.worth_retrying() || earlier.len() as u32 >= retries || stopping() {
            r.earlier_tries = earlier;
            return Some(r);
        }
        earlier.push(r.as_try());
    }
}

/// What DIR/jobs/ID.json holds.
#[derive(Serialize, Deserialize)]
struct JobRecord {
    job_id: String,
    values: BTreeMap<String, String>,
    args: Vec<String>,
    #[serde(flatten)]
    result: JobResult,
}

/// The sweep's output directory, written as results arrive.
pub struct Results {
    dir: PathBuf,
    jobs: Vec<Job>,
    ids: Vec<String>,
    done: BTreeMap<usize, JobResult>,
    /// results.csv's columns as written (a job with new fields widens them: one rewrite).
    header: Vec<String>,
    /// The output fields among them, for the check of each new row.
    known: std::collections::HashSet<String>,
    /// How often results.csv was rewritten whole (the first write included).
    pub rewrites: usize,
    /// Jobs filed before this sweep started (a resumed folder).
    pub resumed: usize,
    /// Rows of jobs no longer in the plan (a changed scene, binary or axis), dropped from results.csv.
    pub dropped: usize,
}

/// `a.b.c` keys of every scalar in `v` (arrays as JSON text).
fn flatten(prefix: &str, v: &serde_json::Value, out: &mut Vec<(String, String)>) {
    match v {
        serde_json::Value::Object(o) => {
            for (k, x) in o {
                flatten(&if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") }, x, out);
            }
        }
        serde_json::Value::Null => out.push((prefix.into(), String::new())),
        serde_json::Value::String(s) => out.push((prefix.into(), s.clone())),
        other => out.push((prefix.into(), other.to_string())),
    }
}

const ID_COLUMN: &str = "job_id";
/// A job's start, a field column (not the tail: older results.csv files resume unchanged).
const STARTED: &str = "started_unix_s";
/// The columns after the job's own fields.
const TAIL: [&str; 5] = ["exit_code", "error", "tries", "timed_out", "wall_s"];

impl Results {
    /// Opens DIR for the planned `jobs` (with their identities `ids`): rows
    /// already there whose identity is planned count as done; the others are dropped.
    pub fn create(dir: &Path, jobs: &[Job], ids: Vec<String>) -> Result<Self, SweepError> {
        std::fs::create_dir_all(dir.join("jobs")).map_err(|e| SweepError::io(dir, format!("cannot create the output directory: {e}")))?;
        let mut r = Self {
            dir: dir.to_path_buf(),
            jobs: jobs.to_vec(),
            ids,
            done: BTreeMap::new(),
            header: Vec::new(),
            known: Default::default(),
            rewrites: 0,
            resumed: 0,
            dropped: 0,
        };
        r.resume()?;
        r.header = r.columns();
        r.known = r.done.values().flat_map(|d| r.fields_of(d)).map(|(k, _)| k).collect();
        r.rewrite()?;
        Ok(r)
    }

    fn csv_path(&self) -> PathBuf {
        self.dir.join("results.csv")
    }

    /// Reads the rows an earlier sweep left: each planned identity with a
    /// whole row and its job record is done.
    fn resume(&mut self) -> Result<(), SweepError> {
        let path = self.csv_path();
        let Ok(text) = std::fs::read_to_string(&path) else { return Ok(()) };
        let index_of: HashMap<&str, usize> = self.ids.iter().enumerate().map(|(k, id)| (id.as_str(), k)).collect();
        let mut reader = csv::ReaderBuilder::new().flexible(true).from_reader(text.as_bytes());
        let header: Vec<String> = reader.headers().map(|h| h.iter().map(String::from).collect()).unwrap_or_default();
        let Some(id_col) = header.iter().position(|h| h == ID_COLUMN) else {
            // Rows without identities (an older clothbench): kept aside, all jobs run.
            let aside = self.dir.join("results-without-job-ids.csv");
            std::fs::rename(&path, &aside).map_err(|e| SweepError::io(&path, format!("cannot move it aside: {e}")))?;
            return Ok(());
        };
        for row in reader.records().flatten() {
            // A row cut short (the sweep killed mid-write) is no row.
            if row.len() != header.len() {
                continue;
            }
            let Some(&index) = index_of.get(&row[id_col]) else {
                self.dropped += 1;
                continue;
            };
            let record = std::fs::read_to_string(self.record_path(index)).ok().and_then(|t| serde_json::from_str::<JobRecord>(&t).ok());
            // A row without its record (deleted by hand) is no row: the job runs again.
            if let Some(rec) = record {
                self.done.insert(index, JobResult { index, ..rec.result });
            }
        }
        self.resumed = self.done.len();
        Ok(())
    }

    /// The jobs this folder is opened for, in the plan's order.
    pub fn planned(&self) -> &[Job] {
        &self.jobs
    }

    /// Whether job `index` already has a row.
    pub fn has_row(&self, index: usize) -> bool {
        self.done.contains_key(&index)
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    pub fn job_dir(&self) -> PathBuf {
        self.dir.join("jobs")
    }

    pub fn id(&self, index: usize) -> &str {
        &self.ids[index]
    }

    fn record_path(&self, index: usize) -> PathBuf {
        self.job_dir().join(format!("{}.json", self.ids[index]))
    }

    /// Where job `index`'s recording goes (a dress job's: its dressed OBJ).
    pub fn recording_path(&self, job: &Job) -> Option<PathBuf> {
        let ext = if job.command == super::spec::SweepCommand::Dress {
            "obj"
        } else {
            match job.record? {
                super::spec::RecordFormat::Mcap => "mcap",
                super::spec::RecordFormat::Rrd => "rrd",
            }
        };
        Some(self.job_dir().join(format!("{}.{ext}", self.ids[job.index])))
    }

    /// Files one finished job: its JSON, then its row appended to results.csv.
    pub fn add(&mut self, r: JobResult) -> Result<(), SweepError> {
        let job = &self.jobs[r.index];
        let record = JobRecord {
            job_id: self.ids[r.index].clone(),
            values: job.values.iter().cloned().collect(),
            args: job.args(self.recording_path(job).as_deref()),
            result: r.clone(),
        };
        write(&self.record_path(r.index), &serde_json::to_string_pretty(&record).expect("json"))?;
        let index = r.index;
        let new: Vec<String> = self.fields_of(&r).into_iter().map(|(k, _)| k).filter(|k| !self.known.contains(k)).collect();
        self.done.insert(index, r);
        if !new.is_empty() {
            // New fields: the file is rewritten once with the wider header.
            let at = self.header.len() - TAIL.len();
            self.header.splice(at..at, new.iter().cloned());
            self.known.extend(new);
            return self.rewrite();
        }
        let mut w = csv::Writer::from_writer(Vec::new());
        w.write_record(self.row(&self.done[&index])).expect("in memory");
        let line = w.into_inner().expect("in memory");
        let path = self.csv_path();
        let mut f = std::fs::OpenOptions::new().append(true).open(&path).map_err(|e| SweepError::io(&path, format!("cannot append a row: {e}")))?;
        f.write_all(&line).and_then(|_| f.flush()).map_err(|e| SweepError::io(&path, format!("cannot append a row: {e}")))
    }

    pub fn finished(&self) -> impl Iterator<Item = &JobResult> {
        self.done.values()
    }

    fn axes(&self) -> Vec<String> {
        self.jobs.first().map(|j| j.values.iter().map(|(k, _)| k.clone()).collect()).unwrap_or_default()
    }

    /// A job's output fields; one named as an axis (`collision`: the one the run used) gets its own column.
    fn fields_of(&self, r: &JobResult) -> Vec<(String, String)> {
        let axes = self.axes();
        let mut flat = Vec::new();
        if let Some(o) = &r.output {
            flatten("", o, &mut flat);
        }
        for (k, _) in &mut flat {
            if axes.contains(k) || k == ID_COLUMN || TAIL.contains(&k.as_str()) || k == STARTED {
                *k = format!("result.{k}");
            }
        }
        if let Some(t) = r.started_unix_s {
            flat.push((STARTED.into(), format!("{t:.3}")));
        }
        flat
    }

    /// Every column: the axes, the identity, each field any filed job has (first seen first), the tail.
    fn columns(&self) -> Vec<String> {
        let mut fields: Vec<String> = Vec::new();
        for r in self.done.values() {
            for (k, _) in self.fields_of(r) {
                if !fields.contains(&k) {
                    fields.push(k);
                }
            }
        }
        let mut c = self.axes();
        c.push(ID_COLUMN.into());
        c.extend(fields);
        c.extend(TAIL.map(String::from));
        c
    }

    fn row(&self, r: &JobResult) -> Vec<String> {
        let job = &self.jobs[r.index];
        let flat: BTreeMap<String, String> = self.fields_of(r).into_iter().collect();
        let axes = job.values.len();
        let mut row: Vec<String> = job.values.iter().map(|(_, v)| v.clone()).collect();
        row.push(self.ids[r.index].clone());
        let fields = &self.header[axes + 1..self.header.len() - TAIL.len()];
        row.extend(fields.iter().map(|f| flat.get(f).cloned().unwrap_or_default()));
        row.push(r.exit_code.map_or(String::new(), |c| c.to_string()));
        row.push(r.error.clone());
        row.push(r.tries().to_string());
        row.push(r.timed_out.to_string());
        row.push(format!("{:.3}", r.wall_s));
        row
    }

    fn rewrite(&mut self) -> Result<(), SweepError> {
        self.rewrites += 1;
        write(&self.csv_path(), &self.csv())
    }

    fn csv(&self) -> String {
        let mut w = csv::Writer::from_writer(Vec::new());
        w.write_record(&self.header).expect("in memory");
        for r in self.done.values() {
            w.write_record(self.row(r)).expect("in memory");
        }
        String::from_utf8(w.into_inner().expect("in memory")).expect("utf-8")
    }

    /// DIR/summary.md and its plots.
    pub fn summarize(&self) -> Result<(), SweepError> {
        let mut md = format!(
            "# Sweep summary\n\n{} jobs, {} failed. Rows: results.csv; each job's JSON: jobs/.\n\n",
            self.done.len(),
            self.done.values().filter(|r| r.failed()).count()
        );
        let points = self.points();
        let pareto = plot::scatter(
            "time per iteration against error, per technique (Pareto front: the line)",
            "ms per iteration",
            ERROR_LABEL,
            &by_technique(&points, |p| Some((p.ms?, p.error?))),
            Some(&pareto_front(&points)),
        );
        write(&self.dir.join("speed-vs-error.svg"), &pareto)?;
        md += "![speed against error](speed-vs-error.svg)\n\n";
        let axes: Vec<String> = self.jobs.first().map(|j| j.values.iter().map(|(k, _)| k.clone()).collect()).unwrap_or_default();
        for (a, axis) in axes.iter().enumerate() {
            if axis == "technique" || !points.iter().all(|p| p.axes[a].is_some()) {
                continue; // not a numeric axis
            }
            for (metric, label, get) in METRICS {
                let file = format!("{}-vs-{metric}.svg", axis.replace(['.', '/'], "_"));
                let series = by_technique(&points, |p| Some((p.axes[a]?, get(p)?)));
                if series.is_empty() {
                    continue; // a metric these jobs do not report (a bench row has no misses)
                }
                write(&self.dir.join(&file), &plot::scatter(&format!("{label} against {axis}"), axis, label, &series, None))?;
                md += &format!("![{label} against {axis}]({file})\n");
            }
            md += "\n";
        }
        if self.jobs.iter().any(|j| j.command == super::spec::SweepCommand::Dress || j.until_rest) {
            md += &self.drape_table();
        }
        let failed: Vec<String> =
            self.done.values().filter(|r| r.failed()).map(|r| format!("- job {} ({}): {}", r.index, self.jobs[r.index].label(), r.error)).collect();
        if !failed.is_empty() {
            md += &format!("## Failed jobs\n\n{}\n", failed.join("\n"));
        }
        write(&self.dir.join("summary.md"), &md)
    }

    /// A dress sweep's (or a run-to-rest sweep's) table: a row a garment, its verdict and why.
    fn drape_table(&self) -> String {
        let dressed = self.done.values().filter(|r| r.output.as_ref().and_then(|o| o.get("drape")?.get("failed")?.as_bool()) == Some(false)).count();
        let mut md = format!(
            "## Dressed\n\n{dressed} of {} dressed (at rest, every seam closed, within GarmentCode's collision thresholds).\n\n\
             | job | panels | seams closed at (s) | at rest at (s) | strain at rest | body collisions | self-intersections | verdict | wall (s) |\n\
             |---|---|---|---|---|---|---|---|---|\n",
            self.done.len()
        );
        for r in self.done.values() {
            let get = |path: &str| r.output.as_ref().and_then(|o| path.split('.').try_fold(o, |v, k| v.get(k))).cloned().unwrap_or(serde_json::Value::Null);
            let num = |path: &str, digits: usize| get(path).as_f64().map_or("-".to_string(), |v| format!("{v:.digits$}"));
            let verdict = match get("drape.failed").as_bool() {
                Some(false) => "dressed".to_string(),
                Some(true) => format!(
                    "failed: {}",
                    get("drape.reasons").as_array().map(|a| a.iter().filter_map(|s| s.as_str()).collect::<Vec<_>>().join("; ")).unwrap_or_default()
                ),
                None => r.error.clone(),
            };
            let rest = if get("drape.converged").as_bool() == Some(true) { num("drape.time_s", 2) } else { "-".into() };
            md += &format!(
                "| {} | {} | {} | {rest} | {} | {} | {} | {verdict} | {:.0} |\n",
                self.jobs[r.index].label(),
                num("pieces", 0),
                num("seams_closed_s", 2),
                num("final_strain", 3),
                num("drape.body_collisions", 0),
                num("drape.self_intersections", 0),
                r.wall_s
            );
        }
        md + "\n"
    }

    fn points(&self) -> Vec<Point> {
        self.done
            .values()
            .filter(|r| !r.failed())
            .map(|r| {
                let job = &self.jobs[r.index];
                let num = |path: &str| r.output.as_ref().and_then(|o| path.split('.').try_fold(o, |v, k| v.get(k))).and_then(|v| v.as_f64());
                Point {
                    technique: job.technique.clone(),
                    axes: job.values.iter().map(|(_, v)| v.parse::<f64>().ok()).collect(),
                    ms: num("ms_per_iteration.median").or_else(|| num("median_ms")),
                    error: num("max_dev_vs_cpu_m").or_else(|| num("misses_per_s")),
                    misses: num("misses_per_s"),
                    strain: num("max_strain"),
                }
            })
            .collect()
    }
}

const ERROR_LABEL: &str = "error (bench: max deviation from cpu, m; run: missed vertices, mean over time)";

/// A finished job as the plots read it.
struct Point {
    technique: String,
    /// Each axis's value where it is a number.
    axes: Vec<Option<f64>>,
    ms: Option<f64>,
    error: Option<f64>,
    misses: Option<f64>,
    strain: Option<f64>,
}

type Metric = (&'static str, &'static str, fn(&Point) -> Option<f64>);
const METRICS: [Metric; 3] =
    [("misses", "missed vertices (mean over time)", |p| p.misses), ("strain", "max strain", |p| p.strain), ("time", "ms per iteration", |p| p.ms)];

fn by_technique(points: &[Point], xy: impl Fn(&Point) -> Option<(f64, f64)>) -> Vec<Series> {
    let mut out: Vec<Series> = Vec::new();
    for p in points {
        let Some(q) = xy(p) else { continue };
        match out.iter_mut().find(|s| s.name == p.technique) {
            Some(s) => s.points.push(q),
            None => out.push(Series { name: p.technique.clone(), points: vec![q], lines: false }),
        }
    }
    out
}

/// The points no other point beats in both time and error, by time.
fn pareto_front(points: &[Point]) -> Vec<(f64, f64)> {
    let all: Vec<(f64, f64)> = points.iter().filter_map(|p| Some((p.ms?, p.error?))).filter(|(x, y)| x.is_finite() && y.is_finite()).collect();
    let mut front: Vec<(f64, f64)> = all.iter().copied().filter(|&(x, y)| !all.iter().any(|&(a, b)| a <= x && b <= y && (a < x || b < y))).collect();
    front.sort_by(|a, b| a.0.total_cmp(&b.0));
    front.dedup();
    front
}

fn write(path: &Path, text: &str) -> Result<(), SweepError> {
    crate::output::write_atomic(path, |w| std::io::Write::write_all(w, text.as_bytes())).map_err(|e| SweepError::io(Path::new(&e.path), e.message))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(ms: f64, error: f64) -> Point {
        Point { technique: "t".into(), axes: vec![], ms: Some(ms), error: Some(error), misses: None, strain: None }
    }

    #[test]
    fn the_pareto_front_keeps_what_nothing_beats_in_both() {
        let pts = [point(1.0, 5.0), point(2.0, 1.0), point(3.0, 3.0), point(0.5, 9.0), point(2.0, 1.0)];
        assert_eq!(pareto_front(&pts), vec![(0.5, 9.0), (1.0, 5.0), (2.0, 1.0)]);
    }

    /// Guards results.csv rewritten whole after every job (quadratic in the
    /// jobs): 5,000 jobs with the same fields append, one rewrite at the start
    /// and one when the first output brings its columns.
    #[test]
    fn rows_are_appended_and_the_file_is_rewritten_only_for_new_columns() {
        let dir = std::env::temp_dir().join(format!("clothbench-results-append-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let sweep = crate::sweep::Sweep::from_text(
            &crate::scene::project_root().join("sweeps/t.toml"),
            "scenes = [\"drop-sphere\"]\ncommand = \"bench\"\n[[axis]]\nfield = \"size\"\nvalues = [16]\n",
        )
        .unwrap();
        let job = crate::sweep::jobs::jobs(&sweep).remove(0);
        let n = 5000;
        let jobs: Vec<Job> = (0..n).map(|k| Job { index: k, ..job.clone() }).collect();
        let mut results = Results::create(&dir, &jobs, (0..n).map(|k| format!("{k:016x}")).collect()).unwrap();
        for k in 0..n {
            let out = format!("{{\"median_ms\": {k}, \"max_dev_vs_cpu_m\": 0.5}}\n");
            results.add(JobResult::of_process(k, Some(0), None, &out, "", 0.1)).unwrap();
        }
        assert_eq!(results.rewrites, 2);
        let mut extra = JobResult::of_process(0, Some(0), None, "{\"median_ms\": 1, \"new_field\": 2}\n", "", 0.1);
        extra.index = n - 1;
        results.add(extra).unwrap();
        assert_eq!(results.rewrites, 3);
        let text = std::fs::read_to_string(dir.join("results.csv")).unwrap();
        let mut reader = csv::Reader::from_reader(text.as_bytes());
        let header = reader.headers().unwrap().clone();
        assert!(header.iter().any(|h| h == "new_field") && header.iter().any(|h| h == "median_ms"), "{header:?}");
        let rows: Vec<_> = reader.records().map(Result::unwrap).collect();
        assert_eq!(rows.len(), n);
        assert!(rows.iter().all(|r| r.len() == header.len()));
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// Which endings are tried again: a signal and exit 5, up to the
    /// retries; a blow-up, bad input, a time-out never; the user's interrupt ends it unfiled.
    #[test]
    fn only_failures_to_get_a_result_are_tried_again() {
        let ending = |code: Option<i32>, signal: Option<i32>| JobResult::of_process(0, code, signal, "", "boom", 1.0);
        let tries = |retries: u32, endings: Vec<JobResult>| {
            let mut it = endings.into_iter();
            with_retries(retries, || false, || it.next().expect("tried more often than planned"))
        };
        let r = tries(2, vec![ending(None, Some(9)), ending(Some(5), None), ending(Some(0), None)]).unwrap();
        assert_eq!((r.exit_code, r.tries()), (Some(0), 3));
        assert_eq!(r.earlier_tries[0].signal, Some(9));
        let r = tries(1, vec![ending(None, Some(9)), ending(None, Some(9))]).unwrap();
        assert_eq!((r.signal, r.tries()), (Some(9), 2), "the retries spent: the last try is the row");
        for code in [3, 2, 4, 6] {
            assert_eq!(tries(3, vec![ending(Some(code), None)]).unwrap().tries(), 1, "exit {code} is a result");
        }
        assert_eq!(tries(3, vec![ending(None, Some(9)).timed_out(1.0)]).unwrap().tries(), 1);
        assert!(with_retries(3, || true, || ending(Some(130), None)).is_none(), "the user's interrupt is no row");
    }

    #[test]
    fn a_failed_job_keeps_its_last_error_line() {
        let r = JobResult::of_process(3, Some(2), None, "", "warning: x\nerror: scene.toml: cloth[0].mass: expected > 0\n\n", 0.1);
        assert!(r.failed());
        assert_eq!(r.error, "exit 2: error: scene.toml: cloth[0].mass: expected > 0");
        let ok = JobResult::of_process(0, Some(0), None, "note\n{\"a\": {\"b\": 1.5}, \"c\": null}\n", "", 0.1);
        let mut flat = Vec::new();
        flatten("", ok.output.as_ref().unwrap(), &mut flat);
        assert_eq!(flat, vec![("a.b".to_string(), "1.5".to_string()), ("c".to_string(), String::new())]);
    }
}
