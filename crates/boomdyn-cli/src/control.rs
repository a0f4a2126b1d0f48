//! `control`: the vibration-control study of a manoeuvre (uncontrolled, ZV, ZVD, EI, active
//! damping, static and dynamic deflection compensation, alone and with the best shaper): a
//! table, control.csv, control.json, control_platform.png/svg and report.html.

use crate::case::{create_dir, CaseArgs, ReportArgs};
use anyhow::{bail, Result};
use boomdyn::io::output::{write_atomically, write_json};
use boomdyn::io::report::Report;
use boomdyn::io::reports::{control_csv, write_control_figure};
use boomdyn::study::control::control_study;

pub fn cmd_control(case: &CaseArgs, report: &ReportArgs) -> Result<()> {
    let (scenario, origin) = case.scenario("luffing")?;
    if scenario
        .manoeuvre
        .as_ref()
        .is_none_or(|m| m.cylinders.iter().all(|p| p.segments.is_empty()))
    {
        bail!("{origin} has no manoeuvre: the control study needs a [manoeuvre] table (try --preset luffing, unfold or estop)");
    }
    // A refused scenario writes nothing: checked before the folder is made.
    scenario.validate(&origin)?;
    let outputs = [
        "control.csv",
        "control.json",
        "control_platform.png",
        "control_platform.svg",
        "report.html",
    ];
    let outputs = create_dir(case.out(), "control", &outputs, None)?;
    let rows = control_study(&scenario, &origin, &mut |v| eprintln!("running {v} ..."))?;
    write_atomically(
        &case.out().join("control.csv"),
        control_csv(&rows).as_bytes(),
    )?;
    write_json(&case.out().join("control.json"), &rows)?;
    let figure = case.out().join("control_platform");
    write_control_figure(&figure, &rows)?;
    println!(
        "{:<26} {:>7} {:>6} | {:>9} {:>6} | {:>9} {:>6} | {:>9} {:>6} | {:>9} {:>6} | {:>8} {:>8} | mode 1 (closed loop)",
        "variant", "time s", "extra", "p-p mm", "less", "vib mm", "less", "peak m/s2", "less", "rms m/s2", "less", "path mm", "final mm"
    );
    for r in &rows {
        let m = &r.metrics;
        let mode = r.closed_loop_modes.first().map_or(String::new(), |m| {
            format!("{:.3} Hz, {:.1} %", m.frequency_hz, 100.0 * m.damping_ratio)
        });
        println!(
            "{:<26} {:>7.3} {:>5.1}% | {:>9.3} {:>5.1}% | {:>9.3} {:>5.1}% | {:>9.4} {:>5.1}% | {:>9.4} {:>5.1}% | {:>8.3} {:>8.3} | {mode}",
            r.variant,
            r.motion_time_s,
            r.extra_time_percent,
            1e3 * m.residual_peak_to_peak_m,
            r.peak_to_peak_reduction_percent,
            1e3 * m.residual_vibration_peak_to_peak_m,
            r.vibration_reduction_percent,
            m.residual_peak_acceleration_m_s2,
            r.acceleration_reduction_percent,
            m.residual_rms_acceleration_m_s2,
            r.rms_acceleration_reduction_percent,
            1e3 * m.platform_path_error_max_m,
            1e3 * m.platform_path_error_final_m,
        );
    }
    eprintln!(
        "wrote control.csv, control.json and control_platform.png/svg to {}",
        case.out().display()
    );
    if !report.no_report {
        let path = Report::control(&scenario, &origin, &rows)?
            .with_summary(&rows)?
            .with_figure_files(&[figure.with_extension("svg")])?
            .write(case.out())?;
        eprintln!("wrote {}", path.display());
    }
    outputs.complete()?;
    for r in &rows {
        if let Some(e) = &r.failure {
            bail!("{} run: {e}", r.variant);
        }
    }
    Ok(())
}
