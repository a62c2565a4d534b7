"""Named config files: `--dough A` means `configs/doughs/A.yaml`, relative to a `--configs` directory.

A config file may name another instead of repeating it (`dough: A` in a collect file). The loader
resolves such references, validates each referenced file on its own (so an error names the file
that holds the bad field), and routes `--set` overrides into them: `--set dough.water_g=12` edits the
dough file's `water_g`, `--set dough=B` swaps the reference.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pydantic import BaseModel

from ..errors import ConfigError
from ..units import short_repr, short_text
from .base import (
    FOLDER_NOT_CONFIG,
    M,
    apply_overrides,
    is_file,
    is_folder,
    parse_override,
    read_yaml,
    validate,
)

# kind -> folder under the configs directory that holds the files of that kind ("" = top level).
REFERENCE_KINDS: dict[str, str] = {
    **{kind: kind for kind in ("doughs", "collect", "roll", "experiments", "backends")},
    "top": "",
}


def available_names(kind: str, configs_dir: Path | str) -> list[str]:
    """The names `kind` offers: stems of the YAML files in its folder, sorted."""
    folder = Path(configs_dir) / REFERENCE_KINDS[kind]
    return sorted(p.stem for p in folder.glob("*.yaml")) if folder.is_dir() else []


def resolve_config(kind: str, ref: str, configs_dir: Path | str, where: str = "") -> Path:
    """`ref` as a file: a path is taken as given (relative to the working directory); a name is
    `<configs_dir>/<folder of kind>/<name>.yaml`. A missing file is a ConfigError listing the names
    there are. `where` prefixes the message (the file and field that made the reference)."""
    if kind not in REFERENCE_KINDS:
        raise ValueError(f"unknown config kind {kind!r}")
    prefix = f"{where}: " if where else ""
    if ref.endswith((".yaml", ".yml")) or "/" in ref or "\\" in ref:  # a path; anything else a name
        path = Path(ref)
        if is_folder(path):
            raise ConfigError(f"{prefix}{short_text(str(path), 200)} {FOLDER_NOT_CONFIG}")
        if not is_file(path):
            # A path in a config file is not read from that file's folder: say from where it was.
            here = short_text(str(Path.cwd()), 200) if not path.is_absolute() else ""
            relative = f" (a relative path is read from the working directory, {here})" if here else ""
            raise ConfigError(
                f"{prefix}config file {short_text(str(path), 200)} not found{relative}; check the path"
            )
        return path
    path = Path(configs_dir) / REFERENCE_KINDS[kind] / f"{ref}.yaml"
    if not is_file(path):
        names = available_names(kind, configs_dir)
        offer = f"allowed: {', '.join(names)}" if names else f"{path.parent} holds none; check --configs"
        raise ConfigError(
            f"{prefix}no config named {short_repr(ref)} ({short_text(str(path), 200)} not found); {offer}"
        )
    return path


def load_named(
    model: type[M] | Any,
    kind: str,
    ref: str | Path,
    configs_dir: Path | str,
    overrides: list[str] | tuple[str, ...] = (),
) -> M:
    """The config `ref` names (a name under `configs_dir`'s folder for `kind`, or a path; see
    `resolve_config`) as `model`, after `--set` overrides. The one loader of a single named file."""
    path = resolve_config(kind, str(ref), configs_dir)
    data = apply_overrides(read_yaml(path), overrides)
    return validate(model, data, f"{path} after --set" if overrides else str(path))


def split_overrides(
    overrides: list[str] | tuple[str, ...], references: dict[str, Any]
) -> tuple[list[str], dict[str, list[str]], list[str]]:
    """Sort overrides into: those that replace a whole reference (`dough=B`), those that edit inside a
    referenced file (`dough.water_g=12` -> `water_g=12` for the dough), and the file's own."""
    whole: list[str] = []
    inside: dict[str, list[str]] = {field: [] for field in references}
    own: list[str] = []
    for text in overrides:
        parts, _ = parse_override(text)
        if parts[0] in references and len(parts) == 1:
            whole.append(text)
        elif parts[0] in references:
            key, _, raw = text.partition("=")
            inside[parts[0]].append(f"{key.strip().split('.', 1)[1]}={raw}")
        else:
            own.append(text)
    return whole, inside, own


def load_composed(
    model: type[M],
    path: Path | str,
    *,
    configs_dir: Path | str,
    references: dict[str, tuple[str, type[BaseModel]]],
    overrides: list[str] | tuple[str, ...] = (),
    absent: dict[str, str] | None = None,
    options: list[str] | tuple[str, ...] = (),
) -> M:
    """Load `path` as `model`, where each field in `references` (field -> (kind, sub-model)) may be a
    name, a path or an inline mapping. Each part is validated with its own file named in errors.
    `absent`: field -> the name a field left out of the file stands for (else the model's default).
    `options`: overrides a command's own options make (`--dough A` is `dough=A`), applied before
    `overrides` and, not being --set, not named in errors as such."""
    path = Path(path)
    whole, inside, own = split_overrides([*options, *overrides], references)
    said = split_overrides(overrides, references)  # what the user gave with --set
    data = apply_overrides(read_yaml(path), whole + own)
    for field, (kind, sub_model) in references.items():
        value = data.get(field, (absent or {}).get(field))
        if value is None and not inside[field]:
            continue  # absent: the model's default (or its "field required" error) applies
        if isinstance(value, str):
            sub_path = resolve_config(kind, value, configs_dir, where=f"{path}: {field}")
            sub_data, source = read_yaml(sub_path), str(sub_path)
        elif value is None or isinstance(value, dict):
            sub_data, source = dict(value or {}), f"{path}: {field}"
        else:
            folder = Path(configs_dir) / REFERENCE_KINDS[kind]
            raise ConfigError(
                f"{path}: {field}: expected a name of a file in {folder}, a path to a YAML file, or a "
                f"mapping of fields; got {short_repr(value)}"
            )
        if inside[field]:
            sub_data = apply_overrides(sub_data, inside[field], prefix=f"{field}.")
            source += " after --set" if said[1][field] else ""
        data[field] = validate(sub_model, sub_data, source)
    return validate(model, data, f"{path} after --set" if said[0] or said[2] else str(path))
