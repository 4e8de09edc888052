"""Sweep files: a base case, fixed overrides, parameters to vary, mesh seeds -> a list of runs.

A sweep file is TOML (see docs/sweeps.md). `load_sweep(path)` validates it (one-line `SweepError`s
naming the key, the value and what is allowed) and `expand(spec)` turns it into `Run`s, each with a
stable id: a hash of the base case's content, all overrides and the mesh seed. A restarted sweep
thereby finds the runs it has already finished, and an edited sweep reuses the runs it shares with
the old one; a changed base case gives new ids.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from ..config import CaseError, _format_error, _read_toml, apply_overrides, build_case, case_to_dict, parse_override

RANGE_KEYS = frozenset({"start", "stop", "num", "step"})
SEED_KEY = "mesh.seed"


class SweepError(CaseError):
    """Bad sweep input: one line naming the key, the value and what is allowed."""


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


Ref = Union[float, str, list[Union[float, str]]]


class Reference(_Model):
    """Analytic reference drawn in the plots and added to the table (columns `iso.*` or `lindqvist.*`)."""

    kind: Literal["iso_inclined_plane", "lindqvist", "lindqvist_speed"] = "iso_inclined_plane"
    "'iso_inclined_plane': ISO 19906 / Croasdale 2D breaking load on an inclined plane (physics.md §7.2); 'lindqvist': Lindqvist's level-ice resistance of a wedge bow (rmib.analysis.resistance); 'lindqvist_speed': the speed at which a ship's net thrust meets that resistance (drawn on velocity metrics)."
    thickness: Ref = "ice.thickness"
    "Ice thickness [m]: a number, a case key, or a list of them (the first one the case has wins)."
    slope_deg: Ref = "structure.slope_deg"
    "Plane slope, or a bow's stem angle, from the horizontal [deg] (number, case key or list)."
    width: Ref = "structure.width"
    "Plane width, or a bow's beam [m] (number, case key or list)."
    friction: Ref = ["structure.friction", "contact.ice_structure_friction", 0.25]
    "Ice-structure friction coefficient [-] (number, case key or list)."
    entrance_deg: Ref = "structure.entrance_deg"
    "'lindqvist': waterline entrance half-angle [deg]."
    draft: Ref = "structure.length_below"
    "'lindqvist': draft [m]."
    parallel_length: Ref = "structure.parallel_length"
    "'lindqvist': the wedge bow's parallel body at the keel [m] (with the bow, its waterline length)."
    speed: Ref = "structure.velocity"
    "'lindqvist': ship speed [m/s]."
    bollard_pull: Ref = "structure.dynamics.bollard_pull"
    "'lindqvist_speed': the ship's bollard pull [N]."
    open_water_speed: Ref = "structure.dynamics.open_water_speed"
    "'lindqvist_speed': its open-water speed [m/s]."


class Plot(_Model):
    metrics: list[str] = []
    "Table columns or glob patterns ('*.fx_peak') plotted against each varied parameter."
    reference: Reference | None = None
    "Analytic reference curve (optional)."


class SweepFile(_Model):
    name: str | None = None
    "Sweep name (default: the file name without .toml)."
    description: str = ""
    base: str = "default"
    "Base case: a preset name or a case TOML path (relative to the sweep file)."
    quick: bool = False
    "Use the base case's [quick] variant (its short, coarse overrides), as `rmib run --quick`."
    mode: Literal["grid", "zip"] = "grid"
    "'grid': every combination of the varied values; 'zip': the i-th values of all parameters together."
    repeats: Annotated[int, Field(ge=1, le=10000)] = 1
    "Runs per parameter combination, with mesh seeds 0 .. repeats-1 (0 = the unperturbed mesh)."
    seeds: list[Annotated[int, Field(ge=0)]] | None = None
    "Explicit mesh seeds (replaces `repeats`)."
    fixed: dict[str, Any] = {}
    "Overrides applied to every run, as `rmib run --set` keys: \"run.duration\" = 5.0."
    vary: dict[str, Any] = {}
    "Parameters to vary: a list of values or a range {start, stop, num} | {start, stop, step} (stop included)."
    retries: Annotated[int, Field(ge=0, le=20)] = 2
    "Dask retries of a run whose task raised an OSError/MemoryError (a lost worker is rescheduled anyway)."
    plot: Plot = Plot()


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep: the file's settings plus the base case data and the expanded parameters."""

    name: str
    file: SweepFile
    base_data: dict
    base_name: str
    fixed: dict[str, Any]
    vary: dict[str, list]
    seeds: list[int]
    source: Path | None = None

    @property
    def parameters(self) -> list[str]:
        return list(self.vary)


@dataclass(frozen=True)
class Run:
    """One run of a sweep: its id, index in the expansion, varied values, seed and resolved case."""

    run_id: str
    index: int
    seed: int
    params: dict[str, Any]
    overrides: dict[str, Any]
    case: dict | None
    "The resolved case (case_to_dict), or None when the overrides are invalid (see `error`)."
    error: str = ""


# ----------------------------------------------------------------------------------------------


def _flatten(table: dict, prefix: str = "", leaf=None) -> dict[str, Any]:
    """{'run': {'duration': 5}} -> {'run.duration': 5}: TOML dotted keys (run.duration = 5) build tables."""
    out: dict[str, Any] = {}
    for k, v in table.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and not (leaf and leaf(v)):
            if not v:
                raise SweepError(f"{key} = {{}}: empty table")
            out.update(_flatten(v, key + ".", leaf))
        else:
            out[key] = v
    return out


def _is_range(v: dict) -> bool:
    return "start" in v or bool(set(v) & RANGE_KEYS) and set(v) <= RANGE_KEYS


def _tidy(x: float) -> float:
    # 0.1 * 3 -> 0.3, not 0.30000000000000004: values become column entries and file names.
    return float(f"{x:.12g}")


def _number(key: str, name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise SweepError(f"vary.{key}.{name} = {json.dumps(value, default=str)}: expected a finite number")
    return value


def expand_values(key: str, value: Any) -> list:
    """A vary entry -> its list of values. Lists pass; ranges {start, stop, num|step} include stop."""
    if isinstance(value, list):
        if not value:
            raise SweepError(f"vary.{key} = []: give at least one value")
        return list(value)
    if not isinstance(value, dict):
        raise SweepError(f"vary.{key} = {json.dumps(value, default=str)}: expected a list of values or a range "
                         "{start, stop, num} | {start, stop, step}")
    extra = set(value) - RANGE_KEYS
    if extra:
        raise SweepError(f"vary.{key}.{sorted(extra)[0]}: unknown range key; allowed: start, stop, num | step")
    if "start" not in value or "stop" not in value or ("num" in value) == ("step" in value):
        raise SweepError(f"vary.{key} = {json.dumps(value)}: a range needs start, stop and exactly one of num, step")
    start, stop = _number(key, "start", value["start"]), _number(key, "stop", value["stop"])
    if "num" in value:
        num = value["num"]
        if isinstance(num, bool) or not isinstance(num, int) or num < 1:
            raise SweepError(f"vary.{key}.num = {json.dumps(num)}: expected an integer >= 1")
        if num == 1:
            return [start]
        return [_tidy(start + (stop - start) * i / (num - 1)) for i in range(num)]
    step = _number(key, "step", value["step"])
    if step == 0 or (stop - start) * step < 0:
        raise SweepError(f"vary.{key}.step = {step}: must be non-zero and go from start {start} towards stop {stop}")
    count = int(math.floor((stop - start) / step + 1e-9)) + 1
    if count > 100000:
        raise SweepError(f"vary.{key}: {count} values from step {step}; at most 100000")
    ints = all(isinstance(v, int) for v in (value["start"], value["stop"], value["step"]))
    return [start + i * step if ints else _tidy(start + i * step) for i in range(count)]


def parse_sweep(data: dict, name: str = "sweep", source: Path | None = None) -> SweepSpec:
    """Validate a parsed sweep file (dict) and resolve its base case."""
    try:
        f = SweepFile.model_validate(data)
    except ValidationError as exc:
        raise SweepError(f"sweep '{name}': {_format_error(exc)}") from None
    fixed = _flatten(f.fixed)
    vary_raw = _flatten(f.vary, leaf=_is_range)
    if not vary_raw and f.repeats == 1 and not f.seeds:
        raise SweepError(f"sweep '{name}': nothing to vary; give [vary] parameters, repeats > 1 or seeds")
    for key in (*fixed, *vary_raw):
        if key == SEED_KEY:
            raise SweepError(f"sweep '{name}': {key}: set mesh seeds with `repeats` or `seeds`, not as an override")
    both = set(fixed) & set(vary_raw)
    if both:
        raise SweepError(f"sweep '{name}': {sorted(both)[0]} is both fixed and varied")
    vary = {k: expand_values(k, v) for k, v in vary_raw.items()}
    if f.mode == "zip" and len({len(v) for v in vary.values()}) > 1:
        lengths = ", ".join(f"{k}: {len(v)}" for k, v in vary.items())
        raise SweepError(f"sweep '{name}': mode = \"zip\" needs lists of one length; got {lengths}")
    seeds = list(f.seeds) if f.seeds else list(range(f.repeats))
    if len(set(seeds)) != len(seeds):
        raise SweepError(f"sweep '{name}': seeds = {seeds}: repeated seed")
    base = f.base
    if source is not None and (base.endswith(".toml") or "/" in base):
        candidate = (source.parent / base)
        if candidate.exists() or not Path(base).exists():
            base = str(candidate)
    try:
        base_data, base_name = _read_toml(base)
    except CaseError as exc:
        raise SweepError(f"sweep '{name}': base = {json.dumps(f.base)}: {exc}") from None
    quick_table = base_data.pop("quick", None)  # a case's [quick] variant is not a case section
    if f.quick:
        if not isinstance(quick_table, dict) or not quick_table:
            raise SweepError(f"sweep '{name}': quick = true but base '{f.base}' has no [quick] table")
        base_data, base_name = apply_overrides(base_data, quick_table), f"{base_name}-quick"
    return SweepSpec(name=f.name or name, file=f, base_data=base_data, base_name=base_name, fixed=fixed,
                     vary=vary, seeds=seeds, source=source)


def load_sweep(source: str | Path, quick: bool = False, overrides: list[str] | None = None) -> SweepSpec:
    """Read and validate a sweep TOML file, or a shipped example by name (`rmib.sweeps`).
    quick: run every case's [quick] variant (as `quick = true` in the file; `rmib sweep --quick`).
    overrides: KEY=VALUE strings added to the file's [fixed] table (`rmib sweep --set`); they replace a fixed
    key of the same name and, like [fixed], apply after the [quick] variant."""
    path = Path(source)
    if not path.is_file():
        from importlib import resources

        shipped = resources.files("rmib.sweeps") / f"{path.stem}.toml"
        if path.suffix in ("", ".toml") and shipped.is_file():
            text, path = shipped.read_text(), Path(str(shipped))
        else:
            names = ", ".join(sweep_names())
            raise SweepError(f"sweep file '{source}' not found; shipped sweeps: {names}")
    else:
        text = path.read_text()
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"sweep '{source}': invalid TOML: {exc}") from None
    if quick:
        data["quick"] = True
    if overrides:
        fixed = data.setdefault("fixed", {})
        if not isinstance(fixed, dict):
            raise SweepError(f"sweep '{source}': [fixed] must be a table of dotted keys")
        fixed.update(parse_override(o) for o in overrides)
    return parse_sweep(data, path.stem, path)


def sweep_names() -> list[str]:
    from importlib import resources

    return sorted(p.name[:-5] for p in resources.files("rmib.sweeps").iterdir() if p.name.endswith(".toml"))


def _canonical(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)


def run_id(base_data: dict, overrides: dict, seed: int) -> str:
    """Stable id of a run: 12 hex digits of the SHA-256 of base case content, overrides and seed."""
    text = _canonical({"base": base_data, "overrides": overrides, "seed": seed})
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def combinations(spec: SweepSpec) -> list[dict[str, Any]]:
    keys = list(spec.vary)
    if not keys:
        return [{}]
    columns = [spec.vary[k] for k in keys]
    rows = itertools.product(*columns) if spec.file.mode == "grid" else zip(*columns)
    return [dict(zip(keys, r)) for r in rows]


def expand(spec: SweepSpec) -> list[Run]:
    """All runs of a sweep (combinations x seeds), each validated against the case model.

    A run whose overrides make an invalid case is kept with `case=None` and its one-line error, so
    that it is recorded in the table; if every run is invalid the sweep itself is in error."""
    runs: list[Run] = []
    for params in combinations(spec):
        for seed in spec.seeds:
            overrides = {**spec.fixed, **params, SEED_KEY: seed}
            rid = run_id(spec.base_data, overrides, seed)
            try:
                case = case_to_dict(build_case(apply_overrides(spec.base_data, overrides), spec.base_name))
                error = ""
            except CaseError as exc:
                case, error = None, str(exc)
            runs.append(Run(rid, len(runs), seed, params, overrides, case, error))
    if all(r.case is None for r in runs):
        raise SweepError(f"sweep '{spec.name}': every run is invalid, e.g. {runs[0].error}")
    return runs


__all__ = ["Run", "SweepError", "SweepFile", "SweepSpec", "expand", "expand_values", "load_sweep", "parse_sweep",
           "run_id", "sweep_names"]
