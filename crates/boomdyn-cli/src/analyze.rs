//! `modes`, `map` and `convergence`: natural modes at a pose, frequencies over the working
//! range, and the convergence of the results with the number of modes.

use crate::case::{create_dir, load, CaseArgs, ReportArgs, RunArgs, ScenarioArgs};
use anyhow::{bail, Result};
use boomdyn::analysis::CylinderModel;
use boomdyn::io::output::{write_atomically, write_json};
use boomdyn::io::report::Report;
use boomdyn::io::reports::{
    convergence_csv, frequency_map_csv, modes_csv, relative_to_finest, write_convergence,
    write_frequency_map, write_mode_shapes,
};
use boomdyn::model::Formulation;
use boomdyn::study::convergence::convergence_study;
use boomdyn::study::modes::{frequency_map, modes as modes_of, ModesError};
use boomdyn::study::sweep::Shard;
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;
use std::path::Path;
use std::time::Instant;

#[derive(Serialize)]
struct ModesReport<'a> {
    scenario: &'a boomdyn::study::Scenario,
    formulation: Formulation,
    cylinders: CylinderModel,
    equilibrium: &'a boomdyn::analysis::Equilibrium,
    coordinates: &'a [String],
    stiffness_asymmetry: f64,
    bases: Vec<boomdyn::model::BoomBasis>,
    modes: &'a [boomdyn::analysis::NaturalMode],
}

/// "2" for a plain basis, "2+5c" with five correction modes in all.
fn basis_label(r: &boomdyn::study::convergence::ConvergenceRow) -> String {
    if r.correction_modes == 0 {
        r.modes.to_string()
    } else {
        format!("{}+{}c", r.modes, r.correction_modes)
    }
}

/// `boomdyn modes`.
pub fn cmd_modes(
    case: &CaseArgs,
    report: &ReportArgs,
    pose: Option<&[f64]>,
    cylinders: CylinderModel,
    count: usize,
) -> Result<()> {
    let (mut scenario, origin) = case.scenario("hold")?;
    let analysis = match modes_of(&scenario, &origin, pose, cylinders) {
        Err(ModesError::Pose { found, expected }) => {
            bail!("--pose has {found} angles: expected {expected} (one per boom, rad)")
        }
        other => other?,
    };
    if let Some(p) = pose {
        // The scenario as analysed, for modes.json (the length was checked).
        scenario.initial.theta = p.to_vec();
    }
    let theta = &scenario.initial.theta;
    let (eq, names, modes) = (
        &analysis.equilibrium,
        analysis.coordinate_names(),
        &analysis.modes,
    );
    println!(
        "natural modes at theta = {:?} rad, {} formulation, cylinders {}:",
        theta,
        scenario.formulation,
        match cylinders {
            CylinderModel::Locked => "locked",
            CylinderModel::Passive => "passive",
        }
    );
    let bases = analysis.bases();
    if bases
        .iter()
        .any(|b| !b.correction_frequencies_hz.is_empty() || b.family != Default::default())
    {
        for b in &bases {
            println!("  {}", b.describe());
        }
    }
    println!(
        "{:>4}  {:>12}  {:>13}  dominant coordinates (share of modal kinetic energy)",
        "mode", "frequency Hz", "damping ratio"
    );
    for (i, m) in modes.iter().take(count).enumerate() {
        let f = match (m.frequency_hz, m.growth_rate) {
            (Some(f), _) => format!("{f:12.3}"),
            (None, Some(g)) => format!("unstable {g:.3}/s"),
            _ => "-".into(),
        };
        let dominant: Vec<String> = m
            .dominant
            .iter()
            .map(|(n, s)| format!("{n} {:.0}%", 100.0 * s))
            .collect();
        println!(
            "{:>4}  {f:>12}  {:>13.3e}  {}",
            i + 1,
            m.damping_ratio,
            dominant.join(", ")
        );
    }
    let outputs = [
        "modes.csv",
        "modes.json",
        "mode_shapes.png",
        "mode_shapes.svg",
        "report.html",
    ];
    let folder = create_dir(case.out(), "modes", &outputs, None)?;
    write_atomically(
        &case.out().join("modes.csv"),
        modes_csv(modes, names).as_bytes(),
    )?;
    let modes_report = ModesReport {
        scenario: &scenario,
        formulation: scenario.formulation,
        cylinders,
        equilibrium: eq,
        coordinates: names,
        stiffness_asymmetry: analysis.stiffness_asymmetry(),
        bases: analysis.bases(),
        modes,
    };
    write_json(&case.out().join("modes.json"), &modes_report)?;
    let shapes = case.out().join("mode_shapes");
    write_mode_shapes(&shapes, &analysis, 4)?;
    eprintln!(
        "wrote modes.csv, modes.json and mode_shapes.png/.svg to {}",
        case.out().display()
    );
    if !report.no_report {
        let path = Report::modes(&scenario, &origin, &analysis, count.min(6))
            .with_summary(&modes_report)?
            .with_figure_files(&[shapes.with_extension("svg")])?
            .write(case.out())?;
        eprintln!("wrote {}", path.display());
    }
    folder.complete()
}

/// A range "a:b" of `n` points.
pub fn grid(range: (f64, f64), n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| range.0 + (range.1 - range.0) * i as f64 / (n.max(2) - 1) as f64)
        .collect()
}

/// Parse "a:b" (rad).
pub fn parse_range(s: &str) -> Result<(f64, f64), String> {
    let (a, b) = s
        .split_once(':')
        .ok_or_else(|| format!("{s:?}: expected a range like 1.2:2.4"))?;
    let a: f64 = a
        .trim()
        .parse()
        .map_err(|_| format!("{s:?}: {a:?} is not a number"))?;
    let b: f64 = b
        .trim()
        .parse()
        .map_err(|_| format!("{s:?}: {b:?} is not a number"))?;
    if !(a.is_finite() && b.is_finite() && a < b) {
        return Err(format!("{s:?}: expected finite bounds with lower < upper"));
    }
    Ok((a, b))
}

/// `boomdyn map`.
pub fn cmd_map(
    case: &CaseArgs,
    cylinders: CylinderModel,
    theta1: (f64, f64),
    theta2: (f64, f64),
    points: usize,
) -> Result<()> {
    if !(2..=201).contains(&points) {
        bail!("--grid {points}: expected 2 to 201 points per angle");
    }
    let (scenario, origin) = case.scenario("hold")?;
    let t1 = grid(theta1, points);
    let t2 = grid(theta2, points);
    let start = Instant::now();
    let (f1, f2) = frequency_map(&scenario, &origin, cylinders, &t1, &t2)?;
    let failed = f1.iter().filter(|v| !v.is_finite()).count();
    eprintln!(
        "{} poses in {:.2} s on {}; {failed} without a stable equilibrium",
        f1.len(),
        start.elapsed().as_secs_f64(),
        threads(rayon::current_num_threads())
    );
    let outputs = [
        "frequency_map.csv",
        "frequency_map.png",
        "frequency_map.svg",
    ];
    let folder = create_dir(case.out(), "map", &outputs, None)?;
    write_atomically(
        &case.out().join("frequency_map.csv"),
        frequency_map_csv(&t1, &t2, &f1, &f2).as_bytes(),
    )?;
    write_frequency_map(&case.out().join("frequency_map"), &t1, &t2, &f1, &f2)?;
    let range = |v: &[f64]| {
        let f: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
        (
            f.iter().copied().fold(f64::INFINITY, f64::min),
            f.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        )
    };
    let (a, b) = (range(&f1), range(&f2));
    println!(
        "f1 from {:.2} to {:.2} Hz, f2 from {:.2} to {:.2} Hz",
        a.0, a.1, b.0, b.1
    );
    eprintln!(
        "wrote frequency_map.csv and frequency_map.png/.svg to {}",
        case.out().display()
    );
    folder.complete()
}

/// `boomdyn convergence`.
pub fn cmd_convergence(
    source: &ScenarioArgs,
    run: &RunArgs,
    out: &Path,
    modes: &[usize],
    corrections: bool,
) -> Result<()> {
    if modes.len() < 2 || modes.contains(&0) {
        bail!("--modes: expected at least two mode counts >= 1, e.g. 1,2,4,8");
    }
    let mut modes = modes.to_vec();
    modes.sort_unstable();
    modes.dedup();
    let modes = &modes[..];
    let (scenario, origin) = load(source, None, Some(run), "hold")?;
    if scenario.formulation == Formulation::Rigid {
        bail!("formulation = \"rigid\": a convergence study needs \"full\" or \"paper\"");
    }
    let runs = modes.len() + if corrections { modes.len() - 1 } else { 0 };
    let bar = ProgressBar::new(runs as u64);
    bar.set_style(
        ProgressStyle::with_template("[{bar:30}] {msg} ({elapsed})").expect("static template"),
    );
    let rows = convergence_study(&scenario, &origin, modes, corrections, &mut |n| {
        bar.set_message(format!("{n} modes per boom"));
        bar.inc(1);
    })?;
    bar.finish_and_clear();
    let dev: Vec<f64> = rows.iter().map(|r| r.max_platform_deviation_m).collect();
    let f1: Vec<f64> = rows.iter().map(|r| r.frequencies_hz[0]).collect();
    let f2: Vec<f64> = rows.iter().map(|r| r.frequencies_hz[1]).collect();
    let (rd, r1, r2) = (
        relative_to_finest(&dev),
        relative_to_finest(&f1),
        relative_to_finest(&f2),
    );
    println!(
        "{:>7}  {:>10}  {:>10}  {:>10}  {:>10}  {:>14}  {:>14}  {:>14}  {:>14}  {:>9}",
        "modes",
        "f1 Hz",
        "f2 Hz",
        "f3 Hz",
        "f4 Hz",
        "max dev P m",
        "max defl. m",
        "max EIv'' N m",
        "max |M| N m",
        "wall s"
    );
    for r in &rows {
        let f = &r.frequencies_hz;
        println!(
            "{:>7}  {:>10.3}  {:>10.3}  {:>10.3}  {:>10.3}  {:>14.6e}  {:>14.6e}  {:>14.6e}  {:>14.6e}  {:>9.3}{}",
            basis_label(r),
            f[0],
            f[1],
            f[2],
            f[3],
            r.max_platform_deviation_m,
            r.max_deflection_m,
            r.max_bending_moment_nm,
            r.max_section_moment_nm,
            r.wall_time_s,
            r.failure
                .as_ref()
                .map(|e| format!("  FAILED: {e}"))
                .unwrap_or_default()
        );
    }
    if corrections {
        println!("n+Nc: n dynamic modes per boom and N correction modes in all");
    }
    println!("max EIv'': bending moment of the mode series; max |M|: by force summation");
    // The finest row is the reference itself: it does not count.
    let first_within = |rel: &[f64], with: bool| {
        rows.iter()
            .zip(rel)
            .take(rows.len() - 1)
            .filter(|(r, _)| (r.correction_modes > 0) == with)
            .find(|(_, e)| **e <= 0.01)
            .map(|(r, _)| r.modes)
    };
    let finest = rows.last().map_or(0, |r| r.modes);
    let bases: &[(bool, &str)] = if corrections {
        &[(false, ""), (true, " with correction modes")]
    } else {
        &[(false, "")]
    };
    for &(with, label) in bases {
        for (what, rel) in [("platform deviation", &rd), ("f1", &r1), ("f2", &r2)] {
            match first_within(rel, with) {
                Some(n) => println!(
                    "{what}: within 1 % of the {finest}-mode value from {n} modes per boom{label}"
                ),
                None => println!("{what}: not within 1 % of the {finest}-mode value{label}"),
            }
        }
    }
    let outputs = [
        "convergence.csv",
        "convergence.json",
        "convergence.png",
        "convergence.svg",
    ];
    let folder = create_dir(out, "convergence", &outputs, None)?;
    write_atomically(
        &out.join("convergence.csv"),
        convergence_csv(&rows).as_bytes(),
    )?;
    write_json(&out.join("convergence.json"), &rows)?;
    if rows.len() >= 2 {
        write_convergence(&out.join("convergence"), &rows)?;
    }
    eprintln!(
        "wrote convergence.csv, convergence.json and convergence.png/.svg to {}",
        out.display()
    );
    folder.complete()?;
    if let Some(r) = rows.iter().find(|r| r.failure.is_some()) {
        bail!(
            "the run with {} modes failed: {}",
            r.modes,
            r.failure.as_deref().unwrap_or("")
        );
    }
    Ok(())
}

/// `boomdyn sweep`.
pub fn cmd_sweep(path: &std::path::Path, shard: Shard, out: &std::path::Path) -> Result<()> {
    let study = boomdyn::io::read_sweep(path)?;
    let total = study.cases.len();
    let part = if shard.is_whole() {
        String::new()
    } else {
        format!(", shard {shard}")
    };
    eprintln!(
        "{total} cases{part} on {}",
        threads(rayon::current_num_threads())
    );
    let bar = ProgressBar::new(0);
    bar.set_style(
        ProgressStyle::with_template("[{bar:40}] {pos}/{len} cases ({elapsed}, ETA {eta})")
            .expect("static template")
            .progress_chars("=> "),
    );
    let start = Instant::now();
    // A signal removes this process's temporary files there (sweep.csv's, while it is
    // written); the journal keeps every finished case.
    crate::interrupt::watch(out);
    let tally = boomdyn::io::run_study(&study, out, shard, &|done, of| {
        bar.set_length(of as u64);
        bar.set_position(done as u64)
    })?;
    bar.finish_and_clear();
    eprintln!(
        "{} cases run now ({} done before) in {:.2} s; {} failed; wrote {}",
        tally.ran,
        tally.rows - tally.ran,
        start.elapsed().as_secs_f64(),
        tally.failed,
        out.join(boomdyn::io::sweep::TABLE).display()
    );
    Ok(())
}

pub fn cmd_sweep_merge(dirs: &[std::path::PathBuf], out: &std::path::Path) -> Result<()> {
    crate::interrupt::watch(out);
    let tally = boomdyn::io::merge_shards(dirs, out)?;
    eprintln!(
        "{} cases from {} shards, {} failed; wrote {}",
        tally.rows,
        dirs.len(),
        tally.failed,
        out.join(boomdyn::io::sweep::TABLE).display()
    );
    Ok(())
}

/// "1 thread", "2 threads".
fn threads(n: usize) -> String {
    if n == 1 {
        "1 thread".into()
    } else {
        format!("{n} threads")
    }
}
