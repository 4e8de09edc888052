"""rmib: bonded-DEM simulator of ice-structure interaction in broken and unbroken sea ice.

Public API: `Simulation` (build a case, step it, read arrays), `load_case`, `run_case`, `run_validation`.
"""

import warp as _wp

# No init banner or per-module load lines in rmib's output (Warp >= 1.12 uses log_level, older quiet).
if hasattr(_wp, "LOG_WARNING"):
    _wp.config.log_level = _wp.LOG_WARNING
_wp.config.quiet = True

from .config import Case, CaseError, load_case  # noqa: E402
from .simulation import InstabilityError, Simulation  # noqa: E402

__version__ = "0.1.0"


def run_case(*args, **kwargs):
    from .runner import run_case as _run_case

    return _run_case(*args, **kwargs)


def run_validation(*args, **kwargs):
    from .validation import run_validation as _run_validation

    return _run_validation(*args, **kwargs)


__all__ = ["Case", "CaseError", "InstabilityError", "Simulation", "load_case", "run_case", "run_validation"]
