"""Run provenance: which code, on which machine, with which numbers (written as OUT/provenance.json)."""

from __future__ import annotations

import datetime as _dt
import platform
import socket
import subprocess
import sys
from functools import lru_cache
from pathlib import Path


@lru_cache(maxsize=1)
def git_describe() -> str | None:
    """`git describe --always --dirty --tags` of the source tree rmib was imported from, or None
    (installed from a wheel, git absent, or not a repository)."""
    src = Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "-C", str(src), "describe", "--always", "--dirty", "--tags"],
                             capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return None
    return (out.stdout.strip() or None) if out.returncode == 0 else None


@lru_cache(maxsize=1)
def git_commit() -> str | None:
    src = Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "-C", str(src), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return None
    return (out.stdout.strip() or None) if out.returncode == 0 else None


def code_version() -> str:
    """'0.1.0' or '0.1.0+<git describe>' when running from a git checkout."""
    from . import __version__

    g = git_describe()
    return f"{__version__}+{g}" if g else __version__


def _version(module: str) -> str | None:
    try:
        mod = __import__(module)
    except Exception:  # noqa: BLE001 - an absent optional package is simply not listed
        return None
    return getattr(mod, "__version__", None)


def device_name(device: str) -> str:
    import warp as wp

    try:
        return str(wp.get_device(device).name)
    except Exception:  # noqa: BLE001
        return device


def utc_now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def collect(sim, started: str | None = None, restarted_from: str | None = None) -> dict:
    """Everything needed to say how a run's numbers were made."""
    from . import __version__

    info = sim.model.info
    return {
        "rmib_version": __version__,
        "code_version": code_version(),
        "git_commit": git_commit(),
        "git_describe": git_describe(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "versions": {m: _version(m) for m in ("warp", "numpy", "scipy", "meshio", "h5py", "pydantic", "triangle")},
        "device": sim.device,
        "device_name": device_name(sim.device),
        "hostname": socket.gethostname(),
        "start_time": started or utc_now(),
        "command": sys.argv,
        "dt": sim.dt,
        "time_step": info.get("time_step"),
        "factors": info.get("factors"),
        "calibration": info.get("calibration"),
        "bond_model": sim.case.bond.model,
        "restarted_from": restarted_from,
    }
