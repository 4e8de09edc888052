"""`rmib validate`: the analytic validation tests T1-T5b on the real dynamic code."""

from __future__ import annotations

import time
from typing import Callable

from ..config import CaseError, apply_overrides
from .specimens import TESTS, Specimen, record

ALLOWED_SECTIONS = ("ice", "water", "bond", "mesh")


def specimen(quick: bool = True, overrides=None, device: str | None = None) -> Specimen:
    base = apply_overrides({}, overrides or [])
    for key in base:
        if key not in ALLOWED_SECTIONS:
            raise CaseError(f"--set {key}.*: validation specimens take only {', '.join(ALLOWED_SECTIONS)} keys")
    mesh = base.get("mesh", {})
    if set(mesh) - {"spacing"}:
        raise CaseError(f"--set mesh.{sorted(set(mesh) - {'spacing'})[0]}: specimens take only mesh.spacing")
    return Specimen(base=base, quick=quick, device=device)


def run_validation(quick: bool = False, overrides=None, device: str | None = None, only: list[str] | None = None,
                   echo: Callable[[str], None] = print) -> list[dict]:
    sp = specimen(quick, overrides, device)
    names = only or list(TESTS)
    unknown = [n for n in names if n not in TESTS]
    if unknown:
        raise CaseError(f"--only {unknown[0]}: unknown test; allowed {', '.join(TESTS)}")
    records = []
    for name in names:
        t0 = time.perf_counter()
        recs = TESTS[name](sp)
        values = ", ".join(f"{r['name']} = {r['measured']:.4g}" for r in recs)
        echo(f"{name}: {values} ({time.perf_counter() - t0:.1f} s)")
        records.extend(recs)
    return records


__all__ = ["run_validation", "specimen", "record", "TESTS"]
