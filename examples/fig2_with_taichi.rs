//! The paper's Fig. 2 as one picture: time per step against cloth vertices
//! for every technique of one or more `bench.csv` files (each labelled),
//! beside Taichi's mass_spring_3d substep on the same card (a CSV of
//! `vertices,ms`; FIG2_TECHNIQUES picks the techniques, default t1,t2,t3).
//! cargo run --release --example fig2_with_taichi -- OUT.svg TAICHI.csv LABEL=bench.csv...

fn rows(path: &str) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let body: String = text.lines().filter(|l| !l.starts_with('#')).map(|l| format!("{l}\n")).collect();
    csv::Reader::from_reader(body.as_bytes()).records().map(|r| r.unwrap().iter().map(str::to_string).collect()).collect()
}

fn header(path: &str) -> Vec<String> {
    let text = std::fs::read_to_string(path).unwrap();
    let line = text.lines().find(|l| !l.starts_with('#')).unwrap_or("");
    line.split(',').map(str::to_string).collect()
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [out, taichi, benches @ ..] = args.as_slice() else {
        eprintln!("usage: fig2_with_taichi OUT.svg TAICHI.csv LABEL=bench.csv...");
        std::process::exit(2);
    };
    // FIG2_TECHNIQUES: which techniques of the CSVs to draw (default t1, t2, t3).
    let only = std::env::var("FIG2_TECHNIQUES").unwrap_or_else(|_| "t1,t2,t3".into());
    let keep: Vec<&str> = only.split(',').collect();
    let mut series = Vec::new();
    for spec in benches {
        let (label, path) = spec.split_once('=').unwrap_or(("", spec));
        let h = header(path);
        let col = |name: &str| h.iter().position(|c| c == name).unwrap_or_else(|| panic!("{path}: no column {name}"));
        let (t, v, m) = (col("technique"), col("vertices"), col("median_ms"));
        let mut by_technique: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
        for r in rows(path) {
            if !keep.iter().any(|k| *k == r[t]) {
                continue;
            }
            let (Ok(x), Ok(y)) = (r[v].parse::<f64>(), r[m].parse::<f64>()) else { continue };
            let name = format!("{} {label}", r[t]).trim().to_string();
            match by_technique.iter_mut().find(|(n, _)| *n == name) {
                Some((_, p)) => p.push((x, y)),
                None => by_technique.push((name, vec![(x, y)])),
            }
        }
        series.extend(by_technique.into_iter().map(|(name, points)| clothbench::report::plot::Series { name, points, lines: true }));
    }
    let points = rows(taichi).iter().filter_map(|r| Some((r[0].parse().ok()?, r[1].parse().ok()?))).collect();
    series.push(clothbench::report::plot::Series { name: "Taichi mass_spring_3d".into(), points, lines: true });
    let svg = clothbench::report::plot::loglog("time per step, drop-sphere (NVIDIA H100 80GB HBM3)", "cloth vertices", "ms per step (median)", &series);
    std::fs::write(out, svg).unwrap_or_else(|e| panic!("{out}: {e}"));
}
