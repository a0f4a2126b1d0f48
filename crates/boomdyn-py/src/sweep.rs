//! Parameter studies from Python: a sweep definition loaded once ([`PyStudy`]), its cases run
//! into rows (on this machine or on a cluster's workers), and the journal that a study (or a
//! shard of it) keeps in its folder ([`PyJournal`]), the CLI's own, so that the table equals
//! `boomdyn sweep`'s and an interrupted study resumes from either side.

use crate::convert::scenario_error;
use crate::interrupt::{interruptible, with_threads};
use boomdyn::io::sweep::{case_row, header, Journal, SweepFileError};
use boomdyn::study::sweep::{run_case, Shard, Study};
use boomdyn::study::Scenario;
use pyo3::exceptions::{PyOSError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;

/// A journal's error: an I/O failure as OSError, a foreign journal or row as ScenarioError.
fn journal_error(e: SweepFileError) -> PyErr {
    match e {
        SweepFileError::Output(_) | SweepFileError::Read { .. } => {
            PyOSError::new_err(e.to_string())
        }
        other => scenario_error(other),
    }
}

/// A sweep definition with its base scenario and cases.
#[pyclass(frozen, name = "Study", module = "boomdyn._boomdyn")]
pub struct PyStudy {
    study: Study,
    text: String,
    origin: String,
}

#[pymethods]
impl PyStudy {
    /// Parse the sweep file text `text` (`origin` names it in errors). The base scenario file
    /// it names is read relative to `base_dir`; `base_toml`, if given, is the base scenario
    /// itself (what a cluster worker receives instead of the file).
    #[new]
    #[pyo3(signature = (text, origin, base_dir=None, base_toml=None))]
    fn new(
        text: String,
        origin: String,
        base_dir: Option<PathBuf>,
        base_toml: Option<String>,
    ) -> PyResult<PyStudy> {
        let dir = base_dir.unwrap_or_else(|| PathBuf::from("."));
        let read = |file: &Path| -> Result<Scenario, boomdyn::study::ScenarioError> {
            match &base_toml {
                Some(t) => Scenario::from_toml(t, &file.display().to_string()),
                None => boomdyn::io::read_scenario(&dir.join(file)),
            }
        };
        let study = Study::from_toml(&text, &origin, &read).map_err(scenario_error)?;
        Ok(PyStudy {
            study,
            text,
            origin,
        })
    }

    /// Number of cases.
    #[getter]
    fn cases(&self) -> usize {
        self.study.cases.len()
    }

    /// The column names of the table, as in `sweep.csv`.
    #[getter]
    fn header(&self) -> Vec<String> {
        header(&self.study)
    }

    /// The definition's text and origin, and the base scenario as TOML: what a worker needs to
    /// rebuild the same study.
    fn parts(&self) -> PyResult<(String, String, String)> {
        Ok((
            self.text.clone(),
            self.origin.clone(),
            self.study.base.to_toml().map_err(scenario_error)?,
        ))
    }

    /// Run the cases `indices` (from 0) in parallel on `threads` threads (None: all cores),
    /// without the GIL; returns their rows (the cells of `sweep.csv`) in the order given. Ctrl-C
    /// stops between cases.
    #[pyo3(signature = (indices, threads=None))]
    fn run_rows(
        &self,
        py: Python<'_>,
        indices: Vec<usize>,
        threads: Option<usize>,
    ) -> PyResult<Vec<Vec<String>>> {
        if let Some(&bad) = indices.iter().find(|&&i| i >= self.study.cases.len()) {
            return Err(PyValueError::new_err(format!(
                "case index {bad}: the study has {} cases (indices from 0)",
                self.study.cases.len()
            )));
        }
        let study = &self.study;
        interruptible(py, |stop: &AtomicBool| {
            with_threads(threads, || {
                indices
                    .par_iter()
                    .map(|&i| {
                        (!stop.load(Ordering::Relaxed)).then(|| case_row(&run_case(study, i)))
                    })
                    .collect::<Option<Vec<_>>>()
            })
        })?
        .map(|rows| rows.unwrap_or_default())
    }
}

/// The journal of a study or shard in its folder.
#[pyclass(frozen, name = "Journal", module = "boomdyn._boomdyn")]
pub struct PyJournal {
    journal: Mutex<Option<Journal>>,
    folder: PathBuf,
}

impl PyJournal {
    fn with<T>(&self, f: impl FnOnce(&Journal) -> PyResult<T>) -> PyResult<T> {
        let guard = self.journal.lock().expect("journal lock");
        match guard.as_ref() {
            Some(j) => f(j),
            None => Err(PyRuntimeError::new_err("the journal is finished")),
        }
    }
}

#[pymethods]
impl PyJournal {
    /// Open or start the journal of `study` (shard `shard_index` of `shard_count`) in
    /// `folder`, creating it; a journal of another study is refused.
    #[new]
    #[pyo3(signature = (study, folder, shard_index=1, shard_count=1))]
    fn new(
        study: &PyStudy,
        folder: PathBuf,
        shard_index: usize,
        shard_count: usize,
    ) -> PyResult<PyJournal> {
        let shard: Shard = format!("{shard_index}/{shard_count}")
            .parse()
            .map_err(scenario_error)?;
        let journal = Journal::open(&study.study, &folder, shard).map_err(journal_error)?;
        Ok(PyJournal {
            journal: Mutex::new(Some(journal)),
            folder,
        })
    }

    /// The cases (from 0) not in the journal when it was opened.
    fn pending(&self) -> PyResult<Vec<usize>> {
        self.with(|j| Ok(j.pending().to_vec()))
    }

    /// Cases finished so far.
    fn finished(&self) -> PyResult<usize> {
        self.with(|j| Ok(j.finished()))
    }

    /// Cases of the journal's shard in all.
    fn total(&self) -> PyResult<usize> {
        self.with(|j| Ok(j.shard_cases()))
    }

    /// Append rows computed elsewhere (by `Study.run_rows`); returns the cases finished.
    fn record_rows(&self, rows: Vec<Vec<String>>) -> PyResult<usize> {
        self.with(|j| {
            let mut n = j.finished();
            for row in rows {
                n = j.record_row(row).map_err(journal_error)?;
            }
            Ok(n)
        })
    }

    /// Run the cases `indices` of `study` here, in parallel on `threads` threads, each
    /// appended to the journal as it finishes; Ctrl-C stops between cases (the finished ones
    /// stay in the journal). Returns the cases finished.
    #[pyo3(signature = (study, indices, threads=None))]
    fn run(
        &self,
        py: Python<'_>,
        study: &PyStudy,
        indices: Vec<usize>,
        threads: Option<usize>,
    ) -> PyResult<usize> {
        let guard = self.journal.lock().expect("journal lock");
        let journal = guard
            .as_ref()
            .ok_or_else(|| PyRuntimeError::new_err("the journal is finished"))?;
        let study = &study.study;
        interruptible(py, |stop: &AtomicBool| {
            with_threads(threads, || {
                indices.par_iter().try_for_each(|&i| {
                    if stop.load(Ordering::Relaxed) {
                        return Ok(());
                    }
                    journal.record(&run_case(study, i)).map(|_| ())
                })
            })
        })??
        .map_err(journal_error)?;
        Ok(journal.finished())
    }

    /// Write `sweep.csv` (every finished case in order) and close the journal; returns its
    /// path and (cases run now, cases failed, rows).
    fn finish(&self) -> PyResult<(PathBuf, (usize, usize, usize))> {
        let journal = self
            .journal
            .lock()
            .expect("journal lock")
            .take()
            .ok_or_else(|| PyRuntimeError::new_err("the journal is finished"))?;
        let t = journal.finish().map_err(journal_error)?;
        Ok((
            self.folder.join(boomdyn::io::sweep::TABLE),
            (t.ran, t.failed, t.rows),
        ))
    }
}
