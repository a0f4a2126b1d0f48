"""Parameter studies from Python, on this machine or on a Dask cluster.

The study is the CLI's sweep file (or the same content as a dict). Its cases are split into
batches; each batch runs in parallel in Rust, here or on one Dask worker (on that worker's
threads), and every finished case is appended to the journal of the study's folder, the
CLI's own ``sweep.journal.csv``. The table is then the CLI's ``sweep.csv``, row for row, and an
interrupted study resumes from its journal folder with either tool.
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
from typing import TYPE_CHECKING, Any, Dict, List, Optional, Sequence, Tuple, Union

from . import _boomdyn as _native

if TYPE_CHECKING:  # pragma: no cover
    import pandas

__all__ = ["sweep"]

StudyLike = Union[Dict[str, Any], str, "os.PathLike[str]"]


def _study(study: StudyLike) -> "_native.Study":
    """The study of a dict, a sweep file path or sweep TOML text."""
    if isinstance(study, dict):
        return _native.Study(_native.toml_text(study), "sweep dict", os.getcwd())
    if isinstance(study, str) and ("\n" in study or "=" in study):
        return _native.Study(study, "sweep TOML text", os.getcwd())
    path = os.fspath(study)
    with open(path, encoding="utf-8") as f:
        text = f.read()
    return _native.Study(text, path, os.path.dirname(os.path.abspath(path)))


def _run_batch(indices: Sequence[int], text: str, origin: str, base_toml: str) -> List[List[str]]:
    """Run the cases ``indices`` of the study on a Dask worker, on that worker's threads.

    The study is rebuilt from its text and its base scenario (the cases, a Latin hypercube
    included, are drawn from the definition alone), so the rows equal the CLI's.
    """
    threads: Optional[int] = None
    try:
        from distributed import get_worker

        threads = get_worker().state.nthreads
    except (ImportError, ValueError, AttributeError):
        threads = None
    study = _native.Study(text, origin, None, base_toml)
    return study.run_rows(list(indices), threads)


def _batches(cases: Sequence[int], size: int) -> List[List[int]]:
    """``cases`` in consecutive batches of ``size`` (the last one shorter)."""
    return [list(cases[i : i + size]) for i in range(0, len(cases), size)]


class _Bar:
    """A tqdm progress bar if tqdm is installed and wanted, else nothing."""

    def __init__(self, total: int, done: int, wanted: bool) -> None:
        self.bar = None
        if wanted:
            try:
                from tqdm.auto import tqdm

                self.bar = tqdm(total=total, initial=done, unit="case", desc="boomdyn sweep")
            except ImportError:
                self.bar = None

    def to(self, done: int) -> None:
        if self.bar is not None:
            self.bar.update(done - self.bar.n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def sweep(
    study: StudyLike,
    *,
    client: Any = None,
    batch_size: Optional[int] = None,
    journal: Optional[Union[str, "os.PathLike[str]"]] = None,
    threads: Optional[int] = None,
    shard: Optional[Tuple[int, int]] = None,
    progress: bool = True,
) -> "pandas.DataFrame":
    """Run a parameter study; one row per case, the table of ``boomdyn sweep``.

    ``study`` is a sweep file's path, its TOML text, or the same content as a dict. Without
    ``client`` the cases run on this machine (``threads`` threads, default all cores). With a
    ``dask.distributed.Client`` the cases are split into batches of ``batch_size`` (default:
    about four batches per worker thread) and each batch runs in parallel on one worker.

    ``journal`` is the study's folder: finished cases are appended to its
    ``sweep.journal.csv`` as they complete, ``sweep.csv`` is written at the end, and a study
    interrupted (Ctrl-C, a lost cluster) resumes from it, here or with ``boomdyn sweep --out``.
    Without it, a temporary folder is used and removed. ``shard=(i, n)`` runs only the cases of
    shard i of n, as ``--shard i/n`` does. ``progress`` shows a tqdm bar if tqdm is installed.

    Failed cases are rows with their error in the ``error`` column, as in the CLI. Returns a
    pandas DataFrame of ``sweep.csv``.
    """
    import pandas

    st = _study(study)
    folder = os.fspath(journal) if journal is not None else tempfile.mkdtemp(prefix="boomdyn-sweep-")
    index, count = shard if shard is not None else (1, 1)
    try:
        j = _native.Journal(st, folder, index, count)
        pending = j.pending()
        bar = _Bar(j.total(), j.finished(), progress)
        try:
            if client is None:
                workers = threads or os.cpu_count() or 1
                size = batch_size or max(1, 4 * workers)
                for batch in _batches(pending, size):
                    bar.to(j.run(st, batch, threads))
            elif pending:
                from distributed import as_completed

                text, origin, base = st.parts()
                slots = sum(client.nthreads().values()) or 1
                size = batch_size or max(1, min(256, math.ceil(len(pending) / (4 * slots))))
                futures = client.map(
                    _run_batch,
                    _batches(pending, size),
                    text=text,
                    origin=origin,
                    base_toml=base,
                    pure=False,
                )
                try:
                    for future in as_completed(futures):
                        bar.to(j.record_rows(future.result()))
                except BaseException:
                    client.cancel(futures)
                    raise
        finally:
            bar.close()
        table, _ = j.finish()
        return pandas.read_csv(table)
    finally:
        if journal is None:
            shutil.rmtree(folder, ignore_errors=True)
