"""Parameter studies from Python, here and on a Dask LocalCluster, against `boomdyn sweep`:
the same rows case for case (wall times aside), failures as rows, resumable journals, shards."""


import pandas
import pytest

import boomdyn
from conftest import read_table, run_cli

# Eight short cases of `hold` (a Latin hypercube: the design comes from the seed alone), one
# case in four with a negative platform mass, which fails and is kept as a row with its error.
STUDY = """\
sampling = "latin-hypercube"
count = 8
seed = 5
base = { preset = "hold" }

[[parameters]]
field = "platform.mass"
range = [-60.0, 300.0]

[[parameters]]
field = "time.t_end"
range = [0.05, 0.2]
"""


@pytest.fixture(scope="module")
def cli_table(tmp_path_factory, cli):
    folder = tmp_path_factory.mktemp("cli-sweep")
    study = folder / "study.toml"
    study.write_text(STUDY)
    done = run_cli(cli, "sweep", study, "--out", folder / "out")
    assert done.returncode == 0, done.stderr
    table = read_table(folder / "out" / "sweep.csv")
    errors = [row[-1] for row in table[1:]]
    assert any(errors) and not all(errors), "the study has failed and successful cases"
    return study, table


def assert_frame_is_table(df: pandas.DataFrame, table: list) -> None:
    header, rows = table[0], table[1:]
    assert [c for c in df.columns if c != "wall_time_s"] == header
    assert len(df) == len(rows)
    expected = pandas.DataFrame(rows, columns=header)
    for name in header:
        got = df[name]
        want = expected[name]
        if name == "error":
            assert got.fillna("").tolist() == want.tolist()
        else:
            # pandas parsed the CLI's digits; parse the same digits the same way.
            want = pandas.to_numeric(want.replace("", None))
            assert got.tolist() == pytest.approx(want.tolist(), rel=0, abs=0, nan_ok=True), name


def test_a_local_sweep_equals_the_cli(cli_table, tmp_path):
    study, table = cli_table
    df = boomdyn.sweep(study, journal=tmp_path / "local", progress=False)
    assert_frame_is_table(df, table)
    assert read_table(tmp_path / "local" / "sweep.csv") == table


def test_a_dask_sweep_on_two_workers_equals_the_cli(cli_table, tmp_path):
    from distributed import Client, LocalCluster

    study, table = cli_table
    with LocalCluster(
        n_workers=2, threads_per_worker=1, dashboard_address=None, processes=True
    ) as cluster, Client(cluster) as client:
        df = boomdyn.sweep(study, client=client, batch_size=3, journal=tmp_path / "dask")
        # The default batches: about four per worker thread.
        default = boomdyn.sweep(study, client=client, progress=False)
    assert_frame_is_table(df, table)
    assert_frame_is_table(default, table)
    assert read_table(tmp_path / "dask" / "sweep.csv") == table


def test_an_interrupted_cli_study_resumes_from_python_and_back(cli_table, tmp_path, cli):
    study, table = cli_table
    folder = tmp_path / "resume"
    done = run_cli(cli, "sweep", study, "--out", folder)
    assert done.returncode == 0, done.stderr
    # Interrupted after three cases: the signature, the header and three rows are kept.
    journal = folder / "sweep.journal.csv"
    lines = journal.read_text().splitlines(keepends=True)
    journal.write_text("".join(lines[:5]))
    (folder / "sweep.csv").unlink()
    df = boomdyn.sweep(study, journal=folder, progress=False)
    assert_frame_is_table(df, table)
    # And the CLI finds everything done.
    done = run_cli(cli, "sweep", study, "--out", folder)
    assert "0 cases run now (8 done before)" in done.stderr, done.stderr


def test_a_study_as_dict_or_text_is_the_same_study(cli_table, tmp_path):
    _, table = cli_table
    as_dict = {
        "sampling": "latin-hypercube",
        "count": 8,
        "seed": 5,
        "base": {"preset": "hold"},
        "parameters": [
            {"field": "platform.mass", "range": [-60.0, 300.0]},
            {"field": "time.t_end", "range": [0.05, 0.2]},
        ],
    }
    assert_frame_is_table(boomdyn.sweep(as_dict, progress=False, threads=1), table)
    assert_frame_is_table(boomdyn.sweep(STUDY, progress=False, batch_size=1), table)
    with pytest.raises(boomdyn.ScenarioError, match="no field"):
        boomdyn.sweep(dict(as_dict, parameters=[{"field": "platform.weight", "range": [1.0, 2.0]}]))


def test_three_cli_shards_merged_equal_the_unsharded_table(cli_table, tmp_path, cli):
    study, table = cli_table
    shards = []
    for i in (1, 2, 3):
        out = tmp_path / f"shard{i}"
        done = run_cli(cli, "sweep", study, "--shard", f"{i}/3", "--out", out)
        assert done.returncode == 0, done.stderr
        shards.append(out)
    # One shard from Python: the same rows as the CLI's shard.
    df = boomdyn.sweep(study, shard=(2, 3), journal=tmp_path / "py-shard2", progress=False)
    assert read_table(tmp_path / "py-shard2" / "sweep.csv") == read_table(shards[1] / "sweep.csv")
    assert list(df["case"]) == [2, 5, 8]
    done = run_cli(cli, "sweep", "merge", *shards, "--out", tmp_path / "merged")
    assert done.returncode == 0, done.stderr
    assert read_table(tmp_path / "merged" / "sweep.csv") == table
    done = run_cli(cli, "sweep", "merge", shards[0], shards[2], "--out", tmp_path / "partial")
    assert done.returncode != 0
    assert "cases are missing: 2, 5, 8 (shards 2/3 not given)" in done.stderr
