"""Atomic file writes.

Everything a run writes (frames, collections, results) goes through here so that a run killed
at any moment leaves either the previous complete file or the new complete file, never a torn one.
The recipe: write a temp file in the *same directory* (so ``os.replace`` is a rename within one
filesystem, which POSIX and Windows both make atomic), flush + fsync it, then replace.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any, Callable

import numpy as np

__all__ = [
    "atomic_path",
    "replace_atomic",
    "to_jsonable",
    "write_bytes_atomic",
    "write_json_atomic",
    "write_text_atomic",
]


def _default_mode() -> int:
    # mkstemp creates 0600 files; give outputs the mode a plain open() would (0666 & ~umask).
    # Reading the umask means setting it, so do it once at import, not per write (threads).
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


_DEFAULT_MODE = _default_mode()


def _fsync_dir(directory: Path) -> None:
    # Persist the rename itself (the directory entry); not possible/needed on Windows.
    if os.name != "posix":
        return
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _temp_name(path: Path, suffix: str = ".tmp") -> Path:
    # Unique name next to the target; the leading dot hides it (ls, ParaView file dialogs).
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    os.close(fd)
    return Path(tmp)


def replace_atomic(tmp: str | os.PathLike, path: str | os.PathLike) -> None:
    """fsync ``tmp`` (written by someone else, e.g. meshio) and atomically move it onto ``path``."""
    tmp, path = Path(tmp), Path(path)
    with open(tmp, "rb+") as f:
        os.fsync(f.fileno())
    os.replace(tmp, path)
    _fsync_dir(path.parent)


def atomic_path(path: str | os.PathLike, writer: Callable[[Path], Any], suffix: str = "") -> None:
    """Call ``writer(tmp_path)`` to fill a temp file, then atomically move it onto ``path``.

    Temp names normally end in ``.tmp``; writers that pick the format from the extension
    (meshio) need the real one last, so with ``suffix`` (e.g. ``".vtu"``) the temp name ends in it.
    On any exception the temp file is removed and ``path`` is untouched.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _temp_name(path, ".tmp" + suffix if suffix else ".tmp")
    try:
        writer(tmp)
        try:
            # Keep an existing file's permissions; new files get the usual umask-derived mode.
            mode = path.stat().st_mode & 0o7777 if path.exists() else _DEFAULT_MODE
            os.chmod(tmp, mode)
        except OSError:
            pass
        replace_atomic(tmp, path)
    except BaseException:
        # BaseException: also clean up on KeyboardInterrupt; the target is never touched.
        tmp.unlink(missing_ok=True)
        raise


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> None:
    """Atomically write ``data`` to ``path`` (creating parent directories)."""
    data = bytes(data)

    def _write(tmp: Path) -> None:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())

    atomic_path(path, _write)


def write_text_atomic(path: str | os.PathLike, text: str, encoding: str = "utf-8") -> None:
    """Atomically write ``text`` to ``path``; newlines are written as given (no translation)."""
    write_bytes_atomic(path, text.encode(encoding))


def to_jsonable(obj: Any) -> Any:
    """Recursively convert numpy scalars/arrays, tuples, Paths to plain JSON types; NaN/inf -> None.

    Strict JSON has no NaN/Infinity tokens (``json.dumps`` would emit invalid ``NaN``), so
    non-finite floats become ``null``.
    """
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.generic):  # numpy scalar (float64, int32, bool_, str_ ...)
        return to_jsonable(obj.item())
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    return obj


def write_json_atomic(path: str | os.PathLike, obj: Any) -> None:
    """Atomically write ``obj`` as JSON (indent=2, sorted keys, numpy converted, NaN -> null).

    Serialisation happens fully in memory *before* any file is touched, so an object that
    cannot be serialised raises and leaves an existing ``path`` intact.
    """
    # allow_nan=False: to_jsonable already removed NaN; anything left is a bug, fail loudly.
    text = json.dumps(to_jsonable(obj), indent=2, sort_keys=True, allow_nan=False)
    write_text_atomic(path, text + "\n")
