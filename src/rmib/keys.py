"""The keys of a case file as a user reads them (`rmib keys`): each key's type with its bounds, its default
and its description, read from the models of rmib.config, where the docstring under each field is its
description. So the listing cannot drift from what the case accepts."""

from __future__ import annotations

import types
import typing
from dataclasses import dataclass
from typing import Annotated, Literal, Union

import annotated_types as at
from pydantic import BaseModel
from pydantic.fields import FieldInfo
from pydantic_core import PydanticUndefined

from .config import Case, CaseError, _section_models


@dataclass(frozen=True)
class Key:
    name: str
    "Dotted key, as `--set` takes it (a list section's items share one name: structure.radius)."
    type: str
    "What the key takes, with its bounds: 'float (> 0)', '[x, y]', \"'grid' | 'brute'\", 'table'."
    default: str
    "Its default as TOML writes it, 'required', or 'none'."
    description: str
    kind: str = ""
    "For a section of several kinds (mesh.refine): the kind the key belongs to."


_BOUNDS = ((at.Gt, "gt", ">"), (at.Ge, "ge", ">="), (at.Lt, "lt", "<"), (at.Le, "le", "<="),
           (at.MinLen, "min_length", "at least"), (at.MaxLen, "max_length", "at most"))


def _bounds(metadata) -> list[str]:
    out = []
    for item in metadata:
        if isinstance(item, FieldInfo):  # Field(gt=0) inside an Annotated keeps its bounds in .metadata
            out += _bounds(item.metadata)
        for cls, attr, word in _BOUNDS:
            if isinstance(item, cls):
                out.append(f"{word} {getattr(item, attr):g}" + (" items" if attr.endswith("length") else ""))
    return out


def type_text(annotation, metadata=()) -> str:
    """A field's annotation in a user's words: 'float (> 0)', '[x, y]', "'a' | 'b'", 'list of table'."""
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin is Annotated:
        return type_text(args[0], [*args[1:], *metadata])
    bounds = _bounds(metadata)
    suffix = f" ({', '.join(bounds)})" if bounds else ""
    if annotation is type(None):
        return "none"
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return "table"
    if origin is Literal:
        return " | ".join(repr(a) for a in args)
    if origin in (Union, types.UnionType):
        return " | ".join(type_text(a) for a in args) + suffix
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"list of {type_text(args[0])}" + suffix
        parts = [type_text(a) for a in args]
        if len(set(parts)) == 1 and len(parts) <= 3:  # a vector: [x, y] or [x, y, z] of one type
            vector = "[" + ", ".join("xyz"[: len(parts)]) + "]"
            return vector if parts[0] == "float" else f"{vector} of {parts[0]}"
        return "[" + ", ".join(parts) + "]"
    if origin is list:
        return f"list of {type_text(args[0])}" + suffix
    if origin is dict:
        return "table"
    return getattr(annotation, "__name__", str(annotation)) + suffix


def default_text(field: FieldInfo) -> str:
    if field.is_required():
        return "required"
    value = field.default_factory() if field.default is PydanticUndefined else field.default
    return _toml(value)


def _toml(value) -> str:
    if value is None:
        return "none"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, BaseModel):
        return "(its defaults)"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return str(value)


def _description(field: FieldInfo, models: list[type[BaseModel]]) -> str:
    if field.description:
        return field.description
    docs = [m.__doc__.strip().split("\n\n")[0] for m in models if m.__doc__]
    return " ".join(" ".join(d.split()) for d in docs)


def _models(path: str, asked: str | None = None) -> list[type[BaseModel]]:
    """The section models at a dotted path ('' for the case itself); CaseError naming `asked` (the path the
    user gave) and the sections there."""
    models: list[type[BaseModel]] = [Case]
    done = []
    for part in [p for p in path.split(".") if p]:
        fields = {name: f for m in models for name, f in m.model_fields.items()}
        inner = _section_models(fields[part].annotation) if part in fields else []
        if not inner:
            where = ".".join(done) or "the top level"
            raise CaseError(f"keys '{asked or path}': {where} has no section '{part}'; sections there: "
                            f"{', '.join(section_names('.'.join(done)))}")
        models, done = inner, [*done, part]
    return models


def section_names(path: str = "") -> list[str]:
    """The sections (tables) directly inside the section at `path`."""
    return sorted({name for m in _models(path) for name, f in m.model_fields.items()
                   if _section_models(f.annotation)})


def section_keys(path: str = "", asked: str | None = None) -> list[Key]:
    """Every key of the section at `path` ('ice', 'structure.dynamics', 'mesh.refine'; '' for the top
    level), in the order the models declare them; a section of several kinds lists each kind's keys."""
    models = _models(path, asked)
    prefix = f"{path}." if path else ""
    keys = []
    for model in models:
        kind = model.model_fields["kind"].default if len(models) > 1 and "kind" in model.model_fields else ""
        for name, field in model.model_fields.items():
            inner = _section_models(field.annotation)
            keys.append(Key(prefix + name, type_text(field.annotation, field.metadata), default_text(field),
                            _description(field, inner), kind))
    return keys


def all_keys(path: str = "") -> list[Key]:
    """Every key at and below `path`, depth first (a table's keys after the table's own line)."""
    out = []
    for key in section_keys(path):
        out.append(key)
        if is_section(key.name):
            out += all_keys(key.name)
    return out


def is_section(name: str) -> bool:
    """Whether the dotted name is a section (a table of keys), not a key."""
    try:
        _models(name)
    except CaseError:
        return False
    return True


def find(path: str) -> list[Key]:
    """The keys of the section at `path`, or the one key it names (ice.thickness); CaseError otherwise."""
    if not path or is_section(path):
        return section_keys(path)
    parent, _, last = path.rpartition(".")
    keys = [k for k in section_keys(parent, path) if k.name == path]
    if not keys:
        allowed = ", ".join(dict.fromkeys(k.name.rpartition(".")[2] for k in section_keys(parent)))
        raise CaseError(f"keys '{path}': no key '{last}' in {parent or 'the top level'}; allowed: {allowed}")
    return keys
