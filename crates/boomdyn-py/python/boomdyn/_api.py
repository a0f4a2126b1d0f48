"""Scenarios, runs, comparisons and modes: the Python face of boomdyn's ``study`` layer.

Every function takes the scenario as a dict (the TOML file's fields as plain data), a path, or
TOML text, or a preset by name, and the CLI's overrides as keywords: ``formulation``,
``modes``, ``t_end``, ``dt_out``, ``rtol``, ``atol``, ``method``, ``damping_ratio``,
``shaper``, ``shaped_modes``, ``compensation``, ``max_wall_time``. Quantities are SI (m, rad, s, N, Pa).
"""

from __future__ import annotations

import json
import os
from typing import TYPE_CHECKING, Any, Dict, Iterator, List, Optional, Sequence, Union

import numpy as np

from . import _boomdyn as _native
from ._boomdyn import InternalError, ScenarioError

if TYPE_CHECKING:  # pragma: no cover
    import pandas

#: What a scenario argument may be: a dict of the TOML file's fields, a path, or TOML text.
ScenarioLike = Union[Dict[str, Any], str, "os.PathLike[str]"]

__all__ = [
    "Result",
    "Comparison",
    "SolverError",
    "CaseFailed",
    "presets",
    "scenario",
    "load",
    "dump",
    "run",
    "compare",
    "modes",
    "run_many",
]


class SolverError(RuntimeError):
    """The solver stopped before the end time.

    ``t_reached`` is the time of the last sample (s); ``partial`` is the :class:`Result` with
    every sample up to it (its ``summary`` says which run failed and why).
    """

    def __init__(self, message: str, t_reached: float, partial: "Result") -> None:
        super().__init__(message)
        self.t_reached = t_reached
        self.partial = partial


class CaseFailed(Exception):
    """One case of :func:`run_many` that did not run to its end.

    ``index`` is its position in the list (from 0); ``error`` is the :class:`ScenarioError`,
    :class:`SolverError` (with its partial result) or :class:`InternalError` it raised alone.
    """

    def __init__(self, index: int, error: Exception) -> None:
        super().__init__(f"case {index + 1}: {error}")
        self.index = index
        self.error = error


class Result:
    """The samples of one run, channel by channel, named as the columns of the CLI's CSV.

    ``result["theta2"]`` is a float64 numpy array (the samples are copied from Rust once, when
    first asked for); ``result.t`` the sample times (s); ``result.columns`` the names in CSV
    order and ``result.units`` their SI units; ``result.summary`` the content of the CLI's
    ``summary.json``. ``to_pandas()`` and ``to_csv(path)`` give a DataFrame and the CLI's file.
    """

    def __init__(self, outcome: "_native.Outcome", which: str) -> None:
        self._outcome = outcome
        self._which = which
        self._data: Optional[Dict[str, np.ndarray]] = None
        self._units: Dict[str, str] = {}
        self._summary: Optional[Dict[str, Any]] = None
        #: For a :func:`run`, the rigid arm ideally tracking the same references (the path
        #: the metrics compare with); None otherwise.
        self.ideal: Optional[Result] = None

    def _columns(self) -> Dict[str, np.ndarray]:
        if self._data is None:
            data: Dict[str, np.ndarray] = {}
            for name, unit, values in self._outcome.columns(self._which):
                data[name] = values
                self._units[name] = unit
            self._data = data
        return self._data

    @property
    def columns(self) -> List[str]:
        """The channel names, in the order of the CSV file (``t`` first)."""
        return list(self._columns())

    @property
    def units(self) -> Dict[str, str]:
        """The SI unit of every channel (``rad``, ``m``, ``N``, ``Pa``, ``1`` for the spool)."""
        self._columns()
        return dict(self._units)

    @property
    def t(self) -> np.ndarray:
        """Sample times (s)."""
        return self._columns()["t"]

    @property
    def t_reached(self) -> float:
        """Time of the last sample (s): the end time unless the run stopped early."""
        t = self.t
        return float(t[-1]) if len(t) else 0.0

    @property
    def formulation(self) -> str:
        """The equations of this run: "full", "paper" or "rigid"."""
        return self._outcome.formulation() if self._which == "run" else "rigid"

    @property
    def failure(self) -> Optional[str]:
        """Why this run stopped early, or None."""
        f = self._outcome.failure(self._which)
        return None if f is None else f[0]

    @property
    def summary(self) -> Dict[str, Any]:
        """The content of the CLI's ``summary.json`` for the case (both runs, the metrics)."""
        if self._summary is None:
            self._summary = json.loads(self._outcome.summary_json())
        return self._summary

    def __getitem__(self, name: str) -> np.ndarray:
        data = self._columns()
        try:
            return data[name]
        except KeyError:
            raise KeyError(
                f"no channel {name!r}: the channels are {', '.join(data)}"
            ) from None

    def __contains__(self, name: object) -> bool:
        return name in self._columns()

    def __iter__(self) -> Iterator[str]:
        return iter(self._columns())

    def __len__(self) -> int:
        """Number of samples."""
        return len(self.t)

    def to_pandas(self) -> "pandas.DataFrame":
        """The samples as a pandas DataFrame, one column per channel (imports pandas)."""
        import pandas

        data = self._columns()
        return pandas.DataFrame({name: data[name] for name in data})

    def to_csv(self, path: Union[str, "os.PathLike[str]"]) -> None:
        """Write the CLI's CSV of this run (``timeseries.csv``), byte for byte."""
        self._outcome.write_csv(self._which, os.fspath(path))

    def __repr__(self) -> str:
        state = "complete" if self.failure is None else f"stopped: {self.failure}"
        return (
            f"<boomdyn.Result {self.formulation}: {len(self)} samples to "
            f"t = {self.t_reached:g} s, {len(self.columns)} channels, {state}>"
        )


class Comparison:
    """A flexible case against the rigid arm, as ``boomdyn compare`` runs it.

    ``flexible`` and ``rigid`` are the two :class:`Result` s, ``deviations`` the largest
    differences of the seed paper's Figs. 3-6 (dict), ``summary`` the CLI's ``summary.json``.
    """

    def __init__(self, outcome: "_native.Outcome") -> None:
        self.flexible = Result(outcome, "run")
        self.rigid = Result(outcome, "ideal")
        self._outcome = outcome

    @property
    def summary(self) -> Dict[str, Any]:
        """The content of the CLI's ``summary.json`` of ``boomdyn compare``."""
        return self.flexible.summary

    @property
    def deviations(self) -> Dict[str, float]:
        """max |theta2|, |px|, |py| differences (rad, m) and max |q1_1| (m), as in Figs. 3-6."""
        return dict(self.summary["deviations"])

    def __repr__(self) -> str:
        d = self.deviations
        return (
            f"<boomdyn.Comparison max |px| {d['max_px']:.3e} m, "
            f"max |py| {d['max_py']:.3e} m, max |q1_1| {d['max_q1_1']:.3e} m>"
        )


def presets() -> List[str]:
    """The names of the presets that ship with boomdyn (``boomdyn presets``)."""
    return list(_native.presets())


def scenario(preset: str = "hold") -> Dict[str, Any]:
    """The complete scenario of a preset as a dict with the fields of the TOML file.

    Edit it and pass it to :func:`run`, or write it with :func:`dump`.
    """
    return _native.scenario(preset)


def load(path: Union[str, "os.PathLike[str]"]) -> Dict[str, Any]:
    """Read and validate a scenario file; the scenario as a dict."""
    return _native.load(os.fspath(path))


def dump(scenario: ScenarioLike, path: Union[str, "os.PathLike[str]"]) -> None:
    """Write a scenario (validated first) as a TOML file that ``boomdyn run`` accepts."""
    text = _native.to_toml(scenario)
    with open(os.fspath(path), "w", encoding="utf-8") as f:
        f.write(text)


def _source(scenario: Optional[ScenarioLike]) -> Any:
    if isinstance(scenario, os.PathLike):
        return os.fspath(scenario)
    return scenario


def _checked(outcome: "_native.Outcome", result: Result, ideal: Result) -> None:
    """Raise SolverError if either run stopped early, with the partial result."""
    for which, r in (("run", result), ("ideal", ideal)):
        failure = outcome.failure(which)
        if failure is not None:
            label = outcome.formulation() if which == "run" else "rigid"
            message, t = failure
            raise SolverError(f"{label} run: {message}", t, result)


def run(
    scenario: Optional[ScenarioLike] = None, *, preset: Optional[str] = None, **overrides: Any
) -> Result:
    """Simulate one case, as ``boomdyn run`` does.

    The scenario's formulation runs with its drives as given, beside the rigid arm ideally
    tracking the same references; the returned :class:`Result` is the first, its ``ideal``
    attribute the second, and ``summary["metrics"]`` compares them. Without ``scenario`` and
    ``preset``, the preset ``hold``.

    Raises :class:`ScenarioError` for an invalid scenario or override (the CLI's message),
    :class:`SolverError` if a run stops early (with ``t_reached`` and ``partial``), and
    KeyboardInterrupt on Ctrl-C.
    """
    outcome = _native.run(_source(scenario), preset, overrides)
    result, ideal = Result(outcome, "run"), Result(outcome, "ideal")
    result.ideal = ideal
    _checked(outcome, result, ideal)
    return result


def compare(
    scenario: Optional[ScenarioLike] = None, *, preset: Optional[str] = None, **overrides: Any
) -> Comparison:
    """Run a flexible case against the rigid arm, as ``boomdyn compare`` does.

    Raises :class:`ScenarioError` also for the rigid formulation or an arm without modes (which
    have nothing to compare), and :class:`SolverError` as :func:`run` does.
    """
    outcome = _native.compare(_source(scenario), preset, overrides)
    c = Comparison(outcome)
    _checked(outcome, c.flexible, c.rigid)
    return c


def modes(
    scenario: Optional[ScenarioLike] = None,
    *,
    preset: Optional[str] = None,
    pose: Optional[Sequence[float]] = None,
    cylinders: str = "locked",
    count: Optional[int] = None,
    **overrides: Any,
) -> Dict[str, Any]:
    """Natural modes at the static equilibrium of the scenario's pose, as ``boomdyn modes``.

    ``pose`` replaces the initial boom angles (rad); ``cylinders`` is "locked" (oil columns as
    springs) or "passive"; ``count`` keeps the lowest modes. Returns a dict:
    ``frequencies_hz``, ``damping_ratios``, ``growth_rates`` (1/s, NaN for stable modes;
    the frequency is NaN for unstable ones), ``eigenvalues`` (w^2, 1/s^2) as arrays,
    ``shapes`` (modes x coordinates, mass-normalized), ``coordinates`` (their names),
    ``labels`` (one line per mode), ``equilibrium`` (z0) and ``preloads`` (N).
    """
    d = _native.modes(
        _source(scenario), preset, overrides, None if pose is None else list(pose), cylinders
    )
    if count is not None:
        if count < 0:
            raise ScenarioError(f"count = {count}: expected a number of modes >= 0")
        for key in ("frequencies_hz", "growth_rates", "damping_ratios", "eigenvalues", "shapes"):
            d[key] = d[key][:count]
        d["labels"] = d["labels"][:count]
    return d


def run_many(
    scenarios: Sequence[ScenarioLike], threads: Optional[int] = None, **overrides: Any
) -> List[Union[Result, CaseFailed]]:
    """Run many cases in parallel in Rust (``threads`` threads, default all cores), the GIL
    released. Returns, in order, a :class:`Result` per case that ran to its end and a
    :class:`CaseFailed` for each other (refused, or stopped early: its ``error`` holds the
    partial result). The overrides apply to every case.
    """
    items = [_source(s) for s in scenarios]
    out: List[Union[Result, CaseFailed]] = []
    for index, entry in enumerate(_native.run_many(items, threads, overrides)):
        if isinstance(entry, tuple):
            _, kind, message = entry
            error: Exception = (
                ScenarioError(message) if kind == "scenario" else InternalError(message)
            )
            out.append(CaseFailed(index, error))
            continue
        result, ideal = Result(entry, "run"), Result(entry, "ideal")
        result.ideal = ideal
        try:
            _checked(entry, result, ideal)
            out.append(result)
        except SolverError as e:
            out.append(CaseFailed(index, e))
    return out
