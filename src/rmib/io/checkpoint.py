"""HDF5 checkpoints: everything a restart needs, written atomically, the last K kept.

Layout of one checkpoint file (``OUT/checkpoints/checkpoint_<step>.h5``)::

    /                attrs: format="rmib-checkpoint", format_version, rmib_version, code_version,
                            git_commit, device, device_name, time, step, dt, created
    /case            attr json: the resolved case (all defaults filled in)
    /mesh            points (n, 2), triangles (t, 3), bonds (b, 2)  -- a restart never re-meshes
    /state/<field>   every warp array of `State` (found by iterating the dataclass, so new fields
                     are saved without touching this file); scalar fields as attrs of /state
    /extra/<key>     `Simulation.extra_state()` (structures, contact candidates)
    /rng             attr json: bit-generator state of `sim.rng` when the simulation has one
    /run             attr json: the recorder's history rows, frames written, checkpoint bookkeeping

Restoring builds the Model again from the stored case and mesh (building is deterministic) and then
overwrites every State array, time, step and dt with the stored values, so on the CPU a restarted run
is bit-identical to an uninterrupted one.
"""

from __future__ import annotations

import dataclasses
import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .atomic import atomic_path

FORMAT = "rmib-checkpoint"
FORMAT_VERSION = 1
CHECKPOINT_DIR = "checkpoints"
_NAME = re.compile(r"^checkpoint_(\d+)\.h5$")

__all__ = ["Checkpoint", "Checkpointer", "CheckpointError", "find_checkpoint", "list_checkpoints",
           "read_checkpoint", "restore_simulation", "write_checkpoint"]


class CheckpointError(ValueError):
    """A checkpoint that cannot be read or does not fit (message names the file and the problem)."""


@dataclass
class Checkpoint:
    path: Path
    case: dict
    points: np.ndarray
    triangles: np.ndarray
    bonds: np.ndarray
    state: dict[str, np.ndarray]
    scalars: dict[str, Any]
    extra: dict[str, np.ndarray]
    rng: dict | None
    run: dict
    meta: dict = field(default_factory=dict)
    surfaces: dict = field(default_factory=dict)
    "{structure name: (points, triangles)} of the surface structures, about their reference points."

    @property
    def time(self) -> float:
        return float(self.scalars["time"])

    @property
    def step(self) -> int:
        return int(self.scalars["step"])


def _h5py():
    try:
        import h5py
    except ImportError as exc:  # pragma: no cover - h5py is a dependency
        raise CheckpointError("checkpoints need h5py: pip install h5py") from exc
    return h5py


def _state_fields(state) -> list[dataclasses.Field]:
    return list(dataclasses.fields(state))


def write_checkpoint(path: str | Path, sim, run: dict | None = None) -> Path:
    """Write `sim` (case, mesh, State, extra state, RNG) and the recorder's `run` dict to `path`
    atomically (temp file + fsync + rename)."""
    import warp as wp

    from ..config import case_to_dict
    from ..provenance import code_version, device_name, git_commit, utc_now
    from .. import __version__

    h5py = _h5py()
    path = Path(path)
    state = sim.state
    arrays: dict[str, np.ndarray] = {}
    scalars: dict[str, Any] = {}
    for f in _state_fields(state):
        v = getattr(state, f.name)
        if isinstance(v, wp.array):
            arrays[f.name] = v.numpy()
        elif v is None:
            scalars[f.name] = "__none__"
        else:
            scalars[f.name] = v
    extra = {k: np.asarray(v) for k, v in sim.extra_state().items()}
    rng = getattr(sim, "rng", None)
    rng_state = rng.bit_generator.state if isinstance(rng, np.random.Generator) else None

    def _write(tmp: Path) -> None:
        with h5py.File(tmp, "w") as h:
            h.attrs.update({
                "format": FORMAT, "format_version": FORMAT_VERSION, "rmib_version": __version__,
                "code_version": code_version(), "git_commit": git_commit() or "", "device": sim.device,
                "device_name": device_name(sim.device), "time": float(state.time), "step": int(state.step),
                "dt": float(sim.dt), "created": utc_now(),
            })
            h.create_group("case").attrs["json"] = json.dumps(case_to_dict(sim.case))
            g = h.create_group("mesh")
            g["points"], g["triangles"], g["bonds"] = sim.mesh.points, sim.mesh.triangles, sim.mesh.bonds
            g = h.create_group("state")
            for k, a in arrays.items():
                g.create_dataset(k, data=a)
            g.attrs["scalars"] = json.dumps({k: v for k, v in scalars.items()})
            # time in full float64 precision as its own attr (JSON would round-trip too; this is explicit)
            g.attrs["time"] = float(state.time)
            g = h.create_group("extra")
            for k, a in extra.items():
                g.create_dataset(k, data=a)
            if rng_state is not None:
                h.create_group("rng").attrs["json"] = json.dumps(rng_state)
            h.create_group("run").attrs["json"] = json.dumps(run or {})
            # The structures' surfaces as built, so a restart needs neither their files nor the same files.
            g = h.create_group("surfaces")
            for name, (pts, tris) in sim.structures.host.get("surfaces", {}).items():
                g[f"{name}/points"], g[f"{name}/triangles"] = pts, tris

    atomic_path(path, _write, suffix=".h5")
    return path


def read_checkpoint(path: str | Path) -> Checkpoint:
    h5py = _h5py()
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint '{path}' not found")
    try:
        with h5py.File(path, "r") as h:
            if h.attrs.get("format") != FORMAT:
                raise CheckpointError(f"'{path}' is not an rmib checkpoint (no format='{FORMAT}' attribute)")
            version = int(h.attrs["format_version"])
            if version > FORMAT_VERSION:
                raise CheckpointError(f"checkpoint '{path}' has format version {version}; this rmib reads "
                                      f"up to {FORMAT_VERSION}")
            meta = {k: (v.item() if isinstance(v, np.generic) else v) for k, v in h.attrs.items()}
            case = json.loads(h["case"].attrs["json"])
            points, triangles, bonds = (h["mesh"][k][()] for k in ("points", "triangles", "bonds"))
            state = {k: d[()] for k, d in h["state"].items()}
            scalars = json.loads(h["state"].attrs["scalars"])
            scalars["time"] = float(h["state"].attrs["time"])
            scalars = {k: (None if v == "__none__" else v) for k, v in scalars.items()}
            extra = {}
            if "extra" in h:  # keys may hold '/' (e.g. 'candidates/pair_i'): HDF5 nests them, so walk the tree
                h["extra"].visititems(lambda name, obj: extra.__setitem__(name, obj[()])
                                      if isinstance(obj, h5py.Dataset) else None)
            rng = json.loads(h["rng"].attrs["json"]) if "rng" in h else None
            run = json.loads(h["run"].attrs["json"]) if "run" in h else {}
            surfaces = {name: (g["points"][()], g["triangles"][()]) for name, g in h["surfaces"].items()} \
                if "surfaces" in h else {}
    except OSError as exc:
        raise CheckpointError(f"checkpoint '{path}' cannot be read: {exc}") from None
    return Checkpoint(path, case, points, triangles, bonds, state, scalars, extra, rng, run, meta, surfaces)


RESTART_KEYS = ("contact.skin", "contact.delaunay_gate", "contact.check_missed", "contact.overlap_updates",
                "contact.early_trigger")
"""Non-run keys a restart may change: they choose how candidates are found and checked, not the physics or the
stored state (a changed skin selects the candidates afresh at the restart)."""


def restore_simulation(ckpt: Checkpoint | str | Path, device: str | None = None, run_overrides=None):
    """A `Simulation` at the checkpoint's time. `run_overrides` may change `run.*` keys (e.g. a longer
    duration) and RESTART_KEYS (how contact candidates are found and checked, not what they do); any other
    key would no longer match the stored mesh and state."""
    import warp as wp

    from ..config import CaseError, apply_overrides, build_case, parse_override
    from ..mesh.geometry import mesh_from_arrays
    from ..simulation import Simulation

    if not isinstance(ckpt, Checkpoint):
        ckpt = read_checkpoint(ckpt)
    items = run_overrides.items() if isinstance(run_overrides, dict) else [parse_override(o) for o in run_overrides or []]
    items = list(items)
    for key, _ in items:
        if not key.startswith("run.") and key not in RESTART_KEYS:
            raise CaseError(f"--set {key}: a restart can only change run.* keys and {', '.join(RESTART_KEYS)} "
                            "(the mesh and state are stored)")
    stored, bond = ckpt.case, ckpt.case.get("bond", {})
    # Written before a reading or a force existed, its run went without it: go on so (the unweighted bending
    # stress, outline bonds on c_F, bonds breaking one by one, no form drag of the wind).
    missing = {key: False for key in ("stencil_weights", "edge_flexural_factor", "crack_plane") if key not in bond}
    if missing:
        stored = {**stored, "bond": {**bond, **missing}}
    wind = stored.get("wind")
    if isinstance(wind, dict) and "form_drag" not in wind:  # and its wind dragged the top alone
        stored = {**stored, "wind": {**wind, "form_drag": 0.0}}
    case = build_case(apply_overrides(stored, dict(items)), stored.get("name", "case"),
                      surfaces_stored=bool(ckpt.surfaces))
    mesh = mesh_from_arrays(ckpt.points, ckpt.triangles)
    if not np.array_equal(mesh.bonds, ckpt.bonds):
        raise CheckpointError(f"checkpoint '{ckpt.path}': the stored triangles do not give the stored bonds")
    sim = Simulation(case, device=device or ckpt.meta.get("device"), mesh=mesh, surfaces=ckpt.surfaces, restart=True)
    state = sim.state
    names = {f.name for f in _state_fields(state)}
    # The clock is the stored time on the device: a checkpoint written before it existed restarts too.
    # structure_turn too: every step sets it from the clock (a checkpoint written before it existed restarts);
    # and a structure's displacement and yaw, 0 for every structure before structures could move or turn; and
    # the contacts' indentation speeds, used only by the rate-dependent crushing that came after them; and the
    # normals' orientation sign and rest planes, used only by sheets of varying thickness, which came after it.
    # And the contacts' touches and the crack planes opened, which every step clears before it writes them; and
    # the panels' loads, which came after every field above (a run without panels has them all zero); and the
    # held wave field, which the first step then sums afresh (a run from before it summed it every step).
    missing = [k for k in names if k not in ckpt.state and k not in ckpt.scalars
               and k not in ("clock", "structure_turn", "structure_q", "structure_qdot", "structure_yaw",
                             "structure_contact_rate", "particle_normal_sign", "particle_rest_normal",
                             "particle_stencil_count", "particle_touch", "particle_crack")
               and not k.startswith(("panel_", "wave_held"))]
    if missing:
        raise CheckpointError(f"checkpoint '{ckpt.path}' lacks State field(s) {', '.join(sorted(missing))} "
                              f"(written by an older rmib)")
    for k, a in ckpt.state.items():
        if k not in names:
            raise CheckpointError(f"checkpoint '{ckpt.path}' has State field '{k}' that this rmib does not know")
        old = getattr(state, k)
        if old is None:  # an optional field this build left unset: infer the warp dtype from the data
            vec = a.ndim == 2 and a.shape[1] == 3 and a.dtype == np.float32
            setattr(state, k, wp.array(a, dtype=wp.vec3 if vec else None, device=sim.device))
            continue
        if tuple(old.numpy().shape) != tuple(a.shape):
            raise CheckpointError(f"checkpoint '{ckpt.path}': State.{k} has shape {a.shape}, the model wants "
                                  f"{tuple(old.numpy().shape)}")
        setattr(state, k, wp.array(a, dtype=old.dtype, device=old.device))
    for k, v in ckpt.scalars.items():
        if k in names:
            setattr(state, k, v)
    state.set_time(float(ckpt.scalars["time"]))  # host mirror and device clock from the one float64 time
    state.step = int(ckpt.scalars["step"])
    sim.dt = float(ckpt.meta["dt"])
    sim.model.info["time_step"] = {**sim.model.info.get("time_step", {}), "dt": sim.dt}
    sim.restore_extra_state(dict(ckpt.extra))
    if ckpt.rng is not None and isinstance(getattr(sim, "rng", None), np.random.Generator):
        sim.rng.bit_generator.state = ckpt.rng
    return sim


def list_checkpoints(directory: str | Path) -> list[Path]:
    """Checkpoint files in `directory`, oldest (lowest step) first."""
    d = Path(directory)
    if not d.is_dir():
        return []
    found = [(int(m.group(1)), p) for p in d.iterdir() if (m := _NAME.match(p.name))]
    return [p for _, p in sorted(found)]


def find_checkpoint(target: str | Path) -> Path:
    """A checkpoint file, or the latest checkpoint of a run directory (or of its checkpoints/)."""
    t = Path(target)
    if t.is_file():
        return t
    if t.is_dir():
        for d in (t / CHECKPOINT_DIR, t):
            found = list_checkpoints(d)
            if found:
                return found[-1]
        raise CheckpointError(f"'{t}' holds no checkpoint (looked for {CHECKPOINT_DIR}/checkpoint_*.h5)")
    raise CheckpointError(f"checkpoint '{t}' not found")


class Checkpointer:
    """Decides when to checkpoint (every `checkpoint_interval` s simulated, on step multiples so a
    restarted run checkpoints at the same steps; and/or every `checkpoint_wall_interval` s of wall
    time) and keeps the last `checkpoint_keep` files."""

    def __init__(self, out_dir: str | Path, run_cfg, dt: float, wall_now: float = 0.0, align_steps: int = 1):
        """`align_steps`: checkpoints by simulated time fall on multiples of this many steps (the run
        loop's chunk, e.g. a load-averaging interval), so no partial chunk is ever checkpointed."""
        self.dir = Path(out_dir) / CHECKPOINT_DIR
        self.keep = int(run_cfg.checkpoint_keep)
        a = max(1, int(align_steps))
        self.every_steps = (a * max(1, int(round(run_cfg.checkpoint_interval / (a * dt))))
                            if run_cfg.checkpoint_interval else None)
        self.wall_interval = run_cfg.checkpoint_wall_interval
        self.last_wall = wall_now
        self.written: list[Path] = []

    @property
    def enabled(self) -> bool:
        return self.every_steps is not None or bool(self.written)

    def steps_to_next(self, step: int) -> int | None:
        """Steps until the next simulated-time checkpoint (so the run loop can stop exactly there)."""
        if self.every_steps is None:
            return None
        return self.every_steps - step % self.every_steps

    def due(self, step: int, wall: float) -> bool:
        if self.every_steps is not None and step % self.every_steps == 0:
            return True
        return self.wall_interval is not None and wall - self.last_wall >= self.wall_interval

    def write(self, sim, run: dict, wall: float) -> Path:
        path = write_checkpoint(self.dir / f"checkpoint_{sim.state.step:010d}.h5", sim, run)
        self.last_wall = wall
        self.written.append(path)
        for old in list_checkpoints(self.dir)[:-self.keep]:
            old.unlink(missing_ok=True)
        return path
