"""Loading YAML into frozen pydantic models, with `--set key.path=value` overrides and one-line errors."""

from __future__ import annotations

from pathlib import Path
from typing import Any, TypeVar, get_args

import yaml
from pydantic import BaseModel, ConfigDict, TypeAdapter, ValidationError

from ..errors import ConfigError

M = TypeVar("M", bound=BaseModel)


class Frozen(BaseModel):
    """Base of every config model: immutable, and a typo in a field name is an error, not a default."""

    model_config = ConfigDict(frozen=True, extra="forbid")


def read_yaml(path: Path) -> dict[str, Any]:
    """Read a YAML mapping with `safe_load`; any problem becomes a ConfigError naming the file."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: config file not found; check the path (configs live under configs/)")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(
            f"{path}{where}: not valid YAML ({getattr(exc, 'problem', exc)}); fix the syntax"
        ) from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(
            f"{path}: expected a mapping of fields at the top level, found {type(data).__name__}"
        )
    return data


def parse_override(text: str) -> tuple[list[str], Any]:
    """`"camera.noise_std=0.001"` -> (["camera", "noise_std"], 0.001). The value is parsed as YAML so
    numbers, booleans and lists keep their types."""
    if "=" not in text:
        raise ConfigError(f"--set {text!r}: expected key.path=value, e.g. --set protocol.rolls_per_init=50")
    key, _, raw = text.partition("=")
    parts = [p for p in key.strip().split(".") if p]
    if not parts:
        raise ConfigError(f"--set {text!r}: the key before '=' is empty")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError:
        value = raw
    return parts, value


def apply_overrides(data: dict[str, Any], overrides: list[str] | tuple[str, ...] | None) -> dict[str, Any]:
    """Return a copy of `data` with every `key.path=value` applied (creating nested mappings)."""
    import copy

    out = copy.deepcopy(data)
    for text in overrides or ():
        parts, value = parse_override(text)
        node = out
        for part in parts[:-1]:
            child = node.get(part)
            if child is None:
                child = node[part] = {}
            if not isinstance(child, dict):
                raise ConfigError(f"--set {text!r}: {part!r} is a value, not a group of fields")
            node = child
        node[parts[-1]] = value
    return out


def allowed_fields(model: type[BaseModel] | None, loc: tuple) -> list[str]:
    """The field names the model accepts at the mapping that holds `loc[-1]` (empty if unknown)."""
    node: Any = model
    for part in loc[:-1]:
        fields = getattr(node, "model_fields", None)
        if fields is None or part not in fields:
            # A discriminated union puts the variant's tag in loc: pick that variant.
            variants = [a for a in getattr(node, "__args__", ()) if getattr(a, "model_fields", None)]
            match = [
                v for v in variants if "kind" in v.model_fields and v.model_fields["kind"].default == part
            ]
            if not match:
                return []
            node = match[0]
            continue
        node = fields[part].annotation
        # Optional[Model] -> Model; a union of several models is resolved by its tag at the next step.
        args = [a for a in getattr(node, "__args__", ()) if getattr(a, "model_fields", None)]
        if len(args) == 1:
            node = args[0]
    fields = getattr(node, "model_fields", None)
    return sorted(fields) if fields else []


def format_validation_error(source: str, exc: ValidationError, model: type[BaseModel] | None = None) -> str:
    """One line: the file, the first bad field as a dotted path, what was wrong (for an unknown field,
    the fields allowed there), and how many more problems there are."""
    errors = exc.errors()
    first = errors[0]
    loc = ".".join(str(p) for p in first["loc"]) or "(top level)"
    msg = first["msg"]
    if first["type"] == "extra_forbidden":
        allowed = allowed_fields(model, tuple(first["loc"]))
        msg = "unknown field" + (f"; allowed: {', '.join(allowed)}" if allowed else " (check its spelling)")
    elif first["type"] == "missing":
        msg = "field required"
    given = first.get("input")
    shown = (
        ""
        if first["type"] in ("missing", "extra_forbidden") or isinstance(given, dict)
        else f" (got {given!r})"
    )
    more = f" [+{len(errors) - 1} more]" if len(errors) > 1 else ""
    return f"{source}: {loc}: {msg}{shown}{more}"


def validate(model: type[M] | Any, data: dict[str, Any], source: str) -> M:
    """`data` as `model`: a pydantic model class, or a type such as a discriminated union of them
    (`BackendConfig`). ConfigError names `source` and the first bad field."""
    is_model = isinstance(model, type) and issubclass(model, BaseModel)
    try:
        return model.model_validate(data) if is_model else TypeAdapter(model).validate_python(data)
    except ValidationError as exc:
        # An Annotated union (BackendConfig) lists its variants' fields by the union inside it.
        shape = model if is_model else (get_args(model) or (model,))[0]
        raise ConfigError(format_validation_error(source, exc, shape)) from None


def load_config(model: type[M], path: Path | str, overrides: list[str] | tuple[str, ...] | None = None) -> M:
    """Load `path` as `model`, applying `--set` overrides first. Errors name the file and field."""
    path = Path(path)
    data = apply_overrides(read_yaml(path), overrides)
    return validate(model, data, str(path))
