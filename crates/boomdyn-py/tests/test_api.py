"""The Python API against the CLI: the same scenarios, the same numbers to the bit, the same
messages; errors as typed exceptions; parallel runs; Ctrl-C."""

import os
import pathlib
import signal
import subprocess
import sys
import textwrap
import threading
import time

import numpy as np
import pytest

import boomdyn
from conftest import read_columns, run_cli


@pytest.mark.parametrize("name", boomdyn.presets())
def test_every_preset_round_trips_dict_toml_dict(name, tmp_path, cli):
    d = boomdyn.scenario(name)
    path = tmp_path / f"{name}.toml"
    boomdyn.dump(d, path)
    assert boomdyn.load(path) == d
    # The file is one the CLI accepts: it prints the same case as the preset's.
    out = run_cli(cli, "eval", path)
    ref = run_cli(cli, "eval", "--preset", name)
    assert out.returncode == 0, out.stderr
    assert out.stdout == ref.stdout


def test_the_scenario_dict_has_the_fields_of_the_toml_file():
    d = boomdyn.scenario("luffing")
    assert d["formulation"] == "full"
    assert isinstance(d["booms"], list) and len(d["booms"]) == 2
    assert d["cylinders"][0]["drive"]["kind"] == "hydraulic"
    assert d["platform"] == {"mass": 150.0}

    def no_none(v):
        if isinstance(v, dict):
            return all(no_none(x) for x in v.values())
        if isinstance(v, list):
            return all(no_none(x) for x in v)
        return v is not None

    assert no_none(d), "fields left out are absent, not None"



@pytest.mark.parametrize(
    "preset, extra",
    [("hold", ["--t-end", "1.0"]), ("luffing", ["--t-end", "2.0", "--dt-out", "0.01"])],
)
def test_run_equals_the_cli_csv_to_the_bit(preset, extra, tmp_path, cli):
    out = tmp_path / "cli"
    done = run_cli(cli, "run", "--preset", preset, *extra, "--out", out)
    assert done.returncode == 0, done.stderr
    expected = read_columns(out / "timeseries.csv")
    kwargs = {extra[i].lstrip("-").replace("-", "_"): float(extra[i + 1]) for i in range(0, len(extra), 2)}
    r = boomdyn.run(preset=preset, **kwargs)
    assert r.columns == list(expected)
    for name, values in expected.items():
        got = r[name]
        assert got.dtype == np.float64
        # Bit for bit: the same doubles (NaN-free channels).
        assert np.array_equal(got.view(np.uint64), values.view(np.uint64)), name
    r.to_csv(tmp_path / "python.csv")
    assert (tmp_path / "python.csv").read_bytes() == (out / "timeseries.csv").read_bytes()
    # summary.json: the same content but for the wall times.
    import json

    cli_summary = json.loads((out / "summary.json").read_text())

    def strip(d):
        if isinstance(d, dict):
            return {k: strip(v) for k, v in d.items() if k not in ("wall_time_s", "real_time_factor")}
        if isinstance(d, list):
            return [strip(v) for v in d]
        return d

    assert strip(r.summary) == strip(cli_summary)
    assert r.ideal is not None and r.ideal.formulation == "rigid"
    assert len(r.ideal) == len(r)


def test_compare_gives_both_runs_and_the_deviations_of_the_cli(tmp_path, cli):
    out = tmp_path / "cli"
    done = run_cli(cli, "compare", "--t-end", "0.5", "--out", out)
    assert done.returncode == 0, done.stderr
    c = boomdyn.compare(t_end=0.5)
    for result, name in ((c.flexible, "flexible.csv"), (c.rigid, "rigid.csv")):
        expected = read_columns(out / name)
        for column, values in expected.items():
            assert np.array_equal(result[column], values), column
    import json

    assert c.deviations == json.loads((out / "summary.json").read_text())["deviations"]
    assert c.deviations["max_q1_1"] > 0
    with pytest.raises(boomdyn.ScenarioError, match="compare needs a flexible formulation"):
        boomdyn.compare(formulation="rigid")


def test_a_scenario_dict_edited_in_python_runs_and_differs():
    s = boomdyn.scenario("hold")
    s["time"]["t_end"] = 0.3
    base = s["platform"]["mass"]
    runs = []
    for k in (1, 2, 3):
        s["platform"]["mass"] = k * base
        runs.append(boomdyn.run(s))
    assert all(r.t_reached == pytest.approx(0.3) for r in runs)
    assert not (runs[0]["py"] == runs[1]["py"]).all()
    # The hold preloads balance the rigid arm's statics at a fixed pose, which are linear in
    # the platform's weight: equal steps in mass give equal steps in every cylinder force.
    f = [r.summary["run"]["preloads"] for r in runs]
    for j in range(len(f[0])):
        step1, step2 = f[1][j] - f[0][j], f[2][j] - f[1][j]
        assert abs(step1) > 1.0, f
        assert step2 == pytest.approx(step1, rel=1e-9), f


def test_bad_input_raises_scenario_error_with_the_cli_message(tmp_path, cli):
    text = boomdyn._boomdyn.to_toml(boomdyn.scenario("hold"))
    bad = tmp_path / "bad.toml"
    assert "[platform]\nmass = 150.0\n" in text
    bad.write_text(text.replace("[platform]\nmass = 150.0\n", "[platform]\nmass = -3.0\n"))
    with pytest.raises(boomdyn.ScenarioError) as e:
        boomdyn.run(bad)
    assert isinstance(e.value, ValueError)
    message = str(e.value)
    assert "platform.mass = -3" in message and "expected" in message, message
    done = run_cli(cli, "run", bad, "--out", tmp_path / "out")
    assert done.returncode != 0
    assert f"error: {message}" in done.stderr
    with pytest.raises(boomdyn.ScenarioError, match=r'method = "rk4": expected one of'):
        boomdyn.run(method="rk4")
    with pytest.raises(boomdyn.ScenarioError, match=r"t_end"):
        boomdyn.run(t_end=-1.0)
    with pytest.raises(TypeError, match="unexpected keyword argument 'tend'"):
        boomdyn.run(tend=1.0)
    with pytest.raises(boomdyn.ScenarioError, match="unknown preset|no preset|preset"):
        boomdyn.run(preset="nope")
    s = boomdyn.scenario("hold")
    s["booms"][0]["mass"] = "heavy"
    with pytest.raises(boomdyn.ScenarioError, match="mass"):
        boomdyn.run(s)


def test_a_solver_failure_raises_solver_error_with_the_partial_result():
    s = boomdyn.scenario("hold")
    s["solver"]["max_steps"] = 10
    with pytest.raises(boomdyn.SolverError) as e:
        boomdyn.run(s)
    err = e.value
    assert isinstance(err, RuntimeError)
    assert "maximum of 10 steps" in str(err)
    assert 0 < err.t_reached < 0.1
    partial = err.partial
    assert isinstance(partial, boomdyn.Result)
    assert 1 <= len(partial) and partial.t[-1] <= err.t_reached
    assert all(len(partial[c]) == len(partial) for c in partial.columns)
    assert partial.failure is not None and "maximum of 10 steps" in partial.failure
    assert partial.summary["run"]["failure"] == partial.failure


def test_modes_match_the_cli_table(tmp_path, cli):
    out = tmp_path / "modes"
    done = run_cli(cli, "modes", "--preset", "hold", "--out", out)
    assert done.returncode == 0, done.stderr
    import json

    table = json.loads((out / "modes.json").read_text())
    m = boomdyn.modes(preset="hold")
    cli_modes = table["modes"]
    freqs = [x["frequency_hz"] for x in cli_modes]
    assert np.allclose(m["frequencies_hz"][: len(freqs)], freqs, rtol=0, atol=0)
    assert m["shapes"].shape == (len(m["frequencies_hz"]), len(m["coordinates"]))
    assert m["coordinates"][:2] == ["theta1", "theta2"]
    # Mass-normalized shapes differ from one another.
    assert not np.allclose(m["shapes"][0], m["shapes"][1])
    assert len(boomdyn.modes(preset="hold", count=2)["labels"]) == 2


def test_run_many_runs_in_parallel_without_the_gil_and_keeps_failures_apart():
    ok = boomdyn.scenario("hold")
    ok["time"]["t_end"] = 0.5
    bad = dict(ok, platform=dict(ok["platform"], mass=-1.0))
    failing = boomdyn.scenario("hold")
    failing["solver"]["max_steps"] = 10
    ticks = []
    stop = threading.Event()

    def tick():
        while not stop.is_set():
            ticks.append(1)
            time.sleep(0.001)

    t = threading.Thread(target=tick)
    t.start()
    try:
        results = boomdyn.run_many([ok, bad, failing, ok] * 3, threads=2)
    finally:
        stop.set()
        t.join()
    assert len(results) == 12
    alone = boomdyn.run(ok)
    for i, r in enumerate(results):
        kind = i % 4
        if kind in (0, 3):
            assert isinstance(r, boomdyn.Result)
            assert np.array_equal(r["py"], alone["py"])
        else:
            assert isinstance(r, boomdyn.CaseFailed) and r.index == i
            expected = boomdyn.ScenarioError if kind == 1 else boomdyn.SolverError
            assert isinstance(r.error, expected), r.error
    assert isinstance(results[2].error.partial, boomdyn.Result)
    # The Python thread ran while Rust worked: the GIL was released.
    assert len(ticks) > 5


def test_a_panic_in_rust_becomes_an_exception_not_a_crash():
    for in_work in (False, True):
        with pytest.raises(boomdyn.InternalError, match="internal error in boomdyn.*a test panic"):
            boomdyn._boomdyn._panic_for_tests(in_work)
    assert issubclass(boomdyn.InternalError, RuntimeError)
    # The interpreter and the library go on.
    assert boomdyn.run(preset="hold", t_end=0.01).t_reached == pytest.approx(0.01)


def test_an_absurd_mode_count_is_refused_naming_the_field():
    # It once overflowed a capacity inside the library (a panic).
    for modes in (65, 2**62):
        with pytest.raises(boomdyn.ScenarioError, match=r"booms\[1\]\.modes = .*expected an integer from 0 to 64"):
            boomdyn.run(preset="hold", modes=modes)


def test_ctrl_c_interrupts_a_long_run_quickly(tmp_path):
    script = tmp_path / "long.py"
    script.write_text(
        textwrap.dedent(
            """
            import sys, time, boomdyn
            print("start", flush=True)
            t = time.perf_counter()
            try:
                boomdyn.run(preset="luffing", t_end=10000.0, dt_out=0.01)
            except KeyboardInterrupt:
                print("interrupted", flush=True)
                sys.exit(3)
            """
        )
    )
    p = subprocess.Popen(
        [sys.executable, str(script)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    assert p.stdout.readline().strip() == "start"
    time.sleep(1.5)
    sent = time.perf_counter()
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=30)
    stopped = time.perf_counter() - sent
    assert p.returncode == 3, (out, err)
    assert "interrupted" in out
    assert stopped < 5.0, f"{stopped:.2f} s from SIGINT to exit"


def test_result_to_pandas_has_every_column():
    r = boomdyn.run(preset="hold", t_end=0.1)
    df = r.to_pandas()
    assert list(df.columns) == r.columns
    assert len(df) == len(r)
    assert np.array_equal(df["theta2"].to_numpy(), r["theta2"])
    with pytest.raises(KeyError, match="no channel 'theta9'"):
        r["theta9"]


def test_examples_run(tmp_path):
    examples = sorted((pathlib.Path(__file__).parents[1] / "python" / "examples").glob("*.py"))
    assert examples, "no examples found"
    for example in examples:
        done = subprocess.run(
            [sys.executable, str(example)],
            cwd=tmp_path,
            capture_output=True,
            text=True,
            timeout=600,
            env=dict(os.environ, BOOMDYN_EXAMPLE_QUICK="1"),
        )
        assert done.returncode == 0, f"{example.name}:\n{done.stdout}\n{done.stderr}"


def test_the_wall_time_override_stops_a_long_run_with_its_partial_result():
    with pytest.raises(boomdyn.SolverError, match="wall-time limit of 0.05 s") as e:
        boomdyn.run(preset="hold", t_end=1000.0, max_wall_time=0.05)
    assert 0 < e.value.partial.t_reached <= e.value.t_reached < 1000.0
    assert "max_wall_time" in boomdyn.OVERRIDES


def test_the_compensation_override_puts_the_platform_on_the_commanded_path():
    plain = boomdyn.run(preset="luffing")
    static = boomdyn.run(preset="luffing", compensation="static")
    before = plain.summary["metrics"]["platform_path_error_final_m"]
    after = static.summary["metrics"]["platform_path_error_final_m"]
    assert after < 0.5 * before
    with pytest.raises(boomdyn.ScenarioError, match="compensation"):
        boomdyn.run(preset="luffing", compensation="exact")
