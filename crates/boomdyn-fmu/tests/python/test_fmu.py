"""The boomdyn FMUs under fmpy: validation, equality with `boomdyn run`, a closed loop with fmpy
as master, independent instances, FMU state rollback, errors through the logger, and the
speed of 1 ms communication steps.

Run by `run.sh` beside this folder, which builds the FMUs and the reference run and passes
their paths in the environment: BOOMDYN (the CLI), FMU_DIR (luffing2.fmu, luffing3.fmu,
maxsteps2.fmu, luffing.toml) and RUN_CSV (timeseries.csv of `boomdyn run --preset luffing`).
"""

import csv
import ctypes
import os
import pathlib
import shutil
import time
import zipfile

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu

FMU_DIR = pathlib.Path(os.environ["FMU_DIR"])
RUN_CSV = pathlib.Path(os.environ["RUN_CSV"])
FMU2 = FMU_DIR / "luffing2.fmu"
FMU3 = FMU_DIR / "luffing3.fmu"

# The scenario's relative tolerance (luffing: solver.rtol = 1e-6).
RTOL = 1e-6


def extract(fmu, where):
    """Unzip `fmu` into the folder `where` (made anew) and return it."""
    if where.exists():
        shutil.rmtree(where)
    with zipfile.ZipFile(fmu) as z:
        z.extractall(where)
    return where


class Log:
    """FMI 2 callbacks whose logger keeps every (status, message)."""

    def __init__(self):
        self.messages = []
        libc = ctypes.CDLL(None)
        libc.calloc.restype = ctypes.c_void_p
        libc.calloc.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
        libc.free.argtypes = [ctypes.c_void_p]

        def logger(env, name, status, category, message):
            self.messages.append((status, message.decode()))

        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(libc.calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(libc.free)


def slave2(unzipped, name="instance", log=None):
    """An initialized FMI 2 slave of the FMU extracted in `unzipped`, at t = 0."""
    md = read_model_description(str(unzipped))
    fmu = FMU2Slave(
        guid=md.guid,
        unzipDirectory=str(unzipped),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName=name,
    )
    fmu.instantiate(callbacks=(log or Log()).callbacks)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    vrs = {v.name: v.valueReference for v in md.modelVariables}
    return fmu, vrs


def read_run():
    """The columns of timeseries.csv as arrays."""
    with open(RUN_CSV) as f:
        rows = list(csv.reader(f))
    header, data = rows[0], np.array(rows[1:], dtype=float)
    return {name: data[:, i] for i, name in enumerate(header)}


def column_of(name):
    """The CSV column of FMU output `name` (None for the cylinder velocity, not in the CSV)."""
    simple = {"platform.x": "px", "platform.y": "py", "platform.ax": "ax", "platform.ay": "ay"}
    if name in simple:
        return simple[name]
    kind, index, rest = name.split("[")[0], name.split("[")[1].split("]")[0], name.split("].")[1]
    if kind == "boom":
        if rest == "angle":
            return f"theta{index}"
        if rest == "angular_velocity":
            return f"dtheta{index}"
        return f"q{index}_{rest[2:-1]}"
    return {
        "length": f"y{index}",
        "force": f"f{index}",
        "pressure_a": f"pa{index}",
        "pressure_b": f"pb{index}",
        "spool": f"spool{index}",
        "velocity": None,
    }[rest]


@pytest.mark.parametrize("fmu", [FMU2, FMU3], ids=["fmi2", "fmi3"])
def test_fmpy_validation_reports_no_problem(fmu):
    assert validate_fmu(str(fmu)) == []


@pytest.mark.parametrize("fmu", [FMU2, FMU3], ids=["fmi2", "fmi3"])
def test_simulate_fmu_equals_boomdyn_run_within_the_solver_tolerance(fmu):
    """Inputs unset, output interval 0.01 s: every output equals timeseries.csv at the same
    times to rtol times the channel's largest magnitude (the scale at which the solver's
    local error test, rtol |x| + atol, holds each state): two integrations of the same
    equations at the same tolerance may differ by that much. With inputs unset and fmpy's stop
    time passed on, the FMU's solver takes the very steps of the run, so the differences are
    at rounding (measured 3e-15 of the channel's largest value); the bound is what the FMU
    promises, not what it happens to reach. The cylinder velocities, not in the CSV,
    are checked against central differences of the lengths at 2 ms, whose error is of order
    dt^2 y''' (bound 1e-3 of the largest velocity)."""
    md = read_model_description(str(fmu))
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    result = simulate_fmu(str(fmu), stop_time=12.5, output_interval=0.01, output=outputs)
    run = read_run()
    t_run = run["t"]
    index = np.searchsorted(t_run, result["time"] - 1e-9)
    assert np.allclose(t_run[index], result["time"], atol=1e-9, rtol=0)
    assert len(result) == 1251
    for name in outputs:
        got = result[name]
        column = column_of(name)
        if column is None:
            j = name.split("[")[1].split("]")[0]
            y = run[f"y{j}"]
            dy = np.gradient(y, t_run)[index]
            scale = np.max(np.abs(dy))
            interior = slice(1, -1)
            assert np.max(np.abs(got - dy)[interior]) <= 1e-3 * scale, name
            continue
        expected = run[column][index]
        scale = max(np.max(np.abs(expected)), 1e-9)
        worst = np.max(np.abs(got - expected))
        assert worst <= RTOL * scale, f"{name}: {worst:e} against {RTOL * scale:e}"


def closed_loop(fmu, vrs, target, steps, h=1e-3, gain=4.0):
    """A proportional controller u = gain (target - y) on cylinder[1].valve_command, applied
    before every step of h seconds; the lengths after each step."""
    y_vr, u_vr = vrs["cylinder[1].length"], vrs["cylinder[1].valve_command"]
    t, lengths = 0.0, []
    for _ in range(steps):
        y = fmu.getReal([y_vr])[0]
        fmu.setReal([u_vr], [gain * (target - y)])
        fmu.doStep(t, h)
        t += h
        lengths.append(fmu.getReal([y_vr])[0])
    return np.array(lengths)


def test_a_proportional_valve_controller_in_python_tracks_a_reference_length(tmp_path):
    fmu, vrs = slave2(extract(FMU2, tmp_path / "u"))
    y0 = fmu.getReal([vrs["cylinder[1].length"]])[0]
    target = y0 + 0.02
    lengths = closed_loop(fmu, vrs, target, 6000)
    error = lengths - target
    # A 2 cm step while cylinder 2 still runs the luffing manoeuvre (its joint opens 20 deg
    # from 0.5 s to 6.5 s, changing the load on cylinder 1): from 3 s on the error stays
    # within 10 % of the step, and within 1 mm on average over the last 3 s. The same loop
    # gives the same errors to 1e-4 mm with dop853 or at rtol 1e-9: this is the plant, not
    # the solver.
    assert abs(error[0]) > 0.019
    assert np.max(np.abs(error[3000:])) < 2e-3, np.max(np.abs(error[3000:]))
    assert np.mean(np.abs(error[3000:])) < 1e-3
    # The spool follows the command (u = 4 / m times the remaining error).
    spool = fmu.getReal([vrs["cylinder[1].spool"]])[0]
    assert abs(spool - 4.0 * (target - lengths[-1])) < 2e-3
    fmu.terminate()
    fmu.freeInstance()


def test_two_instances_stepped_alternately_equal_each_alone(tmp_path):
    unzipped = extract(FMU2, tmp_path / "u")
    outputs = ["cylinder[1].length", "platform.x", "cylinder[2].pressure_a"]

    def alone(kind):
        fmu, vrs = slave2(unzipped, kind)
        got = [run_one(fmu, vrs, kind, k) for k in range(1000)]
        fmu.terminate()
        fmu.freeInstance()
        return got

    def run_one(fmu, vrs, kind, k):
        if kind == "driven":
            y = fmu.getReal([vrs["cylinder[1].length"]])[0]
            fmu.setReal([vrs["cylinder[1].valve_command"]], [4.0 * (2.5 - y)])
        fmu.doStep(k * 1e-3, 1e-3)
        return fmu.getReal([vrs[o] for o in outputs])

    a_alone, b_alone = alone("driven"), alone("free")
    a, va = slave2(unzipped, "driven")
    b, vb = slave2(unzipped, "free")
    a_alt, b_alt = [], []
    for k in range(1000):
        a_alt.append(run_one(a, va, "driven", k))
        b_alt.append(run_one(b, vb, "free", k))
    assert a_alt == a_alone
    assert b_alt == b_alone
    assert a_alt != b_alt
    for f in (a, b):
        f.terminate()
        f.freeInstance()


def test_a_saved_fmu_state_rolls_back(tmp_path):
    fmu, vrs = slave2(extract(FMU2, tmp_path / "u"))
    t = 0.0
    for _ in range(100):
        fmu.doStep(t, 0.01)
        t += 0.01
    state = fmu.getFMUstate()
    u = vrs["cylinder[2].valve_command"]
    watch = [vrs["cylinder[2].length"], vrs["platform.y"]]
    fmu.setReal([u], [0.2])
    for k in range(50):
        fmu.doStep(t + k * 0.01, 0.01)
    first = fmu.getReal(watch)
    fmu.setFMUstate(state)
    assert fmu.getReal([u])[0] == 0.0  # not set at the saved point: its start value
    fmu.setReal([u], [0.2])
    for k in range(50):
        fmu.doStep(t + k * 0.01, 0.01)
    again = fmu.getReal(watch)
    fmu.freeFMUstate(state)
    # The solver starts anew at the restored point: equal within the tolerance.
    assert np.allclose(first, again, rtol=1e-6, atol=1e-9), (first, again)
    fmu.terminate()
    fmu.freeInstance()


def test_null_arrays_with_a_count_are_refused_not_ignored(tmp_path):
    log = Log()
    fmu, vrs = slave2(extract(FMU2, tmp_path / "u"), log=log)
    dll = fmu.dll
    for name in ("fmi2GetReal", "fmi2SetReal"):
        call = getattr(dll, name)
        call.restype = ctypes.c_int
        status = call(ctypes.c_void_p(fmu.component), None, ctypes.c_size_t(1), None)
        assert status == 3, f"{name} with null arrays gave status {status}"  # fmi2Error
        assert "null array" in log.messages[-1][1], log.messages[-1]
    # A zero count with null arrays is a valid empty call.
    status = dll.fmi2GetReal(ctypes.c_void_p(fmu.component), None, ctypes.c_size_t(0), None)
    assert status == 0
    fmu.freeInstance()


def test_an_invalid_scenario_gives_an_error_and_a_logged_message(tmp_path):
    unzipped = extract(FMU2, tmp_path / "u")
    path = unzipped / "resources" / "scenario.toml"
    text = path.read_text()
    assert "[platform]\nmass = 150.0" in text
    path.write_text(text.replace("[platform]\nmass = 150.0", "[platform]\nmass = -1.0"))
    log = Log()
    with pytest.raises(Exception, match="instantiate"):
        slave2(unzipped, log=log)
    assert log.messages, "no message logged"
    status, message = log.messages[-1]
    assert status == 3  # fmi2Error
    assert "platform.mass = -1" in message, message


def test_fmi3_instantiation_of_an_invalid_scenario_logs_the_field(tmp_path):
    unzipped = extract(FMU3, tmp_path / "u")
    path = unzipped / "resources" / "scenario.toml"
    path.write_text(path.read_text().replace("rtol = 0.000001", "rtol = -1.0"))
    md = read_model_description(str(unzipped))
    fmu = FMU3Slave(
        guid=md.guid,
        unzipDirectory=str(unzipped),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="bad",
    )
    messages = []
    with pytest.raises(Exception):
        fmu.instantiate(logMessage=lambda env, status, category, m: messages.append((status, m)))
    assert messages and messages[-1][0] == 3
    assert b"solver.rtol" in messages[-1][1], messages


def test_a_solver_failure_in_do_step_gives_an_error_and_a_logged_message(tmp_path):
    log = Log()
    fmu, _ = slave2(extract(FMU_DIR / "maxsteps2.fmu", tmp_path / "u"), log=log)
    with pytest.raises(FMICallException) as failure:
        t = 0.0
        for _ in range(10000):
            fmu.doStep(t, 0.01)
            t += 0.01
    assert failure.value.status == 3
    status, message = log.messages[-1]
    assert status == 3 and "maximum of 20 steps" in message, message
    # After the error the instance refuses to step, and frees cleanly.
    with pytest.raises(FMICallException):
        fmu.doStep(t, 0.01)
    fmu.freeInstance()


def test_luffing_stepped_at_1_ms_runs_at_least_100_times_faster_than_real_time(tmp_path):
    """12.5 s of luffing in 12 500 steps of 1 ms with fmpy's FMU2Slave as master, reading every
    output after each step, on one core: the CPU time of the process (the machine is shared,
    so wall time is noisier), the least of three runs. Two loops, both reported: fmpy's
    methods (doStep, getReal) and its bound C functions with arrays made once (fmi2DoStep,
    fmi2GetReal), which is what the 100x is asked of. fmpy's own share is the same loop with
    the doStep call left out."""
    unzipped = extract(FMU2, tmp_path / "u")
    md = read_model_description(str(unzipped))
    outputs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
    h, steps = 1e-3, 12500
    vr = (ctypes.c_uint * len(outputs))(*outputs)
    values = (ctypes.c_double * len(outputs))()

    def loop(step, bound):
        fmu, _ = slave2(unzipped)
        start = time.process_time()
        if bound:
            do_step, get_real, c = fmu.fmi2DoStep, fmu.fmi2GetReal, fmu.component
            for k in range(steps):
                if step:
                    do_step(c, k * h, h, 1)
                get_real(c, vr, len(outputs), values)
        else:
            for k in range(steps):
                if step:
                    fmu.doStep(k * h, h)
                fmu.getReal(outputs)
        elapsed = time.process_time() - start
        fmu.terminate()
        fmu.freeInstance()
        return elapsed

    report = {}
    for bound in (False, True):
        total = min(loop(True, bound) for _ in range(3))
        alone = min(loop(False, bound) for _ in range(3))
        report[bound] = (total, alone)
        label = "bound C functions" if bound else "fmpy methods"
        print(
            f"\nluffing, 12.5 s at 1 ms through fmpy ({label}): {total:.3f} s CPU, "
            f"{steps * h / total:.0f}x real time; fmpy's loop and getReal alone {alone:.3f} s "
            f"({100 * alone / total:.0f} %), doStep {total - alone:.3f} s "
            f"({steps * h / max(total - alone, 1e-9):.0f}x real time)"
        )
    total, _ = report[True]
    assert steps * h / total >= 100, f"only {steps * h / total:.0f}x real time"


def test_parameters_set_before_initialization_change_the_plant_and_are_fixed_after(tmp_path):
    unzipped = extract(FMU2, tmp_path / "u")
    md = read_model_description(str(unzipped))
    vrs = {v.name: v.valueReference for v in md.modelVariables}
    log = Log()
    fmu = FMU2Slave(
        guid=md.guid,
        unzipDirectory=str(unzipped),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="heavy",
    )
    fmu.instantiate(callbacks=log.callbacks)
    force = vrs["cylinder[2].force"]
    light = fmu.getReal([force])[0]
    fmu.setupExperiment(startTime=0.0)
    fmu.setReal([vrs["platform.mass"]], [300.0])
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    assert fmu.getReal([vrs["platform.mass"]])[0] == 300.0
    # The equilibrium start carries 150 kg more at the tip: cylinder 2 pushes harder.
    heavy = fmu.getReal([force])[0]
    assert heavy > light + 1000.0, (light, heavy)
    with pytest.raises(FMICallException):
        fmu.setReal([vrs["platform.mass"]], [400.0])
    assert "setting a parameter is not allowed" in log.messages[-1][1]
    # A reset goes back to the scenario's values.
    fmu.reset()
    assert fmu.getReal([vrs["platform.mass"]])[0] == 150.0
    assert fmu.getReal([force])[0] == light
    fmu.freeInstance()
