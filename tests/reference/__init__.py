"""Plain numpy reference oracles for the rmib force laws (see ``docs/model.md``).

These are slow, loop-based float64 implementations meant only for comparing the Warp kernels
against in tests. They import nothing from ``rmib``.
"""

from .forces import *  # noqa: F401,F403
from .forces import __all__  # noqa: F401
