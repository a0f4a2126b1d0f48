"""boomdyn: flexible multibody dynamics of articulated booms, from Python.

The folding-boom aerial work platform of the seed paper and the machines of its family:
elastic booms with Ritz modes in floating frames, hydraulic cylinders, a platform mass;
flexible against rigid. The work is done by boomdyn's Rust library; results come back as
numpy arrays named as the CLI's CSV columns, in SI units.

>>> import boomdyn
>>> r = boomdyn.run(preset="hold", t_end=0.5)
>>> r["py"].shape == r.t.shape
True

Scenarios: :func:`presets`, :func:`scenario`, :func:`load`, :func:`dump`.
Runs: :func:`run`, :func:`compare`, :func:`run_many`, :func:`modes`.
Studies: :func:`sweep` (here or on a Dask cluster).
Errors: :class:`ScenarioError` (a ValueError naming the field), :class:`SolverError` (with
``t_reached`` and ``partial``), :class:`CaseFailed`, :class:`InternalError` (a bug: please
report it).
"""

from ._api import (
    CaseFailed,
    Comparison,
    Result,
    SolverError,
    compare,
    dump,
    load,
    modes,
    presets,
    run,
    run_many,
    scenario,
)
from ._boomdyn import OVERRIDES, InternalError, ScenarioError
from ._sweep import sweep

try:
    from importlib.metadata import version as _version

    __version__ = _version("boomdyn")
except Exception:  # pragma: no cover - running from a source tree
    __version__ = "unknown"

__all__ = [
    "CaseFailed",
    "Comparison",
    "InternalError",
    "OVERRIDES",
    "Result",
    "ScenarioError",
    "SolverError",
    "compare",
    "dump",
    "load",
    "modes",
    "presets",
    "run",
    "run_many",
    "scenario",
    "sweep",
]
