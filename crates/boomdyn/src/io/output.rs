//! Output files: time series as CSV, summaries as JSON, each written completely or not at all
//! (to a temporary name in the same folder, then renamed). Numbers are written in Rust's
//! shortest round-trip form, which parses back to the same values.

use crate::analysis::checks::{restoring_moments, Check, Stability, StabilitySpec};
use crate::analysis::loads::{LoadEnvelope, LoadSampler, DEFAULT_SECTIONS};
use crate::analysis::metrics::MotionMetrics;
use crate::analysis::Deviations;
use crate::model::Model;
use crate::simulation::{Results, RunResult};
use crate::solve::SolverStatistics;
use crate::study::case::ShaperTuning;
use crate::study::Scenario;
use serde::Serialize;
use std::io::{self, Write};
use std::path::{Path, PathBuf};

/// An output file could not be written.
#[derive(Debug, thiserror::Error)]
#[error("cannot write {path}: {source}")]
pub struct OutputError {
    /// The file.
    pub path: PathBuf,
    /// The I/O error.
    pub source: io::Error,
}

/// The ending of the temporary files of [`write_atomically`].
const TEMPORARY_SUFFIX: &str = ".boomdyn.tmp";

/// The process id in the name of a temporary file of [`write_atomically`], if it is one.
fn temporary_owner(name: &str) -> Option<u32> {
    let inner = name.strip_prefix('.')?.strip_suffix(TEMPORARY_SUFFIX)?;
    // NAME.PID.RANDOM: the id is the second field from the end (NAME may hold dots).
    let mut fields = inner.rsplit('.');
    let _random = fields.next()?;
    fields.next()?.parse().ok()
}

/// Remove the files `names` from `dir` where they exist: the outputs of an earlier run of the
/// same command, so that the folder never holds a mixture of two runs (a run killed after
/// writing its first file leaves that file and none of the old ones beside it).
pub fn remove_outputs(dir: &Path, names: &[&str]) -> Result<(), OutputError> {
    for name in names {
        let path = dir.join(name);
        match std::fs::remove_file(&path) {
            Ok(()) => {}
            Err(e) if e.kind() == io::ErrorKind::NotFound => {}
            Err(source) => return Err(OutputError { path, source }),
        }
    }
    Ok(())
}

/// The marker of an output folder, written by [`begin_outputs`] and [`complete_outputs`]: which
/// command writes there, which files are its outputs, and whether they are all written.
pub const MARKER: &str = "outputs.json";

/// The content of [`MARKER`].
#[derive(Debug, Clone, PartialEq, Eq, Serialize, serde::Deserialize)]
pub struct OutputMarker {
    /// The command that writes the folder (`run`, `compare`, ...).
    pub command: String,
    /// Whether every output of the command was written: written last, after them, so that a
    /// folder whose marker says false (or has none) holds an unfinished run.
    pub complete: bool,
    /// The output files of the run, names inside the folder (while it runs: every file it may
    /// write and those of the run before it, so that a kill at any point leaves a marker that
    /// names every file the next run must remove).
    pub files: Vec<String>,
}

/// Whether `name` is a plain file name inside an output folder (no folder part, not the
/// marker): what a marker may name for removal.
fn plain_output_name(name: &str) -> bool {
    let mut parts = Path::new(name).components();
    matches!(
        (parts.next(), parts.next()),
        (Some(std::path::Component::Normal(n)), None) if n == name && name != MARKER
    )
}

/// The marker of `dir`, if it has one that can be read.
pub fn read_marker(dir: &Path) -> Option<OutputMarker> {
    let text = std::fs::read_to_string(dir.join(MARKER)).ok()?;
    serde_json::from_str(&text).ok()
}

/// Start `command`'s outputs `names` in `dir` (made ready by [`prepare_folder`]): the marker
/// says complete = false and names them and the files of the marker before it; then those files
/// are removed. A kill at any point from here leaves a folder whose marker says it is not
/// complete and names every file the next run removes: outputs of two runs never stand side
/// by side under a complete marker. Files not named (the user's own) stay.
pub fn begin_outputs(dir: &Path, command: &str, names: &[String]) -> Result<(), OutputError> {
    let mut files: Vec<String> = names.to_vec();
    if let Some(old) = read_marker(dir) {
        files.extend(old.files);
    }
    files.retain(|n| plain_output_name(n));
    files.sort();
    files.dedup();
    let marker = OutputMarker {
        command: command.to_string(),
        complete: false,
        files: files.clone(),
    };
    write_json(&dir.join(MARKER), &marker)?;
    let names: Vec<&str> = files.iter().map(String::as_str).collect();
    remove_outputs(dir, &names)
}

/// Mark `command`'s outputs in `dir` complete, last: the marker names those of `names` that
/// were written.
pub fn complete_outputs(dir: &Path, command: &str, names: &[String]) -> Result<(), OutputError> {
    let mut files: Vec<String> = names
        .iter()
        .filter(|n| plain_output_name(n) && dir.join(n).is_file())
        .cloned()
        .collect();
    files.sort();
    files.dedup();
    let marker = OutputMarker {
        command: command.to_string(),
        complete: true,
        files,
    };
    write_json(&dir.join(MARKER), &marker)
}

/// Remove the temporary files of this process from `dir` (on an interruption: the files a write
/// in progress would have renamed into place). Errors are ignored: this is a last clean-up.
pub fn remove_own_temporaries(dir: &Path) {
    let own = std::process::id();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        if temporary_owner(&entry.file_name().to_string_lossy()) == Some(own) {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

/// Make the output folder `dir` ready before any work is done: create it, remove the temporary
/// files that killed runs left there (those of processes no longer running; Linux, by
/// `/proc`), and check that a file can be written into it, so that an unwritable folder is
/// found before the simulation, not after it.
pub fn prepare_folder(dir: &Path) -> Result<(), OutputError> {
    let fail = |source| OutputError {
        path: dir.to_owned(),
        source,
    };
    std::fs::create_dir_all(dir).map_err(fail)?;
    if Path::new("/proc/self").exists() {
        for entry in std::fs::read_dir(dir).map_err(fail)?.flatten() {
            let name = entry.file_name();
            let Some(pid) = temporary_owner(&name.to_string_lossy()) else {
                continue;
            };
            if !Path::new("/proc").join(pid.to_string()).exists() {
                let _ = std::fs::remove_file(entry.path());
            }
        }
    }
    tempfile::Builder::new()
        .prefix(".boomdyn-write-check.")
        .tempfile_in(dir)
        .map(drop)
        .map_err(fail)
}

/// Write `bytes` to `path` through a temporary file in the same folder and a rename, so that
/// readers see the old file or the complete new one, never a part.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    write_atomically_with(path, |w| w.write_all(bytes))
}

/// [`write_atomically`] with the content written by `write` into a buffered writer of the
/// temporary file, so that a large file is never held in memory.
pub fn write_atomically_with(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> io::Result<()>,
) -> Result<(), OutputError> {
    let fail = |source| OutputError {
        path: path.to_owned(),
        source,
    };
    if path.file_name().is_none() {
        return Err(fail(io::Error::other("path has no file name")));
    }
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let mut builder = tempfile::Builder::new();
    // `.NAME.PID.RANDOM.tmp`: a file left by a killed run is recognised and removed by the
    // next [`prepare_folder`] once its process is gone.
    let prefix = format!(
        ".{}.{}.",
        path.file_name().unwrap_or_default().to_string_lossy(),
        std::process::id()
    );
    builder.prefix(&prefix).suffix(TEMPORARY_SUFFIX);
    // The same permissions as a file created with `File::create` (0o666 less the umask), not
    // the temporary file's private 0o600.
    #[cfg(unix)]
    builder.permissions(std::os::unix::fs::PermissionsExt::from_mode(0o666));
    let mut file = builder.tempfile_in(dir).map_err(fail)?;
    {
        let mut buffered = io::BufWriter::new(file.as_file_mut());
        write(&mut buffered).map_err(fail)?;
        buffered.flush().map_err(fail)?;
    }
    file.as_file().sync_all().map_err(fail)?;
    // On failure the temporary file is removed when the returned one is dropped.
    file.persist(path).map_err(|e| fail(e.error))?;
    Ok(())
}

/// The results as CSV text: a header line of column names ([`Results::columns`]), then one
/// row per sample, every number in Rust's shortest round-trip form.
pub fn results_csv(results: &Results) -> String {
    use std::fmt::Write as _;
    let columns = results.columns();
    let bytes = Vec::with_capacity(results.len() * columns.len() * 12);
    let mut w = csv::WriterBuilder::new().from_writer(bytes);
    // Writing into memory cannot fail, and every cell is ASCII.
    w.write_record(columns.iter().map(|c| c.name.as_str()))
        .expect("CSV into memory");
    let mut cell = String::new();
    for i in 0..results.len() {
        for col in &columns {
            cell.clear();
            let _ = write!(cell, "{}", col.values[i]);
            w.write_field(&cell).expect("CSV into memory");
        }
        w.write_record(None::<&[u8]>).expect("CSV into memory");
    }
    String::from_utf8(w.into_inner().expect("CSV into memory")).expect("ASCII cells")
}

/// Write the results to `path` as CSV.
pub fn write_results(path: &Path, results: &Results) -> Result<(), OutputError> {
    write_atomically(path, results_csv(results).as_bytes())
}

/// Write the internal loads of `results`, a run of `model`, to `path` as CSV (loads.csv), sample
/// by sample without storing them: `t [s]`, then for every section `b{k}@{x}m:N [N]`,
/// `:V [N]`, `:M [N*m]` (force summation) and `:EIv'' [N*m]` (mode series), with k the boom
/// from 1 and x the abscissa in m; for every joint `joint{k}:Fx [N]`, `:Fy [N]`, `:M [N*m]`
/// (the balance residual); `chassis:Fx [N]`, `:Fy [N]`, `:M_O [N*m]`; and with a `stability`
/// table `tipping@{x}m:restoring [N*m]` for both tipping lines (wind and manual force
/// included). Numbers in their shortest round-trip form (ryu's).
pub fn write_loads(
    path: &Path,
    model: &Model,
    results: &Results,
    stability: Option<&StabilitySpec>,
) -> Result<(), OutputError> {
    let workers = std::thread::available_parallelism().map_or(1, |n| n.get());
    write_atomically_with(path, |out| {
        write_loads_to(
            out,
            model,
            results,
            stability,
            workers.min(LOADS_WORKERS),
            LOADS_CHUNK_ROWS,
        )
    })
}

/// Rows of loads.csv evaluated and formatted as one piece of work.
const LOADS_CHUNK_ROWS: usize = 512;

/// At most this many threads evaluate and format loads.csv.
const LOADS_WORKERS: usize = 4;

/// loads.csv into `out`: the header, then the rows in chunks of `chunk_rows` samples, each
/// evaluated and formatted by one of `workers` threads (chunk c by thread c mod `workers`, each
/// with a sampler of its own) and written in order as it comes. Every row's bytes depend on
/// its sample alone (the loads have the same bits through the kernel or the generic code), so
/// the file is the same for any number of workers. Formatting the numbers is most of the work
/// of this file (71 MB for `hold` over 10 s at its 0.5 ms samples), which one core did alone
/// before. At most two chunks per worker wait for the writer.
fn write_loads_to(
    out: &mut dyn Write,
    model: &Model,
    results: &Results,
    stability: Option<&StabilitySpec>,
    workers: usize,
    chunk_rows: usize,
) -> io::Result<()> {
    let sampler = LoadSampler::new(model, DEFAULT_SECTIONS);
    let mut names = vec!["t [s]".to_string()];
    for s in sampler.sections() {
        let at = format!("b{}@{:.4}m", s.boom, s.abscissa);
        for (q, unit) in [("N", "N"), ("V", "N"), ("M", "N*m"), ("EIv''", "N*m")] {
            names.push(format!("{at}:{q} [{unit}]"));
        }
    }
    for k in 1..=model.booms.len() {
        for (q, unit) in [("Fx", "N"), ("Fy", "N"), ("M", "N*m")] {
            names.push(format!("joint{k}:{q} [{unit}]"));
        }
    }
    for (q, unit) in [("Fx", "N"), ("Fy", "N"), ("M_O", "N*m")] {
        names.push(format!("chassis:{q} [{unit}]"));
    }
    for x in stability.iter().flat_map(|s| s.tipping_lines) {
        names.push(format!("tipping@{x:.4}m:restoring [N*m]"));
    }
    let mut header = csv::WriterBuilder::new().from_writer(Vec::new());
    header.write_record(&names)?;
    out.write_all(&header.into_inner().map_err(|e| e.into_error())?)?;
    let chunk_rows = chunk_rows.max(1);
    let chunks = results.len().div_ceil(chunk_rows);
    let columns = names.len();
    let format = |sampler: &mut LoadSampler, chunk: usize| -> io::Result<Vec<u8>> {
        let rows = chunk * chunk_rows..results.len().min((chunk + 1) * chunk_rows);
        let mut w = csv::WriterBuilder::new().from_writer(Vec::new());
        let mut row: Vec<f64> = Vec::with_capacity(columns);
        for i in rows {
            let s = sampler.sample(results, i);
            row.clear();
            row.push(s.time);
            row.extend(s.sections.iter().flatten());
            for j in &s.joints {
                row.extend([j.force[0], j.force[1], j.moment]);
            }
            row.extend(s.chassis_force);
            row.push(s.chassis_moment);
            if let Some(spec) = stability {
                row.extend(restoring_moments(s, spec, model.gravity, true));
            }
            write_row(&mut w, &row)?;
        }
        w.into_inner().map_err(|e| e.into_error())
    };
    if workers <= 1 || chunks <= 1 {
        let mut sampler = sampler;
        for chunk in 0..chunks {
            out.write_all(&format(&mut sampler, chunk)?)?;
        }
        return Ok(());
    }
    drop(sampler);
    std::thread::scope(|scope| {
        let format = &format;
        let pieces: Vec<_> = (0..workers)
            .map(|worker| {
                let (send, receive) = std::sync::mpsc::sync_channel(2);
                scope.spawn(move || {
                    let mut sampler = LoadSampler::new(model, DEFAULT_SECTIONS);
                    for chunk in (worker..chunks).step_by(workers) {
                        // A writer that stopped (an error) takes no more.
                        if send.send(format(&mut sampler, chunk)).is_err() {
                            break;
                        }
                    }
                });
                receive
            })
            .collect();
        for chunk in 0..chunks {
            let piece = pieces[chunk % workers]
                .recv()
                .map_err(|_| io::Error::other("a thread formatting loads.csv stopped"))??;
            out.write_all(&piece)?;
        }
        Ok(())
    })
}

/// One row of numbers in the shortest form that parses back to the same value (ryu's, which
/// writes `9.8e-11` and `0.0` where `{}` writes all the digits and `0`).
fn write_row<W: Write>(w: &mut csv::Writer<W>, row: &[f64]) -> io::Result<()> {
    let mut buffer = ryu::Buffer::new();
    for &v in row {
        w.write_field(buffer.format(v))?;
    }
    w.write_record(None::<&[u8]>)?;
    Ok(())
}

/// What one run did, for summary.json.
#[derive(Debug, Clone, Serialize)]
pub struct RunReport {
    /// Formulation integrated.
    pub formulation: String,
    /// Integration method.
    pub method: String,
    /// Solver work.
    pub statistics: SolverStatistics,
    /// Wall time of the integration (s).
    pub wall_time_s: f64,
    /// Simulated time per wall time.
    pub real_time_factor: f64,
    /// Time reached (s): the end of the run, or the time the solver's error names (which can
    /// lie after the last sample).
    pub t_reached: f64,
    /// Samples written.
    pub samples: usize,
    /// The solver's error if the run stopped early.
    pub failure: Option<String>,
    /// Hold or given preloads of the cylinders (N).
    pub preloads: Vec<f64>,
    /// The static start of each hydraulic cylinder: the holding spool position and the chamber
    /// pressures (Pa) at t = 0; left out when no cylinder is hydraulic.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub hydraulic_start: Vec<crate::study::HydraulicStart>,
}

impl RunReport {
    /// This report with the hydraulic cylinders' static starts.
    pub fn with_hydraulic_start(mut self, start: &[crate::study::HydraulicStart]) -> RunReport {
        self.hydraulic_start = start.to_vec();
        self
    }

    /// Report of `run` of `formulation` with cylinder `preloads` (N).
    pub fn new(run: &RunResult, formulation: &str, preloads: Vec<f64>) -> RunReport {
        let t_reached = run
            .failure
            .as_ref()
            .map_or(run.results.t_reached(), |e| e.time_reached());
        RunReport {
            formulation: formulation.to_string(),
            method: run.method.to_string(),
            statistics: run.statistics,
            wall_time_s: run.wall_time,
            real_time_factor: if run.wall_time > 0.0 {
                t_reached / run.wall_time
            } else {
                f64::INFINITY
            },
            t_reached,
            samples: run.results.len(),
            failure: run.failure.as_ref().map(|e| e.to_string()),
            preloads,
            hydraulic_start: Vec::new(),
        }
    }
}

/// summary.json of `boomdyn run`.
#[derive(Debug, Clone, Serialize)]
pub struct RunSummary<'a> {
    /// The scenario as run (after command-line overrides).
    pub scenario: &'a Scenario,
    /// The run.
    pub run: RunReport,
    /// The rigid, ideally tracked twin the metrics compare with.
    pub ideal: RunReport,
    /// The manoeuvre's metrics.
    pub metrics: MotionMetrics,
    /// How the input shaper was tuned, if shaping is on.
    pub shaper: Option<ShaperTuning>,
    /// The design checks.
    pub checks: Vec<Check>,
    /// The envelope of the internal loads.
    pub loads: LoadEnvelope,
    /// The stability of the machine, with a `[stability]` table.
    pub stability: Option<Stability>,
}

/// summary.json of `boomdyn compare`.
#[derive(Debug, Clone, Serialize)]
pub struct CompareSummary<'a> {
    /// The scenario as run (after command-line overrides).
    pub scenario: &'a Scenario,
    /// The flexible run.
    pub flexible: RunReport,
    /// The rigid run.
    pub rigid: RunReport,
    /// Flexible minus rigid.
    pub deviations: Deviations,
    /// The manoeuvre's metrics of the flexible run against the rigid one.
    pub metrics: MotionMetrics,
    /// How the input shaper was tuned, if shaping is on.
    pub shaper: Option<ShaperTuning>,
    /// The design checks of the flexible run.
    pub checks: Vec<Check>,
    /// The envelope of the internal loads of the flexible run.
    pub loads: LoadEnvelope,
    /// The stability of the machine, with a `[stability]` table.
    pub stability: Option<Stability>,
    /// Total wall time of both runs and the outputs (s).
    pub wall_time_s: f64,
}

/// Serialize `value` as pretty JSON into `path`.
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), OutputError> {
    let text = serde_json::to_string_pretty(value).map_err(|e| OutputError {
        path: path.to_owned(),
        source: io::Error::other(e),
    })?;
    write_atomically(path, text.as_bytes())
}

/// The seed paper's Figs. 3-6 from a flexible and a rigid run, as `fig3_theta2`, `fig4_px`,
/// `fig5_q11` and `fig6_dtheta2` (PNG and SVG) in `dir`. `label` names the flexible run.
pub fn write_paper_figures(
    dir: &Path,
    flexible: &Results,
    rigid: &Results,
    label: &str,
) -> Result<Vec<PathBuf>, crate::io::figure::FigureError> {
    use crate::io::figure::{Figure, LineStyle, Series};
    fn theta2(r: &Results) -> &[f64] {
        r.booms.get(1).map_or(&[], |b| &b.angle)
    }
    fn dtheta2(r: &Results) -> &[f64] {
        r.booms.get(1).map_or(&[], |b| &b.angular_velocity)
    }
    fn px(r: &Results) -> &[f64] {
        &r.platform.x
    }
    fn q11(r: &Results) -> &[f64] {
        r.booms
            .first()
            .and_then(|b| b.modes.first())
            .map_or(&[], |m| &m.coordinate)
    }
    let (tf, tr) = (&flexible.time, &rigid.time);
    let flex_label = format!("flexible ({label})");
    type Channel = fn(&Results) -> &[f64];
    let specs: [(&str, &str, &str, Channel, bool); 4] = [
        (
            "fig3_theta2",
            "Fig. 3: angle of boom 2",
            "θ₂ [rad]",
            theta2,
            true,
        ),
        (
            "fig4_px",
            "Fig. 4: X coordinate of the platform P",
            "P_x [m]",
            px,
            true,
        ),
        (
            "fig5_q11",
            "Fig. 5: modal coordinate q₁₁ of boom 1",
            "q₁₁ [m]",
            q11,
            false,
        ),
        (
            "fig6_dtheta2",
            "Fig. 6: angular velocity of boom 2",
            "dθ₂/dt [rad/s]",
            dtheta2,
            true,
        ),
    ];
    let mut written = Vec::new();
    for (stem, title, y_label, channel, with_rigid) in specs {
        let yf = channel(flexible);
        if yf.is_empty() {
            // q1_1 does not exist when boom 1 has no modes, nor theta2 with one boom: that
            // figure is left out.
            continue;
        }
        let yr = channel(rigid);
        let mut series = vec![Series {
            label: &flex_label,
            x: tf,
            y: yf,
            style: LineStyle::solid(0),
        }];
        if with_rigid {
            series.push(Series {
                label: "rigid",
                x: tr,
                y: yr,
                style: LineStyle::dashed(1),
            });
        }
        // Vibrations of 79-296 Hz fill a 5 s chart solid: show the first 0.1 s magnified too.
        let t_end = tf.last().copied().unwrap_or(0.0);
        let figure = Figure {
            title,
            x_label: "t [s]",
            y_label,
            series,
            zoom: (t_end > 0.5).then_some((0.0, 0.1, "the first 0.1 s, magnified")),
        };
        let path = dir.join(stem);
        figure.write_png_and_svg(&path)?;
        written.push(path);
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// loads.csv has the same bytes whether one thread writes it or several, with chunks that
    /// split the samples unevenly (one row, seven rows, more rows than samples); every row is
    /// its own sample's (the time and the loads of an independent sampler at that sample), with
    /// a value for every column of the header.
    #[test]
    fn loads_csv_is_the_same_for_any_number_of_threads_and_chunks() {
        // With a chassis, as a scenario file gives it: two tipping columns more.
        let mut text = Scenario::preset("knuckle").unwrap().to_toml().unwrap();
        text.push_str(
            "[stability]\nchassis_mass = 8000.0\nchassis_centre_of_gravity = [-0.5, -1.0]\n\
             tipping_lines = [-2.5, 2.5]\nground_level = -2.0\nwind_speed = 12.5\n\
             air_density = 1.25\nplatform_drag_area = 1.0\nboom_drag_width = 0.3\n\
             manual_force = 200.0\nmanual_force_height = 1.1\n",
        );
        let mut scenario = Scenario::from_toml_str(&text).unwrap();
        scenario.time.t_end = 0.03;
        scenario.time.dt_out = 5e-4;
        let stability = scenario.stability.unwrap();
        let outcome =
            crate::study::run::run(&scenario, "knuckle", &mut crate::study::run::quiet).unwrap();
        let results = &outcome.run.results;
        assert_eq!(results.len(), 61);
        let write = |workers: usize, chunk_rows: usize| {
            let mut out = Vec::new();
            write_loads_to(
                &mut out,
                &outcome.model,
                results,
                Some(&stability),
                workers,
                chunk_rows,
            )
            .unwrap();
            String::from_utf8(out).unwrap()
        };
        let alone = write(1, usize::MAX);
        for (workers, chunk_rows) in [(2, 7), (3, 1), (4, 512), (2, 61), (2, 60)] {
            assert!(
                write(workers, chunk_rows) == alone,
                "{workers} threads, chunks of {chunk_rows}"
            );
        }
        let mut lines = alone.lines();
        let header = lines.next().unwrap();
        assert!(
            header.ends_with(",tipping@2.5000m:restoring [N*m]"),
            "{header}"
        );
        let columns = header.split(',').count();
        let mut sampler = LoadSampler::new(&outcome.model, DEFAULT_SECTIONS);
        let mut rows = 0;
        for (i, line) in lines.enumerate() {
            let values: Vec<f64> = line.split(',').map(|v| v.parse().unwrap()).collect();
            assert_eq!(values.len(), columns, "row {i}");
            let s = sampler.sample(results, i);
            assert_eq!(values[0].to_bits(), s.time.to_bits(), "row {i}");
            let sections: Vec<f64> = s.sections.iter().flatten().copied().collect();
            for (k, v) in sections.iter().enumerate() {
                assert_eq!(values[1 + k].to_bits(), v.to_bits(), "row {i}, column {k}");
            }
            rows += 1;
        }
        assert_eq!(rows, results.len());
    }

    fn scratch(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("boomdyn-io-output-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    /// The marker says unfinished from the start, names the earlier marker's files as well
    /// and removes them; complete names what was written. A marker that names a path out of the
    /// folder (edited by hand) removes nothing there.
    #[test]
    fn the_marker_names_every_file_to_remove_and_only_files_inside_the_folder() {
        let root = scratch("marker");
        let dir = root.join("out");
        prepare_folder(&dir).unwrap();
        std::fs::write(root.join("victim"), "keep").unwrap();
        let names = |v: &[&str]| -> Vec<String> { v.iter().map(|n| n.to_string()).collect() };
        begin_outputs(&dir, "run", &names(&["a.csv", "b.json", "c.gif"])).unwrap();
        assert_eq!(
            read_marker(&dir).unwrap(),
            OutputMarker {
                command: "run".into(),
                complete: false,
                files: names(&["a.csv", "b.json", "c.gif"]),
            }
        );
        std::fs::write(dir.join("b.json"), "new").unwrap();
        std::fs::write(dir.join("a.csv"), "new").unwrap();
        std::fs::write(dir.join("mine.txt"), "mine").unwrap();
        complete_outputs(&dir, "run", &names(&["b.json", "a.csv", "c.gif"])).unwrap();
        let done = read_marker(&dir).unwrap();
        assert!(done.complete);
        assert_eq!(done.files, names(&["a.csv", "b.json"]));
        // The next command removes the earlier outputs and names them until it completes.
        begin_outputs(&dir, "compare", &names(&["d.csv"])).unwrap();
        let next = read_marker(&dir).unwrap();
        assert_eq!(
            (next.complete, next.files),
            (false, names(&["a.csv", "b.json", "d.csv"]))
        );
        assert!(!dir.join("a.csv").exists() && !dir.join("b.json").exists());
        assert!(dir.join("mine.txt").exists());
        // A hand-edited marker naming other places.
        let bad = OutputMarker {
            command: "run".into(),
            complete: true,
            files: names(&["../victim", "/tmp", "sub/x", MARKER, "", "mine.txt"]),
        };
        write_json(&dir.join(MARKER), &bad).unwrap();
        begin_outputs(&dir, "run", &[]).unwrap();
        assert_eq!(read_marker(&dir).unwrap().files, names(&["mine.txt"]));
        assert!(root.join("victim").exists());
        assert!(
            !dir.join("mine.txt").exists(),
            "a plain name it gives is removed"
        );
        let _ = std::fs::remove_dir_all(&root);
    }

    /// A run killed while writing leaves `.NAME.PID.RANDOM.boomdyn.tmp`: the next run's
    /// folder preparation removes it once that process is gone, and keeps a live one's.
    #[test]
    fn stale_temporary_files_of_dead_processes_are_removed_and_live_ones_kept() {
        let dir = scratch("stale");
        std::fs::create_dir_all(&dir).unwrap();
        // No process has an id this large (Linux caps them at 2^22).
        let dead = dir.join(".timeseries.csv.999999999.AbC123.boomdyn.tmp");
        let live = dir.join(format!(
            ".summary.json.{}.XyZ789.boomdyn.tmp",
            std::process::id()
        ));
        let other = dir.join(".hidden.tmp");
        for f in [&dead, &live, &other] {
            std::fs::write(f, "partial").unwrap();
        }
        prepare_folder(&dir).unwrap();
        assert!(!dead.exists(), "a dead run's temporary file is removed");
        assert!(live.exists(), "a running process's temporary file is kept");
        assert!(other.exists(), "files that are not ours are kept");
        // write_atomically's own temporary names are recognised.
        write_atomically(&dir.join("a.b.csv"), b"x").unwrap();
        assert_eq!(
            temporary_owner(&format!(".a.b.csv.{}.Q1w2E3.boomdyn.tmp", 42)),
            Some(42)
        );
        assert_eq!(temporary_owner(".a.b.csv.tmp"), None);
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// A folder that cannot be made is reported before any work, naming it.
    #[test]
    fn a_folder_that_cannot_be_made_is_refused_naming_it() {
        let dir = scratch("blocked");
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("a-file");
        std::fs::write(&file, "").unwrap();
        let e = prepare_folder(&file.join("out")).unwrap_err().to_string();
        assert!(e.contains("a-file/out"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
