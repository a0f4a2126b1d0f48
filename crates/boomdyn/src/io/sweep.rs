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
        "{path} belongs to a different sweep definition, or was written by a boomdyn from before the journal signature became a SHA-256: use another --out folder or delete it"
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

/// The cells of a case's row: its number, inputs, metrics (empty if it failed) and error (empty
/// if it ran).
fn row(r: &CaseResult) -> Vec<String> {
    let mut cells = vec![(r.index + 1).to_string()];
    cells.extend(r.inputs.iter().map(|v| v.to_string()));
    match &r.outcome {
        Ok(m) => {
            cells.extend(m.cells());
            cells.push(String::new());
        }
        Err(e) => {
            cells.extend(std::iter::repeat_n(String::new(), CaseMetrics::NAMES.len()));
            // Kept by hand: an error on one line, so that every case is one line of the files.
            cells.push(e.to_string().replace(['\r', '\n'], " "));
        }
    }
    cells
}

/// The column names: case number, varied fields, metrics and error.
fn header(study: &Study) -> Vec<String> {
    let mut h = vec!["case".to_string()];
    h.extend(study.fields.iter().cloned());
    h.extend(CaseMetrics::NAMES.iter().map(|m| m.to_string()));
    h.push("error".into());
    h
}

/// A case failed if its error cell, the last, is not empty.
fn failed(cells: &[String]) -> bool {
    cells.last().is_some_and(|e| !e.is_empty())
}

/// The rows of the complete lines of a journal's `body` (the text after its signature line:
/// the header, then one row per finished case), by case index. A row of another width or with
/// a case number out of range is left out, so that its case runs again.
fn journal_rows(body: &str, study: &Study) -> std::collections::BTreeMap<usize, Vec<String>> {
    let width = header(study).len();
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .from_reader(body.as_bytes());
    let mut done = std::collections::BTreeMap::new();
    // The first record is the header.
    for record in reader.records().skip(1).flatten() {
        if record.len() != width {
            continue;
        }
        if let Ok(index) = record[0].parse::<usize>() {
            if index >= 1 && index <= study.cases.len() {
                done.insert(index - 1, record.iter().map(str::to_string).collect());
            }
        }
    }
    done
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
    let mut done = Default::default();
    if let Ok(text) = std::fs::read_to_string(&journal_path) {
        if text.lines().next() != Some(signature.as_str()) {
            return Err(SweepFileError::ForeignJournal { path: journal_path });
        }
        // A line is complete only with its newline: drop a line torn by an interruption, so
        // that appends start on a fresh line and its case is run again (kept by hand: a csv
        // reader takes a torn last record for a complete, shorter one).
        let keep = text.rfind('\n').map_or(0, |i| i + 1);
        if keep < text.len() {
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
        let body = text[..keep].split_once('\n').map_or("", |(_, rest)| rest);
        done = journal_rows(body, study);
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
        // The signature line (by hand: it comes before the CSV and is not a record) and the
        // header in one write, so that an interruption cannot leave one without the other.
        let mut head = csv::Writer::from_writer(format!("{signature}\n").into_bytes());
        head.write_record(header(study))
            .map_err(|e| io_err(e.into()))?;
        let head = head.into_inner().map_err(|e| io_err(e.into_error()))?;
        file.write_all(&head).map_err(io_err)?;
        file.flush().map_err(io_err)?;
    }
    let journal = csv::Writer::from_writer(file);
    let journal = Mutex::new(journal);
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
            let cells = row(&result);
            {
                let mut w = journal.lock().expect("journal lock");
                w.write_record(&cells)?;
                w.flush()?;
            }
            done.lock().expect("rows lock").insert(result.index, cells);
            let n = finished.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            progress(n, total);
            Ok(())
        },
    )
    .map_err(io_err)?;
    let done = done.into_inner().expect("rows lock");
    let failed = done.values().filter(|cells| failed(cells)).count();
    let table_path = dir.join("sweep.csv");
    let table_err = |source| OutputError {
        path: table_path.clone(),
        source,
    };
    let mut table = csv::Writer::from_writer(Vec::new());
    std::iter::once(header(study))
        .chain(done.into_values())
        .try_for_each(|cells| table.write_record(cells))
        .map_err(|e| table_err(e.into()))?;
    let table = table.into_inner().map_err(|e| table_err(e.into_error()))?;
    write_atomically(&table_path, &table)?;
    Ok((todo.len(), failed))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::study::sweep::{CaseFailure, FieldError};
    use crate::study::{Scenario, ScenarioError};

    fn no_file(path: &Path) -> Result<Scenario, ScenarioError> {
        panic!("no base file expected, got {}", path.display())
    }

    /// Three short cases of the hold preset; the second (a negative mass) fails.
    fn short_study() -> Study {
        Study::from_toml(
            "sampling = \"list\"\nbase = { preset = \"hold\" }\n[[parameters]]\nfield = \"platform.mass\"\nvalues = [150.0, -1.0, 200.0]\n[[parameters]]\nfield = \"time.t_end\"\nvalues = [0.1, 0.1, 0.1]\n",
            "test.toml",
            &no_file,
        )
        .unwrap()
    }

    fn scratch(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("boomdyn-io-sweep-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    fn table(path: &Path) -> Vec<Vec<String>> {
        csv::Reader::from_path(path)
            .unwrap()
            .records()
            .map(|r| r.unwrap().iter().map(str::to_string).collect())
            .collect()
    }

    #[test]
    fn an_error_with_commas_and_newlines_is_one_quoted_cell_and_marks_the_case_failed() {
        let st = short_study();
        let failed_case = CaseResult {
            index: 1,
            inputs: vec![-1.0, 0.1],
            outcome: Err(CaseFailure::Field(FieldError::NoCase {
                case: 2,
                reason: "bad \"mass\", -1\nsee above".into(),
            })),
        };
        let mut w = csv::Writer::from_writer(Vec::new());
        w.write_record(header(&st)).unwrap();
        w.write_record(row(&failed_case)).unwrap();
        let text = String::from_utf8(w.into_inner().unwrap()).unwrap();
        assert_eq!(text.lines().count(), 2, "{text}");
        assert!(
            text.ends_with(",\"case 2 does not fit the study: bad \"\"mass\"\", -1 see above\"\n"),
            "{text}"
        );
        let rows = journal_rows(&text, &st);
        assert_eq!(rows.len(), 1);
        assert_eq!(
            rows[&1].last().unwrap(),
            "case 2 does not fit the study: bad \"mass\", -1 see above"
        );
        assert!(failed(&rows[&1]));
        assert!(!failed(&row(&crate::study::sweep::run_case(&st, 0))));
    }

    #[test]
    fn a_journal_with_a_torn_last_line_is_resumed_and_the_torn_case_runs_again() {
        let st = short_study();
        let out = scratch("torn");
        assert_eq!(run_study(&st, &out, &|_, _| {}).unwrap(), (3, 1));
        let first = table(&out.join("sweep.csv"));
        assert_eq!(first.len(), 3);
        assert_eq!(
            first.iter().map(|r| failed(r)).collect::<Vec<_>>(),
            [false, true, false]
        );
        assert!(first[1].last().unwrap().contains("platform.mass = -1"));

        // Interrupted while writing case 3: its line is torn, the others are complete.
        let journal = out.join("sweep.journal.csv");
        let text = std::fs::read_to_string(&journal).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 5);
        let third = lines[2..].iter().find(|l| l.starts_with("3,")).unwrap();
        let mut torn: Vec<&str> = lines[..2].to_vec();
        torn.extend(lines[2..].iter().filter(|l| !l.starts_with("3,")));
        let torn = format!("{}\n{}", torn.join("\n"), &third[..third.len() / 2]);
        std::fs::write(&journal, torn).unwrap();

        assert_eq!(run_study(&st, &out, &|_, _| {}).unwrap(), (1, 1));
        let text = std::fs::read_to_string(&journal).unwrap();
        assert!(text.ends_with('\n'));
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 5, "{text}");
        for case in ["1,", "2,", "3,"] {
            assert_eq!(lines.iter().filter(|l| l.starts_with(case)).count(), 1);
        }
        // The same table, but for the wall time of the case run again.
        let wall = header(&st).iter().position(|h| h == "wall_time_s").unwrap();
        let again = table(&out.join("sweep.csv"));
        let without_wall = |t: &[Vec<String>]| -> Vec<Vec<String>> {
            t.iter()
                .map(|r| {
                    let mut r = r.clone();
                    r.remove(wall);
                    r
                })
                .collect()
        };
        assert_eq!(without_wall(&again), without_wall(&first));
        let _ = std::fs::remove_dir_all(&out);
    }
}
