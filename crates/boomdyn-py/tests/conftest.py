"""Shared fixtures: the CLI binary the Python results are checked against, and CSV readers."""

import csv
import os
import pathlib
import subprocess

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[3]


@pytest.fixture(scope="session")
def cli() -> pathlib.Path:
    """The `boomdyn` binary: $BOOMDYN_CLI, else target/release/boomdyn of this checkout.
    Missing, the tests fail (they never skip): build it with `cargo build --release -p boomdyn-cli`."""
    path = pathlib.Path(
        os.environ.get("BOOMDYN_CLI", ROOT / "target" / "release" / "boomdyn")
    )
    assert path.is_file(), f"{path} is missing: run `cargo build --release -p boomdyn-cli`"
    return path


def run_cli(cli: pathlib.Path, *args: str) -> subprocess.CompletedProcess:
    """Run the CLI; the completed process (stdout and stderr as text)."""
    return subprocess.run(
        [str(cli), *map(str, args)], capture_output=True, text=True, timeout=600
    )


def read_columns(path: pathlib.Path) -> dict:
    """A CSV of the CLI as {column: float64 array}; Python's float() of Rust's shortest
    round-trip digits gives back the very same doubles."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    return {
        name: np.array([float(r[i]) for r in body], dtype=np.float64)
        for i, name in enumerate(header)
    }


def read_table(path: pathlib.Path, drop=("wall_time_s",)) -> list:
    """A sweep.csv as a list of rows (cells as text), without the wall-time column."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    keep = [i for i, name in enumerate(rows[0]) if name not in drop]
    return [[r[i] for i in keep] for r in rows]
