//! What a sweep writes, as jobs finish: DIR/results.csv (one row per job:
//! the axis values, the job's JSON fields flattened, exit_code, error),
//! DIR/jobs/NNNN.json, and at the end DIR/summary.md with SVG plots.

use super::jobs::Job;
use super::SweepError;
use crate::report::plot::{self, Series};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One finished job.
#[derive(Debug, Clone, Serialize)]
pub struct JobResult {
    pub index: usize,
    /// The process's exit code (`None`: it could not start, or a signal ended it).
    pub exit_code: Option<i32>,
    /// Empty on success; else the job's last error line.
    pub error: String,
    /// The run summary or bench row it printed.
    pub output: Option<serde_json::Value>,
    pub wall_s: f64,
}

impl JobResult {
    pub fn failed(&self) -> bool {
        self.exit_code != Some(0)
    }

    /// A job's result from its process's exit, stdout and stderr.
    pub fn of_process(index: usize, exit_code: Option<i32>, stdout: &str, stderr: &str, wall_s: f64) -> Self {
        let output = stdout.lines().rev().find(|l| l.trim_start().starts_with('{')).and_then(|l| serde_json::from_str(l).ok());
        let error = if exit_code == Some(0) {
            String::new()
        } else {
            let last = stderr.lines().rev().find(|l| !l.trim().is_empty()).unwrap_or("").trim();
            match exit_code {
                Some(c) => format!("exit {c}: {last}"),
                None => format!("ended by a signal: {last}"),
            }
        };
        Self { index, exit_code, error, output, wall_s }
    }
}

/// The sweep's output directory, written as results arrive.
pub struct Results {
    dir: PathBuf,
    jobs: Vec<Job>,
    done: BTreeMap<usize, JobResult>,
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

impl Results {
    pub fn create(dir: &Path, jobs: &[Job]) -> Result<Self, SweepError> {
        std::fs::create_dir_all(dir.join("jobs")).map_err(|e| SweepError::io(dir, format!("cannot create the output directory: {e}")))?;
        Ok(Self { dir: dir.to_path_buf(), jobs: jobs.to_vec(), done: BTreeMap::new() })
    }

    pub fn job_dir(&self) -> PathBuf {
        self.dir.join("jobs")
    }

    /// Where job `index`'s recording goes (a dress job's: its dressed OBJ).
    pub fn recording_path(&self, job: &Job) -> Option<PathBuf> {
        if job.command == super::spec::SweepCommand::Dress {
            return Some(self.job_dir().join(format!("{:04}.obj", job.index)));
        }
        let ext = match job.record? {
            super::spec::RecordFormat::Mcap => "mcap",
            super::spec::RecordFormat::Rrd => "rrd",
        };
        Some(self.job_dir().join(format!("{:04}.{ext}", job.index)))
    }

    /// Files one finished job: its JSON, then results.csv rewritten whole.
    pub fn add(&mut self, r: JobResult) -> Result<(), SweepError> {
        let job = &self.jobs[r.index];
        let record = serde_json::json!({
            "index": r.index,
            "values": job.values.iter().map(|(k, v)| (k.clone(), serde_json::Value::String(v.clone()))).collect::<serde_json::Map<_, _>>(),
            "args": job.args(self.recording_path(job).as_deref()),
            "exit_code": r.exit_code,
            "error": r.error,
            "wall_s": r.wall_s,
            "output": r.output,
        });
        let path = self.job_dir().join(format!("{:04}.json", r.index));
        write(&path, &serde_json::to_string_pretty(&record).expect("json"))?;
        self.done.insert(r.index, r);
        write(&self.dir.join("results.csv"), &self.csv())
    }

    pub fn finished(&self) -> impl Iterator<Item = &JobResult> {
        self.done.values()
    }

    fn csv(&self) -> String {
        let axes: Vec<String> = self.jobs.first().map(|j| j.values.iter().map(|(k, _)| k.clone()).collect()).unwrap_or_default();
        let mut fields: Vec<String> = Vec::new();
        let mut rows = Vec::new();
        for r in self.done.values() {
            let mut flat = Vec::new();
            if let Some(o) = &r.output {
                flatten("", o, &mut flat);
            }
            // A field named as an axis (`collision`: the one the run used) keeps its own column.
            for (k, _) in &mut flat {
                if axes.contains(k) {
                    *k = format!("result.{k}");
                }
            }
            for (k, _) in &flat {
                if !fields.contains(k) {
                    fields.push(k.clone());
                }
            }
            rows.push((r, flat.into_iter().collect::<BTreeMap<_, _>>()));
        }
        let mut w = csv::Writer::from_writer(Vec::new());
        let header: Vec<&str> = axes.iter().map(String::as_str).chain(fields.iter().map(String::as_str)).chain(["exit_code", "error"]).collect();
        w.write_record(&header).expect("in memory");
        for (r, flat) in rows {
            let job = &self.jobs[r.index];
            let mut row: Vec<String> = job.values.iter().map(|(_, v)| v.clone()).collect();
            row.extend(fields.iter().map(|f| flat.get(f).cloned().unwrap_or_default()));
            row.push(r.exit_code.map_or(String::new(), |c| c.to_string()));
            row.push(r.error.clone());
            w.write_record(&row).expect("in memory");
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

    #[test]
    fn a_failed_job_keeps_its_last_error_line() {
        let r = JobResult::of_process(3, Some(2), "", "warning: x\nerror: scene.toml: cloth[0].mass: expected > 0\n\n", 0.1);
        assert!(r.failed());
        assert_eq!(r.error, "exit 2: error: scene.toml: cloth[0].mass: expected > 0");
        let ok = JobResult::of_process(0, Some(0), "note\n{\"a\": {\"b\": 1.5}, \"c\": null}\n", "", 0.1);
        let mut flat = Vec::new();
        flatten("", ok.output.as_ref().unwrap(), &mut flat);
        assert_eq!(flat, vec![("a.b".to_string(), "1.5".to_string()), ("c".to_string(), String::new())]);
    }
}
