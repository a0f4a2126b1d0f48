//! Sweep files and their results: a sweep definition read with its base scenario, every
//! finished case appended to a journal as it completes (so that an interrupted study resumes
//! where it stopped), and the final table `sweep.csv` written completely or not at all.
//!
//! A study can be split into shards ([`Shard`]: case i belongs to shard i mod N + 1) that run
//! anywhere, each into its own folder; [`merge_shards`] joins their journals into the
//! `sweep.csv` a single run writes. The journal's first line is its signature: `# boomdyn sweep
//! <fingerprint>` for a whole study, with ` shard I/N of C cases` appended for a shard, so that
//! a resume or a merge never mixes two studies.

use super::output::{write_atomically, OutputError};
use super::scenario_file::read_scenario;
use crate::study::sweep::{run_cases, CaseMetrics, CaseResult, Shard, Study, SweepError};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// The journal's file name in a study's folder.
pub const JOURNAL: &str = "sweep.journal.csv";
/// The table's file name in a study's folder.
pub const TABLE: &str = "sweep.csv";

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
        "{path} belongs to a different sweep definition or shard, or was written by a boomdyn from before the journal signature became a SHA-256 or its rows carried a row_check: use another --out folder or delete it"
    )]
    ForeignJournal {
        /// The journal.
        path: PathBuf,
    },
    /// A row handed to [`Journal::record_row`] does not fit the study.
    #[error("a row for case {case:?} with {cells} cells does not fit this study ({expected} cells, case numbers of shard {shard} from 1 to {cases})")]
    ForeignRow {
        /// The row's case cell.
        case: String,
        /// Cells in the row.
        cells: usize,
        /// Cells of a row of this study.
        expected: usize,
        /// The journal's shard.
        shard: Shard,
        /// Cases of the study.
        cases: usize,
    },
    /// A folder given to [`merge_shards`] holds no shard journal.
    #[error("{path}: not a shard of a study ({reason}); give the --out folders of `boomdyn sweep --shard I/N`")]
    NotAShard {
        /// The journal looked for.
        path: PathBuf,
        /// What is missing.
        reason: String,
    },
    /// The shards given to [`merge_shards`] are not of one study.
    #[error("{path} is shard {found} of another study than {first} ({what} differs): merge only the shards of one sweep")]
    MixedShards {
        /// The journal that differs.
        path: PathBuf,
        /// Its signature.
        found: String,
        /// The first journal.
        first: PathBuf,
        /// What differs.
        what: &'static str,
    },
    /// The same shard was given twice.
    #[error("shard {shard} is given twice: {first} and {second}")]
    DuplicateShard {
        /// The shard.
        shard: Shard,
        /// Its first folder.
        first: PathBuf,
        /// Its second folder.
        second: PathBuf,
    },
    /// Cases are missing from the shards given to [`merge_shards`].
    #[error("{count} of {cases} cases are missing: {list}{shards}; run those shards (again) and merge all of them")]
    MissingCases {
        /// How many.
        count: usize,
        /// Cases of the study.
        cases: usize,
        /// The case numbers (from 1), as ranges.
        list: String,
        /// The shards not given at all, if any.
        shards: String,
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

/// The cells of a case's row: its number (from 1), inputs, metrics (empty if it failed) and
/// error (empty if it ran): one line of `sweep.csv`.
pub fn case_row(r: &CaseResult) -> Vec<String> {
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

/// The column names of `sweep.csv`: case number, varied fields, metrics and error.
pub fn header(study: &Study) -> Vec<String> {
    let mut h = vec!["case".to_string()];
    h.extend(study.fields.iter().cloned());
    h.extend(CaseMetrics::NAMES.iter().map(|m| m.to_string()));
    h.push("error".into());
    h
}

/// The name of the journal's last column: a check of the row's other cells ([`row_check`]).
const ROW_CHECK: &str = "row_check";

/// The check of a journal row: the first 8 bytes of the SHA-256 of its cells (each prefixed by
/// its length), in hex. A row torn or garbled anywhere, even to the right width and ending in
/// a newline, no longer matches its check and its case runs again.
fn row_check(cells: &[String]) -> String {
    use sha2::{Digest, Sha256};
    let mut hash = Sha256::new();
    for c in cells {
        hash.update((c.len() as u64).to_le_bytes());
        hash.update(c.as_bytes());
    }
    let digest = hash.finalize();
    digest[..8].iter().map(|b| format!("{b:02x}")).collect()
}

/// The journal's header: the table's columns and the row check.
fn journal_header(table: &[String]) -> Vec<String> {
    let mut h = table.to_vec();
    h.push(ROW_CHECK.into());
    h
}

/// A case failed if its error cell, the last, is not empty.
fn failed(cells: &[String]) -> bool {
    cells.last().is_some_and(|e| !e.is_empty())
}

/// The journal signature of `study` run as `shard`.
fn signature(study: &Study, shard: Shard) -> String {
    let whole = format!("# boomdyn sweep {:016x}", study.fingerprint);
    if shard.is_whole() {
        whole
    } else {
        format!("{whole} shard {shard} of {} cases", study.cases.len())
    }
}

/// A shard journal's signature: fingerprint, shard and case count.
fn parse_signature(line: &str) -> Option<(u64, Shard, usize)> {
    let rest = line.strip_prefix("# boomdyn sweep ")?;
    let mut words = rest.split(' ');
    let fingerprint = u64::from_str_radix(words.next()?, 16).ok()?;
    let (Some("shard"), Some(shard), Some("of"), Some(cases), Some("cases"), None) = (
        words.next(),
        words.next(),
        words.next(),
        words.next(),
        words.next(),
        words.next(),
    ) else {
        return None;
    };
    Some((fingerprint, shard.parse().ok()?, cases.parse().ok()?))
}

/// The header and the rows of the complete lines of a journal's `body` (the text after its
/// signature line: the header, then one row per finished case ending in its [`row_check`]),
/// by case index from 0, without their checks. A row of another width, whose check does not
/// match its cells, or with a case number out of `1..=cases` is left out, so that its case
/// runs again; of two rows of one case (a case run again after a torn line) the last is kept.
/// A header without the check column (a journal of an older boomdyn) gives no rows.
fn journal_rows(body: &str, cases: usize) -> (Vec<String>, BTreeMap<usize, Vec<String>>) {
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .from_reader(body.as_bytes());
    let mut records = reader.records().flatten();
    let header: Vec<String> = records
        .next()
        .map(|r| r.iter().map(str::to_string).collect())
        .unwrap_or_default();
    let mut done = BTreeMap::new();
    if header.last().map(String::as_str) != Some(ROW_CHECK) {
        return (header, done);
    }
    for record in records {
        let mut cells: Vec<String> = record.iter().map(str::to_string).collect();
        if cells.len() != header.len() {
            continue;
        }
        let check = cells.pop().unwrap_or_default();
        if check != row_check(&cells) {
            continue;
        }
        if let Ok(index) = cells[0].parse::<usize>() {
            if index >= 1 && index <= cases {
                done.insert(index - 1, cells);
            }
        }
    }
    (header, done)
}

/// Write the table: `header`, then `rows` in case order, atomically.
fn write_table<'a>(
    path: &Path,
    header: &[String],
    rows: impl Iterator<Item = &'a Vec<String>>,
) -> Result<(), OutputError> {
    let fail = |source| OutputError {
        path: path.to_owned(),
        source,
    };
    let mut table = csv::Writer::from_writer(Vec::new());
    table.write_record(header).map_err(|e| fail(e.into()))?;
    for cells in rows {
        table.write_record(cells).map_err(|e| fail(e.into()))?;
    }
    let table = table.into_inner().map_err(|e| fail(e.into_error()))?;
    write_atomically(path, &table)
}

/// The journal of a study (or one shard of it) in its folder: the rows of the cases finished
/// so far, the cases still to run, and the file every finished case is appended to as it
/// completes. Shared between threads: [`Journal::record`] takes `&self`.
pub struct Journal {
    path: PathBuf,
    table: PathBuf,
    header: Vec<String>,
    shard: Shard,
    cases: usize,
    pending: Vec<usize>,
    writer: Mutex<csv::Writer<std::fs::File>>,
    rows: Mutex<BTreeMap<usize, Vec<String>>>,
}

/// What a finished study left: the cases run now, and those failed overall.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StudyTally {
    /// Cases run by this process (the others were in the journal already).
    pub ran: usize,
    /// Cases of the table that failed (rows with an error).
    pub failed: usize,
    /// Rows of the table.
    pub rows: usize,
}

impl Journal {
    /// Open (or start) the journal of `study` run as `shard` in `dir`, creating the folder. A
    /// journal of another study or shard is refused; a line torn by an interruption is cut off,
    /// so that its case runs again.
    pub fn open(study: &Study, dir: &Path, shard: Shard) -> Result<Journal, SweepFileError> {
        super::output::prepare_folder(dir)?;
        let path = dir.join(JOURNAL);
        let io_err = |source| OutputError {
            path: path.clone(),
            source,
        };
        let signature = signature(study, shard);
        let header = header(study);
        let mut done = BTreeMap::new();
        let head = {
            let mut head = csv::Writer::from_writer(format!("{signature}\n").into_bytes());
            head.write_record(journal_header(&header))
                .map_err(|e| io_err(e.into()))?;
            head.into_inner().map_err(|e| io_err(e.into_error()))?
        };
        // An empty journal, or one torn within its signature and header (a kill between its
        // creation and its first complete write), starts afresh.
        let text = std::fs::read_to_string(&path).ok();
        if let Some(text) = &text {
            if !text.is_empty() && head.starts_with(text.as_bytes()) && text.len() < head.len() {
                let f = std::fs::OpenOptions::new()
                    .write(true)
                    .open(&path)
                    .map_err(io_err)?;
                f.set_len(0).map_err(io_err)?;
            }
        }
        if let Some(text) =
            text.filter(|t| t.len() >= head.len() || !head.starts_with(t.as_bytes()))
        {
            if text.lines().next() != Some(signature.as_str()) {
                return Err(SweepFileError::ForeignJournal { path });
            }
            // A line is complete only with its newline: drop a line torn by an interruption,
            // so that appends start on a fresh line and its case is run again (kept by hand: a
            // csv reader takes a torn last record for a complete, shorter one).
            let keep = text.rfind('\n').map_or(0, |i| i + 1);
            if keep < text.len() {
                let f = std::fs::OpenOptions::new()
                    .write(true)
                    .open(&path)
                    .map_err(io_err)?;
                f.set_len(keep as u64).map_err(io_err)?;
            }
            let body = text[..keep].split_once('\n').map_or("", |(_, rest)| rest);
            let (found, rows) = journal_rows(body, study.cases.len());
            if !found.is_empty() && found != journal_header(&header) {
                return Err(SweepFileError::ForeignJournal { path });
            }
            done = rows;
            done.retain(|&i, _| shard.contains(i));
        }
        let mut file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(io_err)?;
        if file.metadata().map_err(io_err)?.len() == 0 {
            // The signature line (by hand: it comes before the CSV and is not a record) and
            // the header in one write; a tear within them is found above.
            file.write_all(&head).map_err(io_err)?;
            file.flush().map_err(io_err)?;
        }
        let pending = (0..study.cases.len())
            .filter(|&i| shard.contains(i) && !done.contains_key(&i))
            .collect();
        Ok(Journal {
            table: dir.join(TABLE),
            path,
            header,
            shard,
            cases: study.cases.len(),
            pending,
            writer: Mutex::new(csv::Writer::from_writer(file)),
            rows: Mutex::new(done),
        })
    }

    /// The cases (from 0) of this shard not in the journal when it was opened, in order.
    pub fn pending(&self) -> &[usize] {
        &self.pending
    }

    /// Cases of this shard finished so far (in the journal).
    pub fn finished(&self) -> usize {
        self.rows.lock().expect("rows lock").len()
    }

    /// Cases of this shard in all.
    pub fn shard_cases(&self) -> usize {
        (0..self.cases).filter(|&i| self.shard.contains(i)).count()
    }

    /// Append a finished case; returns the cases finished so far.
    pub fn record(&self, result: &CaseResult) -> Result<usize, SweepFileError> {
        self.record_row(case_row(result))
    }

    /// Append the row of a case run elsewhere (by [`case_row`]: a worker of a cluster); a row
    /// that does not fit this study or shard is refused. Returns the cases finished so far.
    pub fn record_row(&self, cells: Vec<String>) -> Result<usize, SweepFileError> {
        let index = cells
            .first()
            .and_then(|c| c.parse::<usize>().ok())
            .filter(|&n| n >= 1 && n <= self.cases && self.shard.contains(n - 1));
        let Some(number) = index.filter(|_| cells.len() == self.header.len()) else {
            return Err(SweepFileError::ForeignRow {
                case: cells.first().cloned().unwrap_or_default(),
                cells: cells.len(),
                expected: self.header.len(),
                shard: self.shard,
                cases: self.cases,
            });
        };
        let io_err = |source| OutputError {
            path: self.path.clone(),
            source,
        };
        {
            let mut w = self.writer.lock().expect("journal lock");
            let check = row_check(&cells);
            w.write_record(cells.iter().chain([&check]))
                .map_err(|e| io_err(e.into()))?;
            w.flush().map_err(io_err)?;
        }
        let mut rows = self.rows.lock().expect("rows lock");
        rows.insert(number - 1, cells);
        Ok(rows.len())
    }

    /// Write `sweep.csv` beside the journal: the header and every finished case of this shard
    /// in case order (all of them unless cases are still pending).
    pub fn finish(self) -> Result<StudyTally, SweepFileError> {
        let rows = self.rows.into_inner().expect("rows lock");
        write_table(&self.table, &self.header, rows.values())?;
        let ran = self.pending.iter().filter(|i| rows.contains_key(i)).count();
        Ok(StudyTally {
            ran,
            failed: rows.values().filter(|cells| failed(cells)).count(),
            rows: rows.len(),
        })
    }
}

/// Run every case of `shard` not yet in the journal `dir/sweep.journal.csv`, in parallel on
/// all cores, appending each result as it finishes; then write `dir/sweep.csv` with the
/// shard's cases in order. `progress(done, total)` is called after each case, with the cases
/// of the shard finished and in all.
pub fn run_study(
    study: &Study,
    dir: &Path,
    shard: Shard,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<StudyTally, SweepFileError> {
    let journal = Journal::open(study, dir, shard)?;
    let total = journal.shard_cases();
    run_cases(study, journal.pending(), &|result: CaseResult| -> Result<
        (),
        SweepFileError,
    > {
        progress(journal.record(&result)?, total);
        Ok(())
    })?;
    journal.finish()
}

/// Case numbers (from 1) as ranges: `3, 5-9, 12`.
fn ranges(cases: &[usize]) -> String {
    let mut parts: Vec<String> = Vec::new();
    let mut i = 0;
    while i < cases.len() {
        let mut j = i;
        while j + 1 < cases.len() && cases[j + 1] == cases[j] + 1 {
            j += 1;
        }
        parts.push(if j > i {
            format!("{}-{}", cases[i], cases[j])
        } else {
            cases[i].to_string()
        });
        i = j + 1;
    }
    parts.join(", ")
}

/// Join the journals of the shard folders `dirs` (the `--out` folders of `boomdyn sweep --shard
/// I/N`, finished or not) into `out/sweep.csv`, the table one unsharded run writes: the same
/// rows in case order. Refused, naming them: folders without a shard journal, shards of
/// different studies, a shard given twice, and missing cases.
pub fn merge_shards(dirs: &[PathBuf], out: &Path) -> Result<StudyTally, SweepFileError> {
    struct Part {
        path: PathBuf,
        signature: String,
        fingerprint: u64,
        shard: Shard,
        cases: usize,
        header: Vec<String>,
    }
    let mut parts: Vec<Part> = Vec::new();
    let mut rows = BTreeMap::new();
    for dir in dirs {
        let path = dir.join(JOURNAL);
        let not_a_shard = |reason: String| SweepFileError::NotAShard {
            path: path.clone(),
            reason,
        };
        let text = std::fs::read_to_string(&path).map_err(|e| not_a_shard(e.to_string()))?;
        let (first, body) = text.split_once('\n').unwrap_or((&text, ""));
        let (fingerprint, shard, cases) = parse_signature(first).ok_or_else(|| {
            not_a_shard(format!(
                "its first line is {first:?}, not \"# boomdyn sweep <fingerprint> shard I/N of C cases\""
            ))
        })?;
        // Only complete lines: a torn last line is a case not finished.
        let body = &body[..body.rfind('\n').map_or(0, |i| i + 1)];
        let (mut header, part_rows) = journal_rows(body, cases);
        if !header.is_empty() && header.pop().as_deref() != Some(ROW_CHECK) {
            return Err(not_a_shard(format!(
                "its header has no {ROW_CHECK} column: a journal of an older boomdyn"
            )));
        }
        let part = Part {
            path,
            signature: first.to_string(),
            fingerprint,
            shard,
            cases,
            header,
        };
        if let Some(p) = parts.first() {
            let what = if part.fingerprint != p.fingerprint {
                Some("the sweep definition")
            } else if part.shard.count != p.shard.count {
                Some("the number of shards")
            } else if part.cases != p.cases {
                Some("the number of cases")
            } else if part.header != p.header {
                Some("the columns")
            } else {
                None
            };
            if let Some(what) = what {
                return Err(SweepFileError::MixedShards {
                    path: part.path,
                    found: part.signature,
                    first: p.path.clone(),
                    what,
                });
            }
        }
        if let Some(p) = parts.iter().find(|p| p.shard == part.shard) {
            return Err(SweepFileError::DuplicateShard {
                shard: part.shard,
                first: p.path.clone(),
                second: part.path,
            });
        }
        rows.extend(part_rows.into_iter().filter(|(i, _)| shard.contains(*i)));
        parts.push(part);
    }
    let Some(first) = parts.first() else {
        return Err(SweepFileError::NotAShard {
            path: out.to_owned(),
            reason: "no shard folders given".into(),
        });
    };
    let missing: Vec<usize> = (0..first.cases)
        .filter(|i| !rows.contains_key(i))
        .map(|i| i + 1)
        .collect();
    if !missing.is_empty() {
        let absent: Vec<String> = (1..=first.shard.count)
            .filter(|&i| parts.iter().all(|p| p.shard.index != i))
            .map(|i| format!("{i}/{}", first.shard.count))
            .collect();
        return Err(SweepFileError::MissingCases {
            count: missing.len(),
            cases: first.cases,
            list: ranges(&missing),
            shards: if absent.is_empty() {
                String::new()
            } else {
                format!(" (shards {} not given)", absent.join(", "))
            },
        });
    }
    std::fs::create_dir_all(out).map_err(|source| OutputError {
        path: out.to_owned(),
        source,
    })?;
    write_table(&out.join(TABLE), &first.header, rows.values())?;
    Ok(StudyTally {
        ran: 0,
        failed: rows.values().filter(|cells| failed(cells)).count(),
        rows: rows.len(),
    })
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
        w.write_record(journal_header(&header(&st))).unwrap();
        let row = case_row(&failed_case);
        w.write_record(row.iter().chain([&row_check(&row)]))
            .unwrap();
        let text = String::from_utf8(w.into_inner().unwrap()).unwrap();
        assert_eq!(text.lines().count(), 2, "{text}");
        assert!(
            text.contains(",\"case 2 does not fit the study: bad \"\"mass\"\", -1 see above\","),
            "{text}"
        );
        let (found, rows) = journal_rows(&text, st.cases.len());
        assert_eq!(found, journal_header(&header(&st)));
        assert_eq!(rows.len(), 1);
        assert_eq!(
            rows[&1].last().unwrap(),
            "case 2 does not fit the study: bad \"mass\", -1 see above"
        );
        assert!(failed(&rows[&1]));
        assert!(!failed(&case_row(&crate::study::sweep::run_case(&st, 0))));
    }

    #[test]
    fn a_journal_with_a_torn_last_line_is_resumed_and_the_torn_case_runs_again() {
        let st = short_study();
        let out = scratch("torn");
        assert_eq!(
            run_study(&st, &out, Shard::WHOLE, &|_, _| {}).unwrap(),
            StudyTally {
                ran: 3,
                failed: 1,
                rows: 3
            }
        );
        let first = table(&out.join("sweep.csv"));
        assert_eq!(first.len(), 3);
        assert_eq!(
            first.iter().map(|r| failed(r)).collect::<Vec<_>>(),
            [false, true, false]
        );
        assert!(first[1].last().unwrap().contains("platform.mass = -1"));

        // Interrupted while writing case 3: its line is torn, the others are complete.
        let journal = out.join(JOURNAL);
        let text = std::fs::read_to_string(&journal).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 5);
        let third = lines[2..].iter().find(|l| l.starts_with("3,")).unwrap();
        let mut torn: Vec<&str> = lines[..2].to_vec();
        torn.extend(lines[2..].iter().filter(|l| !l.starts_with("3,")));
        let torn = format!("{}\n{}", torn.join("\n"), &third[..third.len() / 2]);
        std::fs::write(&journal, torn).unwrap();

        assert_eq!(
            run_study(&st, &out, Shard::WHOLE, &|_, _| {}).unwrap(),
            StudyTally {
                ran: 1,
                failed: 1,
                rows: 3
            }
        );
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

    /// Five short cases of the hold preset, the second failing; `mass` changes the definition.
    fn five_cases(mass: f64) -> Study {
        Study::from_toml(
            &format!("sampling = \"list\"\nbase = {{ preset = \"hold\" }}\n[[parameters]]\nfield = \"platform.mass\"\nvalues = [150.0, -1.0, {mass}, 160.0, 170.0]\n[[parameters]]\nfield = \"time.t_end\"\nvalues = [0.05, 0.05, 0.05, 0.05, 0.05]\n"),
            "test.toml",
            &no_file,
        )
        .unwrap()
    }

    fn without_wall_time(study: &Study, t: &[Vec<String>]) -> Vec<Vec<String>> {
        let wall = header(study)
            .iter()
            .position(|h| h == "wall_time_s")
            .unwrap();
        t.iter()
            .map(|r| {
                let mut r = r.clone();
                r.remove(wall);
                r
            })
            .collect()
    }

    #[test]
    fn merged_shards_equal_the_whole_study_and_incomplete_or_mixed_sets_are_refused() {
        let st = five_cases(200.0);
        let root = scratch("shards");
        let whole = root.join("whole");
        run_study(&st, &whole, Shard::WHOLE, &|_, _| {}).unwrap();
        let shard_dirs: Vec<PathBuf> = (1..=2).map(|i| root.join(format!("s{i}"))).collect();
        for (i, dir) in shard_dirs.iter().enumerate() {
            let shard = Shard {
                index: i + 1,
                count: 2,
            };
            let tally = run_study(&st, dir, shard, &|_, _| {}).unwrap();
            assert_eq!(tally.rows, [3, 2][i]);
            let cases: Vec<String> = table(&dir.join(TABLE))
                .iter()
                .map(|r| r[0].clone())
                .collect();
            assert_eq!(cases, [vec!["1", "3", "5"], vec!["2", "4"]][i]);
        }
        let merged = root.join("merged");
        // Given in any order.
        let tally = merge_shards(&[shard_dirs[1].clone(), shard_dirs[0].clone()], &merged).unwrap();
        assert_eq!((tally.rows, tally.failed), (5, 1));
        assert_eq!(
            without_wall_time(&st, &table(&merged.join(TABLE))),
            without_wall_time(&st, &table(&whole.join(TABLE)))
        );
        let header_line = |p: &Path| {
            std::fs::read_to_string(p)
                .unwrap()
                .lines()
                .next()
                .unwrap()
                .to_string()
        };
        assert_eq!(
            header_line(&merged.join(TABLE)),
            header_line(&whole.join(TABLE))
        );

        let e = merge_shards(&shard_dirs[..1], &root.join("m1"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("2 of 5 cases are missing: 2, 4 (shards 2/2 not given)"),
            "{e}"
        );
        assert!(!root.join("m1").exists(), "nothing written on refusal");
        let e = merge_shards(
            &[shard_dirs[0].clone(), shard_dirs[0].clone()],
            &root.join("m2"),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("shard 1/2 is given twice"), "{e}");
        let e = merge_shards(&[shard_dirs[0].clone(), whole.clone()], &root.join("m3"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("not a shard of a study"), "{e}");
        let other = root.join("other");
        run_study(
            &five_cases(201.0),
            &other,
            Shard { index: 2, count: 2 },
            &|_, _| {},
        )
        .unwrap();
        let e = merge_shards(&[shard_dirs[0].clone(), other.clone()], &root.join("m4"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("the sweep definition differs"), "{e}");
        // A shard's folder does not resume as the whole study or as another shard.
        assert!(matches!(
            Journal::open(&st, &shard_dirs[0], Shard::WHOLE),
            Err(SweepFileError::ForeignJournal { .. })
        ));
        assert!(matches!(
            Journal::open(&st, &shard_dirs[0], Shard { index: 2, count: 2 }),
            Err(SweepFileError::ForeignJournal { .. })
        ));
        let _ = std::fs::remove_dir_all(&root);
    }

    /// Rows from elsewhere (a cluster's workers) are taken when they are this shard's and
    /// have this study's width, and refused otherwise.
    #[test]
    fn a_journal_takes_rows_of_its_own_shard_only() {
        let st = five_cases(200.0);
        let dir = scratch("rows");
        let journal = Journal::open(&st, &dir, Shard { index: 2, count: 2 }).unwrap();
        assert_eq!(journal.pending(), [1, 3]);
        let row = case_row(&crate::study::sweep::run_case(&st, 3));
        assert_eq!(row[0], "4");
        assert_eq!(journal.record_row(row.clone()).unwrap(), 1);
        let mut first = row.clone();
        first[0] = "1".into();
        let e = journal.record_row(first).unwrap_err().to_string();
        assert!(e.contains("case \"1\""), "{e}");
        let e = journal
            .record_row(row[..5].to_vec())
            .unwrap_err()
            .to_string();
        assert!(e.contains("with 5 cells"), "{e}");
        assert_eq!(journal.finish().unwrap().rows, 1);
        // Reopened: case 4 is done, case 2 still pending.
        let journal = Journal::open(&st, &dir, Shard { index: 2, count: 2 }).unwrap();
        assert_eq!(journal.pending(), [1]);
        assert_eq!(journal.finished(), 1);
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// A kill between the journal's creation and its first write leaves it empty: the study
    /// starts afresh there instead of calling it foreign.
    #[test]
    fn an_empty_journal_starts_the_study_afresh() {
        let st = short_study();
        let out = scratch("empty");
        std::fs::create_dir_all(&out).unwrap();
        std::fs::write(out.join(JOURNAL), "").unwrap();
        let tally = run_study(&st, &out, Shard::WHOLE, &|_, _| {}).unwrap();
        assert_eq!((tally.ran, tally.rows), (3, 3));
        let text = std::fs::read_to_string(out.join(JOURNAL)).unwrap();
        assert!(text.starts_with("# boomdyn sweep "), "{text}");
        let _ = std::fs::remove_dir_all(&out);
    }

    /// A row torn or garbled in place (a cell cut short, the line still whole and of the right
    /// width) fails its check: its case runs again, and the other rows are kept.
    #[test]
    fn a_journal_row_garbled_to_its_full_width_runs_again() {
        let st = short_study();
        let out = scratch("garbled");
        run_study(&st, &out, Shard::WHOLE, &|_, _| {}).unwrap();
        let journal = out.join(JOURNAL);
        let text = std::fs::read_to_string(&journal).unwrap();
        let first = table(&out.join(TABLE));
        // Case 2 failed: its error cell cut short. Case 1: a digit of a metric dropped.
        let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
        let error = &first[1][first[1].len() - 1];
        let two = lines.iter().position(|l| l.starts_with("2,")).unwrap();
        let whole = lines[two].clone();
        lines[two] = lines[two].replace(error.as_str(), &error[..error.len() / 2]);
        assert_ne!(lines[two], whole, "the error cell is written as it is");
        let one = lines.iter().position(|l| l.starts_with("1,")).unwrap();
        // max_moment_n_m: many digits, and no other cell of the row shares them.
        let moment = header(&st)
            .iter()
            .position(|h| h == "max_moment_n_m")
            .unwrap();
        let metric = &first[0][moment];
        assert!(metric.len() > 6, "{metric}");
        lines[one] = lines[one].replacen(metric.as_str(), &metric[..metric.len() - 1], 1);
        let garbled = format!("{}\n", lines.join("\n"));
        assert_ne!(garbled, text);
        std::fs::write(&journal, &garbled).unwrap();
        let (found, rows) = journal_rows(garbled.split_once('\n').unwrap().1, 3);
        assert_eq!(found.len(), header(&st).len() + 1);
        assert_eq!(rows.keys().copied().collect::<Vec<_>>(), [2]);

        let reopened = Journal::open(&st, &out, Shard::WHOLE).unwrap();
        assert_eq!(reopened.pending(), [0, 1]);
        drop(reopened);
        let tally = run_study(&st, &out, Shard::WHOLE, &|_, _| {}).unwrap();
        assert_eq!((tally.ran, tally.failed, tally.rows), (2, 1, 3));
        let again = table(&out.join(TABLE));
        assert_eq!(again[1], first[1]);
        let _ = std::fs::remove_dir_all(&out);
    }

    /// A kill within the first write leaves part of the signature and header: the study
    /// starts afresh; a journal whose rows carry no check (an older boomdyn's) is refused.
    #[test]
    fn a_journal_torn_in_its_header_starts_afresh_and_one_without_checks_is_refused() {
        let st = short_study();
        let out = scratch("torn-head");
        std::fs::create_dir_all(&out).unwrap();
        let head = format!(
            "{}\n{}\n",
            signature(&st, Shard::WHOLE),
            journal_header(&header(&st)).join(",")
        );
        for cut in [5, head.find('\n').unwrap() + 1, head.len() - 4] {
            std::fs::write(out.join(JOURNAL), &head[..cut]).unwrap();
            let tally = run_study(&st, &out, Shard::WHOLE, &|_, _| {}).unwrap();
            assert_eq!((tally.ran, tally.rows), (3, 3), "cut at {cut}");
            let text = std::fs::read_to_string(out.join(JOURNAL)).unwrap();
            assert!(text.starts_with(&head), "cut at {cut}: {text}");
            assert_eq!(text.lines().count(), 5, "cut at {cut}: {text}");
        }
        let old = format!(
            "{}\n{}\n",
            signature(&st, Shard::WHOLE),
            header(&st).join(",")
        );
        std::fs::write(out.join(JOURNAL), old).unwrap();
        assert!(matches!(
            Journal::open(&st, &out, Shard::WHOLE),
            Err(SweepFileError::ForeignJournal { .. })
        ));
        let _ = std::fs::remove_dir_all(&out);
    }

    #[test]
    fn missing_cases_are_listed_as_ranges() {
        assert_eq!(ranges(&[3, 5, 6, 7, 8, 9, 12]), "3, 5-9, 12");
        assert_eq!(ranges(&[1]), "1");
        assert_eq!(
            parse_signature("# boomdyn sweep 00000000000000ff shard 2/3 of 10 cases"),
            Some((255, Shard { index: 2, count: 3 }, 10))
        );
        assert_eq!(parse_signature("# boomdyn sweep 00000000000000ff"), None);
    }
}
