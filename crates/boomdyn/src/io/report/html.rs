//! The page's HTML: the animation's controls and data, the figures, the summary as tables, the
//! warnings and the scenario, with the stylesheet and the script inline.

use super::{InlineFigure, Report, ReportError};
use crate::io::figure::{Figure, LineStyle, Series};
use crate::simulation::Results;
use serde_json::Value;
use std::fmt::Write as _;
use std::path::Path;

const SCRIPT: &str = include_str!("report.js");
const STYLE: &str = include_str!("report.css");

/// `text` with the five characters of HTML markup escaped.
pub(crate) fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// JSON for a `<script type="application/json">` element: `<` only occurs inside strings in
/// JSON, where `\u003c` is the same character, so no `</script>` can end the element early.
fn json_for_script(value: &impl serde::Serialize) -> String {
    serde_json::to_string(value)
        .expect("the animation serializes: plain numbers and strings")
        .replace('<', "\\u003c")
}

/// A number for a table: integers as they are, others to 5 significant digits.
fn number(v: f64) -> String {
    if !v.is_finite() {
        return v.to_string();
    }
    if v == v.trunc() && v.abs() < 1e15 {
        return format!("{v}");
    }
    let e = v.abs().log10().floor() as i32;
    if (-3..6).contains(&e) {
        let digits = (4 - e).max(0) as usize;
        let s = format!("{v:.digits$}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        s.to_string()
    } else {
        format!("{v:.4e}")
    }
}

/// A JSON value as table cell content: nested objects and arrays of objects as inner tables.
fn cell(value: &Value) -> String {
    match value {
        Value::Null => "—".into(),
        Value::Bool(b) => b.to_string(),
        Value::Number(n) => n.as_f64().map_or(n.to_string(), number),
        Value::String(s) => escape(s),
        Value::Array(items) if items.iter().all(|v| !v.is_object()) => {
            items.iter().map(cell).collect::<Vec<_>>().join(", ")
        }
        Value::Array(items) => rows_table(items),
        Value::Object(_) => key_value_table(value),
    }
}

/// An object as a two-column table, nested objects flattened to dotted keys.
fn key_value_table(value: &Value) -> String {
    fn rows(prefix: &str, value: &Value, out: &mut String) {
        if let Value::Object(map) = value {
            for (k, v) in map {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                if v.is_object() {
                    rows(&key, v, out);
                } else {
                    let _ = write!(
                        out,
                        "<tr><th>{}</th><td>{}</td></tr>",
                        escape(&key),
                        cell(v)
                    );
                }
            }
        }
    }
    let mut out = String::from("<table class=\"kv\">");
    rows("", value, &mut out);
    out.push_str("</table>");
    out
}

/// An array of objects as a table with one row each and a column per key (nested objects
/// flattened to dotted keys, in order of first appearance).
fn rows_table(items: &[Value]) -> String {
    fn flatten(prefix: &str, value: &Value, out: &mut Vec<(String, Value)>) {
        match value {
            Value::Object(map) => {
                for (k, v) in map {
                    let key = if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    flatten(&key, v, out);
                }
            }
            other => out.push((prefix.to_string(), other.clone())),
        }
    }
    let flat: Vec<Vec<(String, Value)>> = items
        .iter()
        .map(|v| {
            let mut out = Vec::new();
            flatten("", v, &mut out);
            out
        })
        .collect();
    let mut columns: Vec<String> = Vec::new();
    for row in &flat {
        for (k, _) in row {
            if !columns.contains(k) {
                columns.push(k.clone());
            }
        }
    }
    let mut out = String::from("<div class=\"wide\"><table class=\"rows\"><tr>");
    for c in &columns {
        let _ = write!(out, "<th>{}</th>", escape(c));
    }
    out.push_str("</tr>");
    for row in &flat {
        out.push_str("<tr>");
        for c in &columns {
            let v = row.iter().find(|(k, _)| k == c).map(|(_, v)| v);
            let _ = write!(out, "<td>{}</td>", v.map_or(String::new(), cell));
        }
        out.push_str("</tr>");
    }
    out.push_str("</table></div>");
    out
}

/// The summary's sections as tables (its `scenario` is shown as TOML elsewhere).
fn summary_tables(summary: &Value) -> String {
    let mut out = String::new();
    match summary {
        Value::Object(map) => {
            // The runs first, then what was measured; JSON objects come sorted by key.
            const FIRST: [&str; 8] = [
                "run",
                "flexible",
                "ideal",
                "rigid",
                "deviations",
                "metrics",
                "shaper",
                "modes",
            ];
            let rank = |k: &str| FIRST.iter().position(|f| *f == k).unwrap_or(FIRST.len());
            let mut entries: Vec<(&String, &Value)> = map.iter().collect();
            entries.sort_by_key(|(k, _)| rank(k));
            let mut scalars = serde_json::Map::new();
            for (k, v) in entries {
                if k == "scenario" {
                    continue;
                }
                if v.is_object() || v.is_array() {
                    let _ = write!(out, "<h3>{}</h3>{}", escape(k), cell(v));
                } else {
                    scalars.insert(k.clone(), v.clone());
                }
            }
            if !scalars.is_empty() {
                out.push_str(&key_value_table(&Value::Object(scalars)));
            }
        }
        Value::Array(items) => out.push_str(&rows_table(items)),
        Value::Null => out.push_str("<p>No summary.</p>"),
        other => out.push_str(&cell(other)),
    }
    out
}

/// An SVG document as an element of the page: the XML declaration dropped and a viewBox added,
/// so that it scales with the page's width.
fn inline_svg(svg: &str) -> String {
    let body = match svg.find("<svg") {
        Some(i) => &svg[i..],
        None => svg,
    };
    let attribute = |name: &str| -> Option<String> {
        let head = &body[..body.find('>').unwrap_or(0)];
        let key = format!(" {name}=\"");
        let start = head.find(&key)? + key.len();
        let len = head[start..].find('"')?;
        Some(head[start..start + len].to_string())
    };
    match (
        attribute("width"),
        attribute("height"),
        attribute("viewBox"),
    ) {
        (Some(w), Some(h), None) => {
            body.replacen("<svg", &format!("<svg viewBox=\"0 0 {w} {h}\""), 1)
        }
        _ => body.to_string(),
    }
}

/// At most `2 buckets` points of (x, y) that keep its envelope: per bucket of consecutive
/// samples, its lowest and its highest point in time order (a vibration keeps its amplitude,
/// which plain decimation would not).
fn envelope(x: &[f64], y: &[f64], buckets: usize) -> (Vec<f64>, Vec<f64>) {
    let n = x.len().min(y.len());
    let size = n.div_ceil(buckets.max(1)).max(1);
    if size <= 2 {
        return (x[..n].to_vec(), y[..n].to_vec());
    }
    let (mut ox, mut oy) = (Vec::new(), Vec::new());
    for start in (0..n).step_by(size) {
        let end = (start + size).min(n);
        let (mut lo, mut hi) = (start, start);
        for i in start..end {
            if y[i] < y[lo] {
                lo = i;
            }
            if y[i] > y[hi] {
                hi = i;
            }
        }
        for i in [lo.min(hi), lo.max(hi)] {
            ox.push(x[i]);
            oy.push(y[i]);
        }
    }
    (ox, oy)
}

/// Points per figure line on the page: two per pixel column of the 1200 px figure.
const FIGURE_BUCKETS: usize = 1200;

/// Figures of a run for its page: the platform's distance from the rigid, ideally tracked
/// path, and the cylinder forces.
pub(crate) fn run_figures(
    run: &Results,
    ideal: &Results,
) -> Result<Vec<InlineFigure>, ReportError> {
    let n = run.len().min(ideal.len());
    let t = &run.time[..n];
    let deviation: Vec<f64> = (0..n)
        .map(|i| {
            1e3 * (run.platform.x[i] - ideal.platform.x[i])
                .hypot(run.platform.y[i] - ideal.platform.y[i])
        })
        .collect();
    let (t, deviation) = envelope(t, &deviation, FIGURE_BUCKETS);
    let mut figures = Vec::new();
    if n > 0 {
        let title = "Platform: distance from the rigid, ideally tracked path";
        let figure = Figure {
            title,
            x_label: "t [s]",
            y_label: "|P - P_ideal| [mm]",
            series: vec![Series {
                label: "|P - P_ideal|",
                x: &t,
                y: &deviation,
                style: LineStyle::solid(0),
            }],
            zoom: None,
        };
        figures.push(InlineFigure {
            title: title.into(),
            svg: figure.svg(Path::new("platform_deviation"))?,
        });
    }
    let forces: Vec<(Vec<f64>, Vec<f64>)> = run
        .cylinders
        .iter()
        .map(|c| {
            let kn: Vec<f64> = c.force.iter().map(|f| f / 1e3).collect();
            envelope(&run.time, &kn, FIGURE_BUCKETS)
        })
        .collect();
    let labels: Vec<String> = (1..=forces.len())
        .map(|j| format!("cylinder {j}"))
        .collect();
    if !forces.is_empty() && !run.is_empty() {
        let title = "Cylinder forces on the arm (pushing positive)";
        let figure = Figure {
            title,
            x_label: "t [s]",
            y_label: "F [kN]",
            series: forces
                .iter()
                .zip(&labels)
                .enumerate()
                .map(|(j, ((t, f), label))| Series {
                    label,
                    x: t,
                    y: f,
                    style: LineStyle::solid(j),
                })
                .collect(),
            zoom: None,
        };
        figures.push(InlineFigure {
            title: title.into(),
            svg: figure.svg(Path::new("cylinder_forces"))?,
        });
    }
    Ok(figures)
}

/// The whole page.
pub(crate) fn page(report: &Report) -> String {
    let mut out = String::with_capacity(1 << 20);
    let title = escape(&report.title);
    let _ = write!(
        out,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n\
         <title>boomdyn · {title}</title>\n<style>\n{STYLE}</style>\n</head>\n<body>\n\
         <header><h1>boomdyn · {title}</h1><p>{}</p></header>\n",
        escape(&report.subtitle)
    );
    out.push_str(CONTROLS);
    if !report.figures.is_empty() {
        out.push_str("<section id=\"figures\"><h2>Figures</h2>\n<div class=\"grid\">\n");
        for f in &report.figures {
            let _ = writeln!(
                out,
                "<figure class=\"plot\">{}<figcaption>{}</figcaption></figure>",
                inline_svg(&f.svg),
                escape(&f.title)
            );
        }
        out.push_str("</div></section>\n");
    }
    out.push_str("<section id=\"summary\"><h2>Summary</h2>\n");
    out.push_str(&summary_tables(&report.summary));
    out.push_str("</section>\n<section id=\"warnings\"><h2>Warnings</h2>\n");
    if report.warnings.is_empty() {
        out.push_str("<p>None.</p>\n");
    } else {
        out.push_str("<ul>");
        for w in &report.warnings {
            let _ = write!(out, "<li>{}</li>", escape(w));
        }
        out.push_str("</ul>\n");
    }
    let _ = write!(
        out,
        "</section>\n<section id=\"scenario\"><h2>Scenario as run</h2>\n<pre>{}</pre></section>\n",
        escape(&report.scenario_toml)
    );
    let _ = write!(
        out,
        "<script type=\"application/json\" id=\"boomdyn-data\">{}</script>\n<script>\n{SCRIPT}</script>\n</body>\n</html>\n",
        json_for_script(&report.animation)
    );
    out
}

/// The animation's controls; `report.js` fills the panels and wires the inputs.
const CONTROLS: &str = r##"<section id="animation">
<div class="controls">
<button id="play" type="button">Pause</button>
<label>t <input id="time" type="range" min="0" max="1" step="any" value="0"></label>
<output id="time-readout">t = 0.000 s</output>
<label>speed <select id="speed">
<option value="0.05">1/20×</option><option value="0.1">1/10×</option><option value="0.25">1/4×</option>
<option value="0.5">1/2×</option><option value="1" selected>real time</option><option value="2">2×</option><option value="4">4×</option>
</select></label>
<label>deflection <input id="scale" type="range" min="0" max="1" step="any" value="0.5"></label>
<output id="scale-readout">×1</output>
<label id="colour-label">cylinders by <select id="colour"><option value="force">force</option></select></label>
<a id="link" href="#">link to this frame</a>
</div>
<div id="panels"></div>
<div class="legend" id="legend"></div>
<div id="readout"></div>
<noscript><p>The animation needs JavaScript; the figures and tables below do not.</p></noscript>
</section>
"##;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn markup_is_escaped_and_json_cannot_close_its_script_element() {
        assert_eq!(escape("a<b & \"c\"'"), "a&lt;b &amp; &quot;c&quot;&#39;");
        let json = json_for_script(&serde_json::json!({"name": "</script><b>"}));
        assert!(!json.contains('<'), "{json}");
        let back: Value = serde_json::from_str(&json).unwrap();
        assert_eq!(back["name"], "</script><b>");
    }

    #[test]
    fn numbers_keep_five_significant_digits_and_integers_stay_whole() {
        assert_eq!(number(12.0), "12");
        assert_eq!(number(0.123456), "0.12346");
        assert_eq!(number(1234.5678), "1234.6");
        assert_eq!(number(1.5e-7), "1.5000e-7");
    }

    #[test]
    fn envelope_keeps_every_peak_of_a_fast_vibration() {
        let x: Vec<f64> = (0..10_000).map(|i| i as f64 * 1e-3).collect();
        let y: Vec<f64> = x
            .iter()
            .map(|t| (2.0 * std::f64::consts::PI * 80.0 * t).sin() * (1.0 + t))
            .collect();
        let (ex, ey) = envelope(&x, &y, 100);
        assert!(ex.len() <= 200 && ex.windows(2).all(|w| w[0] <= w[1]));
        let max = |v: &[f64]| v.iter().fold(f64::NEG_INFINITY, |m, a| m.max(*a));
        let min = |v: &[f64]| v.iter().fold(f64::INFINITY, |m, a| m.min(*a));
        assert_eq!(max(&ey), max(&y));
        assert_eq!(min(&ey), min(&y));
    }

    #[test]
    fn svg_gets_a_view_box_and_loses_its_declaration() {
        let svg = "<?xml version=\"1.0\"?>\n<svg width=\"1200\" height=\"750\" xmlns=\"x\"></svg>";
        let inline = inline_svg(svg);
        assert!(
            inline.starts_with("<svg viewBox=\"0 0 1200 750\" width=\"1200\""),
            "{inline}"
        );
    }

    #[test]
    fn summary_sections_become_tables_without_the_scenario() {
        let summary = serde_json::json!({
            "scenario": {"name": "hold"},
            "run": {"steps": 12, "statistics": {"rejected": 1}},
            "metrics": {"cylinders": [{"cylinder": 1, "peak_force_n": 2.5}]},
            "wall_time_s": 0.25
        });
        let html = summary_tables(&summary);
        assert!(!html.contains("hold"));
        assert!(html.contains("<h3>run</h3>"));
        assert!(html.contains("<th>statistics.rejected</th><td>1</td>"));
        assert!(html.contains("<th>peak_force_n</th>"));
        assert!(html.contains("<th>wall_time_s</th><td>0.25</td>"));
    }
}
