//! Minimal SVG charts (log-log lines and scatter), no plotting dependency.

pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    /// Draw lines between the points (else markers only).
    pub lines: bool,
}

const COLOURS: [&str; 8] = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf"];

pub(crate) fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// A log-log chart. Non-positive or non-finite points are left out.
pub fn loglog(title: &str, x_label: &str, y_label: &str, series: &[Series]) -> String {
    let (w, h, ml, mr, mt, mb) = (760.0, 480.0, 80.0, 200.0, 40.0, 60.0);
    let pts: Vec<(f64, f64)> =
        series.iter().flat_map(|s| s.points.iter().copied()).filter(|(x, y)| *x > 0.0 && *y > 0.0 && x.is_finite() && y.is_finite()).collect();
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for (x, y) in &pts {
        x0 = x0.min(x.log10());
        x1 = x1.max(x.log10());
        y0 = y0.min(y.log10());
        y1 = y1.max(y.log10());
    }
    if pts.is_empty() {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    let (x0, x1) = (x0.floor(), x1.ceil().max(x0.floor() + 1.0));
    let (y0, y1) = (y0.floor(), y1.ceil().max(y0.floor() + 1.0));
    let px = |x: f64| ml + (x.log10() - x0) / (x1 - x0) * (w - ml - mr);
    let py = |y: f64| h - mb - (y.log10() - y0) / (y1 - y0) * (h - mt - mb);
    let mut s = format!("<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n");
    s += &format!("<text x=\"{}\" y=\"22\" text-anchor=\"middle\" font-size=\"14\">{}</text>\n", (w - mr + ml) / 2.0, esc(title));
    for e in (x0 as i32)..=(x1 as i32) {
        let x = px(10f64.powi(e));
        s += &format!(
            "<line x1=\"{x}\" y1=\"{mt}\" x2=\"{x}\" y2=\"{}\" stroke=\"#ddd\"/><text x=\"{x}\" y=\"{}\" text-anchor=\"middle\">1e{e}</text>\n",
            h - mb,
            h - mb + 16.0
        );
    }
    for e in (y0 as i32)..=(y1 as i32) {
        let y = py(10f64.powi(e));
        s += &format!(
            "<line x1=\"{ml}\" y1=\"{y}\" x2=\"{}\" y2=\"{y}\" stroke=\"#ddd\"/><text x=\"{}\" y=\"{}\" text-anchor=\"end\">1e{e}</text>\n",
            w - mr,
            ml - 6.0,
            y + 4.0
        );
    }
    s += &format!("<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">{}</text>\n", (w - mr + ml) / 2.0, h - 16.0, esc(x_label));
    s += &format!(
        "<text x=\"18\" y=\"{}\" text-anchor=\"middle\" transform=\"rotate(-90 18 {})\">{}</text>\n",
        (h - mb + mt) / 2.0,
        (h - mb + mt) / 2.0,
        esc(y_label)
    );
    for (k, se) in series.iter().enumerate() {
        let c = COLOURS[k % COLOURS.len()];
        let p: Vec<(f64, f64)> =
            se.points.iter().copied().filter(|(x, y)| *x > 0.0 && *y > 0.0 && x.is_finite() && y.is_finite()).map(|(x, y)| (px(x), py(y))).collect();
        if se.lines && p.len() > 1 {
            let d: Vec<String> = p.iter().map(|(x, y)| format!("{x:.1},{y:.1}")).collect();
            s += &format!("<polyline fill=\"none\" stroke=\"{c}\" stroke-width=\"2\" points=\"{}\"/>\n", d.join(" "));
        }
        for (x, y) in &p {
            s += &format!("<circle cx=\"{x:.1}\" cy=\"{y:.1}\" r=\"3.5\" fill=\"{c}\"/>\n");
        }
        let ly = mt + 18.0 * k as f64 + 10.0;
        s += &format!(
            "<rect x=\"{}\" y=\"{}\" width=\"12\" height=\"12\" fill=\"{c}\"/><text x=\"{}\" y=\"{}\">{}</text>\n",
            w - mr + 12.0,
            ly - 10.0,
            w - mr + 30.0,
            ly,
            esc(&se.name)
        );
    }
    s += "</svg>\n";
    s
}

/// A scatter chart on linear axes (each series' points as markers), with
/// an optional `front`: a polyline drawn over them (a Pareto front) and
/// named in the legend. Non-finite points are left out.
pub fn scatter(title: &str, x_label: &str, y_label: &str, series: &[Series], front: Option<&[(f64, f64)]>) -> String {
    let (w, h, ml, mr, mt, mb) = (760.0, 480.0, 80.0, 200.0, 40.0, 60.0);
    let finite = |(x, y): &(f64, f64)| x.is_finite() && y.is_finite();
    let pts: Vec<(f64, f64)> = series.iter().flat_map(|s| s.points.iter().copied()).filter(finite).collect();
    let span = |v: &mut dyn Iterator<Item = f64>| {
        let (lo, hi) = v.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| (lo.min(x), hi.max(x)));
        if !lo.is_finite() {
            (0.0, 1.0)
        } else if hi - lo < 1e-12 * lo.abs().max(1e-12) {
            (lo - 0.5 * lo.abs().max(1.0), hi + 0.5 * hi.abs().max(1.0))
        } else {
            // Counts and times stay on their side of zero.
            let below = lo - 0.05 * (hi - lo);
            (if lo >= 0.0 { below.max(0.0) } else { below }, hi + 0.05 * (hi - lo))
        }
    };
    let (x0, x1) = span(&mut pts.iter().map(|p| p.0));
    let (y0, y1) = span(&mut pts.iter().map(|p| p.1));
    let px = |x: f64| ml + (x - x0) / (x1 - x0) * (w - ml - mr);
    let py = |y: f64| h - mb - (y - y0) / (y1 - y0) * (h - mt - mb);
    let mut s = format!("<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n");
    s += &format!("<text x=\"{}\" y=\"22\" text-anchor=\"middle\" font-size=\"14\">{}</text>\n", (w - mr + ml) / 2.0, esc(title));
    for k in 0..=4 {
        let (x, y) = (x0 + (x1 - x0) * k as f64 / 4.0, y0 + (y1 - y0) * k as f64 / 4.0);
        s += &format!(
            "<line x1=\"{0:.1}\" y1=\"{mt}\" x2=\"{0:.1}\" y2=\"{1}\" stroke=\"#ddd\"/><text x=\"{0:.1}\" y=\"{2}\" text-anchor=\"middle\">{3}</text>\n",
            px(x),
            h - mb,
            h - mb + 16.0,
            tick(x)
        );
        s += &format!(
            "<line x1=\"{ml}\" y1=\"{0:.1}\" x2=\"{1}\" y2=\"{0:.1}\" stroke=\"#ddd\"/><text x=\"{2}\" y=\"{3:.1}\" text-anchor=\"end\">{4}</text>\n",
            py(y),
            w - mr,
            ml - 6.0,
            py(y) + 4.0,
            tick(y)
        );
    }
    s += &format!("<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">{}</text>\n", (w - mr + ml) / 2.0, h - 16.0, esc(x_label));
    s += &format!("<text x=\"18\" y=\"{0}\" text-anchor=\"middle\" transform=\"rotate(-90 18 {0})\">{1}</text>\n", (h - mb + mt) / 2.0, esc(y_label));
    let legend = |s: &mut String, k: usize, colour: &str, name: &str| {
        let ly = mt + 18.0 * k as f64 + 10.0;
        *s += &format!(
            "<rect x=\"{}\" y=\"{}\" width=\"12\" height=\"12\" fill=\"{colour}\"/><text x=\"{}\" y=\"{ly}\">{}</text>\n",
            w - mr + 12.0,
            ly - 10.0,
            w - mr + 30.0,
            esc(name)
        );
    };
    for (k, se) in series.iter().enumerate() {
        let c = COLOURS[k % COLOURS.len()];
        for (x, y) in se.points.iter().filter(|p| finite(p)) {
            s += &format!("<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"3.5\" fill=\"{c}\"/>\n", px(*x), py(*y));
        }
        legend(&mut s, k, c, &se.name);
    }
    if let Some(front) = front.filter(|f| !f.is_empty()) {
        let d: Vec<String> = front.iter().filter(|p| finite(p)).map(|(x, y)| format!("{:.1},{:.1}", px(*x), py(*y))).collect();
        s += &format!(
            "<polyline class=\"pareto-front\" fill=\"none\" stroke=\"#222\" stroke-width=\"1.5\" stroke-dasharray=\"5 3\" points=\"{}\"/>\n",
            d.join(" ")
        );
        legend(&mut s, series.len(), "#222", "Pareto front");
    }
    s += "</svg>\n";
    s
}

/// A tick label: few digits, scientific where small or large.
fn tick(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if v.abs() >= 1e4 || v.abs() < 1e-2 {
        format!("{v:.1e}")
    } else {
        format!("{v:.3}").trim_end_matches('0').trim_end_matches('.').to_string()
    }
}
