//! Reports of the analyses: mode tables, mode-shape drawings, frequency maps, convergence
//! studies (CSV, JSON, PNG and SVG).

use super::figure::{
    write_heatmaps, write_panels, Figure, FigureError, HeatMap, LineStyle, Series,
};
use crate::analysis::{ModalAnalysis, NaturalMode};
use std::path::Path;

/// The modes as CSV: `mode,frequency_hz,damping_ratio,eigenvalue,growth_rate`, then the shape
/// component of each coordinate (named `phi_<coordinate>`), mass-normalized.
pub fn modes_csv(modes: &[NaturalMode], names: &[String]) -> String {
    let mut header: Vec<String> = [
        "mode",
        "frequency_hz",
        "damping_ratio",
        "eigenvalue",
        "growth_rate",
    ]
    .map(String::from)
    .into();
    header.extend(names.iter().map(|n| format!("phi_{n}")));
    let rows = modes.iter().enumerate().map(|(i, m)| {
        let mut cells = vec![
            (i + 1).to_string(),
            m.frequency_hz.map_or("".into(), |f| f.to_string()),
            m.damping_ratio.to_string(),
            m.eigenvalue.to_string(),
            m.growth_rate.map_or("".into(), |g| g.to_string()),
        ];
        cells.extend(m.shape.iter().map(|v| v.to_string()));
        cells
    });
    csv_text(std::iter::once(header).chain(rows))
}

/// CSV text of `records` (the first one the header), cells as given: the numbers in Rust's
/// shortest round-trip `{}` formatting, which parses back to the same values.
fn csv_text(records: impl IntoIterator<Item = Vec<String>>) -> String {
    // Flexible: a row is written as it comes, as the tables always were.
    let mut w = csv::WriterBuilder::new()
        .flexible(true)
        .from_writer(Vec::new());
    for r in records {
        w.write_record(&r).expect("CSV into memory");
    }
    String::from_utf8(w.into_inner().expect("CSV into memory")).expect("CSV of UTF-8 cells")
}

/// The first `count` mode shapes drawn on the arm: each panel shows the arm at rest (dashed)
/// and displaced along the mode (solid), with the displacement scaled so that its largest
/// point moves 6 % of the arm's reach.
pub fn write_mode_shapes(
    stem: &Path,
    analysis: &ModalAnalysis,
    count: usize,
) -> Result<(), FigureError> {
    let (model, z0, modes) = (
        &analysis.model,
        &analysis.equilibrium.z[..],
        &analysis.modes[..],
    );
    let samples = 41;
    let nb = model.boom_count();
    let reach: f64 = model.booms.iter().map(|b| b.length).sum();
    let rest: Vec<Vec<[f64; 2]>> = (0..nb).map(|k| model.boom_shape(z0, k, samples)).collect();
    let mut titles = Vec::new();
    let mut coordinates: Vec<Vec<(Vec<f64>, Vec<f64>)>> = Vec::new();
    for (i, m) in modes.iter().take(count).enumerate() {
        let displaced_by = |scale: f64| -> Vec<Vec<[f64; 2]>> {
            let z: Vec<f64> = z0
                .iter()
                .zip(&m.shape)
                .map(|(a, p)| a + scale * p)
                .collect();
            (0..nb).map(|k| model.boom_shape(&z, k, samples)).collect()
        };
        let unit = displaced_by(1.0);
        let largest = unit
            .iter()
            .zip(&rest)
            .flat_map(|(u, r)| {
                u.iter()
                    .zip(r)
                    .map(|(a, b)| (a[0] - b[0]).hypot(a[1] - b[1]))
            })
            .fold(0.0, f64::max);
        let scale = if largest > 0.0 {
            0.06 * reach / largest
        } else {
            0.0
        };
        let shape = displaced_by(scale);
        let label = match m.frequency_hz {
            Some(f) => format!("mode {}: {:.2} Hz", i + 1, f),
            None => format!(
                "mode {}: unstable, growth {:.3} 1/s",
                i + 1,
                m.growth_rate.unwrap_or(0.0)
            ),
        };
        titles.push(label);
        let mut lines = Vec::new();
        for k in 0..nb {
            let split = |pts: &[[f64; 2]]| -> (Vec<f64>, Vec<f64>) {
                (
                    pts.iter().map(|p| p[0]).collect(),
                    pts.iter().map(|p| p[1]).collect(),
                )
            };
            lines.push(split(&rest[k]));
            lines.push(split(&shape[k]));
        }
        coordinates.push(lines);
    }
    let panels: Vec<Figure> = coordinates
        .iter()
        .zip(&titles)
        .map(|(lines, title)| Figure {
            title,
            x_label: "X [m]",
            y_label: "Y [m]",
            series: lines
                .iter()
                .enumerate()
                .map(|(i, (x, y))| Series {
                    label: match (i % 2, i / 2) {
                        (0, 0) => "at rest",
                        (1, 0) => "mode shape (scaled)",
                        _ => "",
                    },
                    x,
                    y,
                    style: if i % 2 == 0 {
                        LineStyle::dashed(7)
                    } else {
                        LineStyle::solid(0)
                    },
                })
                .collect(),
            zoom: None,
        })
        .collect();
    let columns = if panels.len() > 2 {
        2
    } else {
        panels.len().max(1)
    };
    write_panels(stem, &panels, columns, (800, 700), true)
}

/// The first two natural frequencies over a grid of poses, as CSV text:
/// `theta1,theta2,f1_hz,f2_hz` (empty where the analysis failed or the mode is unstable).
pub fn frequency_map_csv(theta1: &[f64], theta2: &[f64], f1: &[f64], f2: &[f64]) -> String {
    let header = ["theta1", "theta2", "f1_hz", "f2_hz"]
        .map(String::from)
        .into();
    let cell = |v: f64| {
        if v.is_finite() {
            v.to_string()
        } else {
            String::new()
        }
    };
    let rows = theta2.iter().enumerate().flat_map(|(j, t2)| {
        theta1.iter().enumerate().map(move |(i, t1)| {
            let k = j * theta1.len() + i;
            vec![t1.to_string(), t2.to_string(), cell(f1[k]), cell(f2[k])]
        })
    });
    csv_text(std::iter::once(header).chain(rows))
}

/// Heat maps of the first two natural frequencies over the (theta1, theta2) grid.
pub fn write_frequency_map(
    stem: &Path,
    theta1: &[f64],
    theta2: &[f64],
    f1: &[f64],
    f2: &[f64],
) -> Result<(), FigureError> {
    let maps = [
        HeatMap {
            title: "first natural frequency",
            x_label: "θ₁ [rad]",
            y_label: "θ₂ [rad]",
            value_label: "f₁ [Hz]",
            x: theta1,
            y: theta2,
            values: f1,
        },
        HeatMap {
            title: "second natural frequency",
            x_label: "θ₁ [rad]",
            y_label: "θ₂ [rad]",
            value_label: "f₂ [Hz]",
            x: theta1,
            y: theta2,
            values: f2,
        },
    ];
    write_heatmaps(stem, &maps)
}

/// The convergence study as CSV text: one row per mode count.
pub fn convergence_csv(rows: &[crate::study::convergence::ConvergenceRow]) -> String {
    let header = [
        "modes",
        "correction_modes",
        "f1_hz",
        "f2_hz",
        "f3_hz",
        "f4_hz",
        "max_platform_deviation_m",
        "max_deflection_m",
        "max_bending_moment_nm",
        "max_section_moment_nm",
        "wall_time_s",
        "steps",
    ]
    .map(String::from)
    .into();
    let rows = rows.iter().map(|r| {
        let f = |i: usize| r.frequencies_hz.get(i).copied().unwrap_or(f64::NAN);
        vec![
            r.modes.to_string(),
            r.correction_modes.to_string(),
            f(0).to_string(),
            f(1).to_string(),
            f(2).to_string(),
            f(3).to_string(),
            r.max_platform_deviation_m.to_string(),
            r.max_deflection_m.to_string(),
            r.max_bending_moment_nm.to_string(),
            r.max_section_moment_nm.to_string(),
            r.wall_time_s.to_string(),
            r.steps.to_string(),
        ]
    });
    csv_text(std::iter::once(header).chain(rows))
}

/// Relative difference of each row's value from the last row's (the finest model).
pub fn relative_to_finest(values: &[f64]) -> Vec<f64> {
    let reference = values.last().copied().unwrap_or(f64::NAN);
    values
        .iter()
        .map(|v| ((v - reference) / reference).abs())
        .collect()
}

/// Convergence plot: log10 of the relative difference from the finest model of f1, f2 and the
/// platform deviation, over log2 of the mode count (the finest model itself is left out); rows
/// with correction modes add their platform deviation and bending moment as dotted lines.
pub fn write_convergence(
    stem: &Path,
    rows: &[crate::study::convergence::ConvergenceRow],
) -> Result<(), FigureError> {
    type Row = crate::study::convergence::ConvergenceRow;
    let n = rows.len().saturating_sub(1);
    let log = |v: f64| if v > 0.0 { v.log10() } else { f64::NAN };
    // (x, log10 relative difference) of the rows that `keep`, without the reference.
    let column = |f: &dyn Fn(&Row) -> f64, keep: &dyn Fn(&Row) -> bool| -> (Vec<f64>, Vec<f64>) {
        let all: Vec<f64> = rows.iter().map(f).collect();
        let rel = relative_to_finest(&all);
        rows[..n]
            .iter()
            .zip(&rel)
            .filter(|(r, _)| keep(r))
            .map(|(r, v)| ((r.modes as f64).log2(), log(*v)))
            .unzip()
    };
    let plain = |r: &Row| r.correction_modes == 0;
    let corrected = |r: &Row| r.correction_modes > 0;
    let (x, f1) = column(
        &|r| r.frequencies_hz.first().copied().unwrap_or(f64::NAN),
        &plain,
    );
    let (_, f2) = column(
        &|r| r.frequencies_hz.get(1).copied().unwrap_or(f64::NAN),
        &plain,
    );
    let (_, dev) = column(&|r| r.max_platform_deviation_m, &plain);
    let (_, moment) = column(&|r| r.max_section_moment_nm, &plain);
    let (xc, dev_c) = column(&|r| r.max_platform_deviation_m, &corrected);
    let (_, moment_c) = column(&|r| r.max_section_moment_nm, &corrected);
    let finest = rows.last().map_or(0, |r| r.modes);
    let title = format!("convergence with modes per boom (reference: {finest} modes)");
    let one_percent = vec![-2.0; x.len()];
    let mut series = vec![
        Series {
            label: "f₁",
            x: &x,
            y: &f1,
            style: LineStyle::solid(0),
        },
        Series {
            label: "f₂",
            x: &x,
            y: &f2,
            style: LineStyle::solid(1),
        },
        Series {
            label: "max platform deviation",
            x: &x,
            y: &dev,
            style: LineStyle::solid(2),
        },
        Series {
            label: "max bending moment",
            x: &x,
            y: &moment,
            style: LineStyle::solid(3),
        },
    ];
    if !xc.is_empty() {
        series.push(Series {
            label: "max platform deviation, correction modes",
            x: &xc,
            y: &dev_c,
            style: LineStyle::dashed(2),
        });
        series.push(Series {
            label: "max bending moment, correction modes",
            x: &xc,
            y: &moment_c,
            style: LineStyle::dashed(3),
        });
    }
    series.push(Series {
        label: "1 %",
        x: &x,
        y: &one_percent,
        style: LineStyle::dashed(7),
    });
    let figure = Figure {
        title: &title,
        x_label: "log₂ (modes per boom)",
        y_label: "log₁₀ |relative difference|",
        series,
        zoom: None,
    };
    figure.write_png_and_svg(stem)
}

/// The vibration-control study as CSV: one row per variant.
pub fn control_csv(rows: &[crate::study::control::StudyRow]) -> String {
    let header = [
        "variant",
        "motion_time_s",
        "extra_time_percent",
        "residual_peak_to_peak_m",
        "peak_to_peak_reduction_percent",
        "residual_vibration_peak_to_peak_m",
        "vibration_reduction_percent",
        "residual_peak_acceleration_m_s2",
        "acceleration_reduction_percent",
        "residual_rms_acceleration_m_s2",
        "rms_acceleration_reduction_percent",
        "platform_max_deviation_m",
        "platform_rms_deviation_m",
        "platform_path_error_max_m",
        "platform_path_error_rms_m",
        "platform_path_error_final_m",
        "mode1_hz",
        "mode1_damping_ratio",
        "shaped_frequencies_hz",
    ]
    .map(String::from)
    .into();
    let rows = rows.iter().map(|r| {
        let m = &r.metrics;
        let shaped = r.shaper.as_ref().map_or(String::new(), |s| {
            s.frequencies_hz
                .iter()
                .map(|f| format!("{f:.4}"))
                .collect::<Vec<_>>()
                .join(" ")
        });
        let mode = r.closed_loop_modes.first();
        let numbers = [
            r.motion_time_s,
            r.extra_time_percent,
            m.residual_peak_to_peak_m,
            r.peak_to_peak_reduction_percent,
            m.residual_vibration_peak_to_peak_m,
            r.vibration_reduction_percent,
            m.residual_peak_acceleration_m_s2,
            r.acceleration_reduction_percent,
            m.residual_rms_acceleration_m_s2,
            r.rms_acceleration_reduction_percent,
            m.platform_max_deviation_m,
            m.platform_rms_deviation_m,
            m.platform_path_error_max_m,
            m.platform_path_error_rms_m,
            m.platform_path_error_final_m,
            mode.map_or(f64::NAN, |m| m.frequency_hz),
            mode.map_or(f64::NAN, |m| m.damping_ratio),
        ];
        let mut cells = vec![r.variant.clone()];
        cells.extend(numbers.iter().map(|c| c.to_string()));
        cells.push(shaped);
        cells
    });
    csv_text(std::iter::once(header).chain(rows))
}

/// The residual motion of every variant of the study over its own residual window, against the
/// time since its motion ended: the platform displacement from its final position (px and py
/// panels, mm) and the platform acceleration magnitude.
pub fn write_control_figure(
    stem: &Path,
    rows: &[crate::study::control::StudyRow],
) -> Result<(), FigureError> {
    let mut data: Vec<(Vec<f64>, [Vec<f64>; 3])> = Vec::new();
    for r in rows {
        let Some(run) = &r.run else { continue };
        let p = &run.results.platform;
        let (t, px, py, ax, ay) = (&run.results.time, &p.x, &p.y, &p.ax, &p.ay);
        let [from, to] = r.metrics.residual_window_s;
        let keep: Vec<usize> = (0..t.len())
            .filter(|&i| t[i] >= from && t[i] <= to)
            .collect();
        let (fx, fy) = (
            px.last().copied().unwrap_or(0.0),
            py.last().copied().unwrap_or(0.0),
        );
        data.push((
            keep.iter().map(|&i| t[i] - from).collect(),
            [
                keep.iter().map(|&i| 1e3 * (px[i] - fx)).collect(),
                keep.iter().map(|&i| 1e3 * (py[i] - fy)).collect(),
                keep.iter().map(|&i| ax[i].hypot(ay[i])).collect(),
            ],
        ));
    }
    let specs = [
        (
            "Residual motion: platform X from its final position",
            "P_x - P_x,end [mm]",
        ),
        (
            "Residual motion: platform Y from its final position",
            "P_y - P_y,end [mm]",
        ),
        ("Residual motion: platform acceleration", "|a_P| [m/s²]"),
    ];
    let panels: Vec<Figure> = specs
        .iter()
        .enumerate()
        .map(|(k, (title, y_label))| Figure {
            title,
            x_label: "time since the motion ended [s]",
            y_label,
            series: rows
                .iter()
                .zip(&data)
                .enumerate()
                .map(|(i, (r, (t, y)))| Series {
                    label: &r.variant,
                    x: t,
                    y: &y[k],
                    style: if i == 0 {
                        LineStyle::dashed(0)
                    } else {
                        LineStyle::solid(i)
                    },
                })
                .collect(),
            zoom: None,
        })
        .collect();
    write_panels(stem, &panels, 1, (1200, 420), false)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_frequency_map_and_convergence_tables_keep_their_text() {
        assert_eq!(
            frequency_map_csv(&[0.5, 1.0], &[2.0], &[1.25, f64::NAN], &[1e-7, 3.0]),
            "theta1,theta2,f1_hz,f2_hz\n0.5,2,1.25,0.0000001\n1,2,,3\n"
        );
        let row = crate::study::convergence::ConvergenceRow {
            modes: 4,
            correction_modes: 3,
            frequencies_hz: vec![1.5, 2.25],
            max_platform_deviation_m: 0.001,
            max_deflection_m: -0.0,
            max_bending_moment_nm: 2.5e4,
            max_section_moment_nm: 2.75e4,
            wall_time_s: 0.5,
            steps: 120,
            failure: None,
        };
        assert_eq!(
            convergence_csv(&[row]),
            "modes,correction_modes,f1_hz,f2_hz,f3_hz,f4_hz,max_platform_deviation_m,max_deflection_m,max_bending_moment_nm,max_section_moment_nm,wall_time_s,steps\n\
             4,3,1.5,2.25,NaN,NaN,0.001,-0,25000,27500,0.5,120\n"
        );
    }
}
