//! Sweep files and their results: a sweep definition read with its base scenario, every
//! finished case appended to a journal as it completes (so that an interrupted study resumes
//! where it stopped), and the final table `sweep.csv` written completely or not at all.

use super::output::{write_atomically, OutputError};
use super::scenario_file::read_scenario;
use crate::study::sweep::{run_cases, CaseMetrics, CaseResult, Study, SweepError};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// Why a sweep could not run or its results could not be kept.
#[derive(Debug, thiserror::Error)]
pub enum SweepFileError {
    /// The sweep file could not be read.
    #[error("cannot read sweep {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The definition or its base scenario is invalid.
    #[error(transparent)]
    Sweep(#[from] SweepError),
    /// Output could not be written.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// A journal from a different sweep is in the output folder.
    #[error(
        "{path} belongs to a different sweep definition: use another --out folder or delete it"
    )]
    ForeignJournal {
        /// The journal.
        path: PathBuf,
    },
}

/// Read a sweep file; a base scenario file is resolved relative to it.
pub fn read_sweep(path: &Path) -> Result<Study, SweepFileError> {
    let text = std::fs::read_to_string(path).map_err(|source| SweepFileError::Read {
        path: path.to_owned(),
        source,
    })?;
    let dir = path.parent().unwrap_or(Path::new("."));
    Ok(Study::from_toml(
        &text,
        &path.display().to_string(),
        &|file| read_scenario(&dir.join(file)),
    )?)
}

fn csv_cell(text: &str) -> String {
    if text.contains([',', '"', '\n']) {
        format!("\"{}\"", text.replace('"', "\"\"").replace('\n', " "))
    } else {
        text.to_string()
    }
}

fn row(r: &CaseResult) -> String {
    let mut cells = vec![(r.index + 1).to_string()];
    cells.extend(r.inputs.iter().map(|v| v.to_string()));
    match &r.outcome {
        Ok(m) => {
            cells.extend(m.cells());
            cells.push(String::new());
        }
        Err(e) => {
            cells.extend(std::iter::repeat_n(String::new(), CaseMetrics::NAMES.len()));
            cells.push(csv_cell(e));
        }
    }
    cells.join(",")
}

fn header(study: &Study) -> String {
    let mut h = vec!["case".to_string()];
    h.extend(study.fields.iter().map(|f| csv_cell(f)));
    h.extend(CaseMetrics::NAMES.iter().map(|m| m.to_string()));
    h.push("error".into());
    h.join(",")
}

/// Run every case not yet in the journal `dir/sweep.journal.csv`, in parallel, appending each
/// result as it finishes; then write `dir/sweep.csv` with all cases in order. `progress(done,
/// total)` is called after each case. Returns (cases run now, cases failed overall).
pub fn run_study(
    study: &Study,
    dir: &Path,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<(usize, usize), SweepFileError> {
    std::fs::create_dir_all(dir).map_err(|source| OutputError {
        path: dir.to_owned(),
        source,
    })?;
    let journal_path = dir.join("sweep.journal.csv");
    let signature = format!("# boomdyn sweep {:016x}", study.fingerprint);
    let mut done: std::collections::BTreeMap<usize, String> = Default::default();
    if let Ok(text) = std::fs::read_to_string(&journal_path) {
        let mut lines = text.lines();
        if lines.next() != Some(signature.as_str()) {
            return Err(SweepFileError::ForeignJournal { path: journal_path });
        }
        // Drop a line torn by an interruption, so that appends start on a fresh line.
        if !text.ends_with('\n') {
            let keep = text.rfind('\n').map_or(0, |i| i + 1);
            let f = std::fs::OpenOptions::new()
                .write(true)
                .open(&journal_path)
                .map_err(|source| OutputError {
                    path: journal_path.clone(),
                    source,
                })?;
            f.set_len(keep as u64).map_err(|source| OutputError {
                path: journal_path.clone(),
                source,
            })?;
        }
        let _header = lines.next();
        for line in lines {
            // A line is complete only with its newline; a torn last line is redone.
            if let Some(index) = line.split(',').next().and_then(|c| c.parse::<usize>().ok()) {
                if index >= 1 && index <= study.cases.len() && text.contains(&format!("{line}\n")) {
                    done.insert(index - 1, line.to_string());
                }
            }
        }
    }
    let io_err = |source| OutputError {
        path: journal_path.clone(),
        source,
    };
    let mut file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&journal_path)
        .map_err(io_err)?;
    if file.metadata().map_err(io_err)?.len() == 0 {
        writeln!(file, "{signature}\n{}", header(study)).map_err(io_err)?;
    }
    let journal = Mutex::new(file);
    let todo: Vec<usize> = (0..study.cases.len())
        .filter(|i| !done.contains_key(i))
        .collect();
    let total = study.cases.len();
    let finished = std::sync::atomic::AtomicUsize::new(done.len());
    let done = Mutex::new(done);
    run_cases(
        study,
        &todo,
        &|result: CaseResult| -> Result<(), std::io::Error> {
            let line = row(&result);
            {
                let mut f = journal.lock().expect("journal lock");
                writeln!(f, "{line}")?;
                f.flush()?;
            }
            done.lock().expect("rows lock").insert(result.index, line);
            let n = finished.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            progress(n, total);
            Ok(())
        },
    )
    .map_err(io_err)?;
    let done = done.into_inner().expect("rows lock");
    let failed = done.values().filter(|l| !l.ends_with(',')).count();
    let mut table = header(study);
    table.push('\n');
    for line in done.values() {
        table.push_str(line);
        table.push('\n');
    }
    write_atomically(&dir.join("sweep.csv"), table.as_bytes())?;
    Ok((todo.len(), failed))
}
