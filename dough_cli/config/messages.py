"""The one line a config's ValidationError becomes: the file, the first bad field as the dotted path a
user writes, what was wrong in words of the config (not pydantic's), and how many more problems."""

from __future__ import annotations

import re
from typing import Any

from pydantic import BaseModel, ValidationError

from ..errors import ConfigError
from ..units import SHOWN_CHARS as SHOWN
from ..units import parse_length, short_repr, short_text

# A number followed by a unit: "80mm", "5 g", "0.49 N/mm".
_WITH_UNIT = re.compile(r"^\s*[-+]?[0-9.]+(?:[eE][-+]?[0-9]+)?\s*[A-Za-z][A-Za-z/^%0-9]*\s*$")


def _variants(node: Any) -> list[type[BaseModel]]:
    """The models a union (or an Optional) `node` holds."""
    return [a for a in getattr(node, "__args__", ()) if getattr(a, "model_fields", None)]


def _kinds(node: Any) -> dict[str, type[BaseModel]]:
    """`kind` -> variant, for each variant of the discriminated union `node` that has a `kind`."""
    return {str(v.model_fields["kind"].default): v for v in _variants(node) if "kind" in v.model_fields}


def _walk(model: type[BaseModel] | None, loc: tuple) -> tuple[Any, list[bool]]:
    """Follow `loc` through `model`: (the model that holds `loc[-1]`, or None where loc leaves the
    models; for each part, whether it is the tag a discriminated union puts in loc)."""
    node: Any = model
    tags: list[bool] = []
    for part in loc[:-1]:
        fields = getattr(node, "model_fields", None)
        if fields is None or part not in fields:
            # A discriminated union puts the variant's tag in loc: pick that variant.
            node = _kinds(node).get(part)
            tags.append(node is not None)
            continue
        tags.append(False)
        node = fields[part].annotation
        # Optional[Model] -> Model; a union of several models is resolved by its tag at the next step.
        args = _variants(node)
        if len(args) == 1:
            node = args[0]
    # A check across a variant's fields (a model validator) puts the error at the variant's tag.
    last = bool(loc) and loc[-1] in _kinds(node)
    return node, [*tags, last][: len(loc)]


def _union_kinds(holder: Any, loc: tuple) -> list[str]:
    """The `kind` of each variant of the discriminated union at `loc`, which `holder` holds (or which
    `holder` is, at the top)."""
    fields = getattr(holder, "model_fields", None)
    return list(_kinds(fields[loc[-1]].annotation if loc and fields and loc[-1] in fields else holder))


def _other_kind(model: Any, loc: tuple, tags: list[bool], allowed: list[str], via_set: bool) -> str | None:
    """For a field unknown to the variant of a discriminated union that holds it but a field of a sibling
    variant (a `kind` changed with `--set planner.kind=cem`, its old fields left in): what to do."""
    if len(loc) < 2 or not tags[-2]:
        return None
    union, _ = _walk(model, loc[:-1])
    owners = [kind for kind, variant in _kinds(union).items() if loc[-1] in variant.model_fields]
    block = ".".join(str(p) for p, tag in zip(loc[:-2], tags, strict=False) if not tag)
    if not owners or not block:
        return None
    kind = loc[-2]
    anew = f"; to change the kind by --set, give the whole mapping, e.g. --set '{block}={{kind: {kind}}}'"
    fields = ", ".join(allowed)
    return f"unknown field of kind {kind}, a field of kind {', '.join(owners)} (allowed: {fields})" + (
        anew if via_set else ""
    )


def _unit_dropped(given: str) -> str:
    """What to write for a number given with a unit ('80mm'): configs hold bare numbers, lengths in
    metres and the rest in the unit the field's name or description gives (water_g: grams)."""
    try:
        metres = parse_length(given)
    except ConfigError:
        return "a bare number, without a unit (the one the field's name or description gives; lengths in m)"
    return f"a bare number, without a unit (lengths in metres: {short_repr(given)} is {metres:g})"


def format_validation_error(source: str, exc: ValidationError, model: type[BaseModel] | None = None) -> str:
    """One line: the file, the first bad field as a dotted path, what was wrong (for an unknown field,
    the fields allowed there), and how many more problems there are."""
    errors = exc.errors()
    first = errors[0]
    holder, tags = _walk(model, tuple(first["loc"]))
    # The dotted path a user writes in a file or after --set: without the tags of discriminated
    # unions (`backend.hardware.arm.host` is `backend.arm.host`).
    loc = ".".join(short_text(str(p), 40) for p, tag in zip(first["loc"], tags, strict=True) if not tag)
    msg = first["msg"]
    if first["type"] == "value_error":
        msg = msg.removeprefix("Value error, ")  # our validators' own words need no prefix
    msg = short_text(msg, 3 * SHOWN)
    if first["type"] == "extra_forbidden":
        # The fields the model accepts at the mapping that holds the unknown one (none if unknown).
        allowed = sorted(getattr(holder, "model_fields", None) or ())
        msg = "unknown field" + (f"; allowed: {', '.join(allowed)}" if allowed else " (check its spelling)")
        msg = _other_kind(model, tuple(first["loc"]), tags, allowed, "--set" in source) or msg
    elif first["type"] == "missing":
        msg = "field required"
    elif first["type"] in ("union_tag_not_found", "union_tag_invalid"):  # pydantic's words name no field
        ctx = first.get("ctx", {})
        tag = str(ctx.get("discriminator", "kind")).strip("'")
        kinds = _union_kinds(holder, tuple(first["loc"]))
        wrong = "field required"
        if first["type"] == "union_tag_invalid":
            wrong = f"no {tag} {short_repr(ctx.get('tag'))}"
        msg = f"{tag}: {wrong}" + (f"; give one of {', '.join(kinds)}" if kinds else "")
    elif first["type"] in ("float_parsing", "int_parsing") and _WITH_UNIT.match(str(first.get("input"))):
        msg = _unit_dropped(str(first["input"]))
    elif first["type"] in ("model_type", "model_attributes_type"):  # a bare name where fields belong
        kinds = _union_kinds(holder, tuple(first["loc"]))
        named = first.get("input") in kinds and loc
        example = f", e.g. --set '{loc}={{kind: {first['input']}}}'" if named else ""
        msg = f"expected a mapping of fields{example}"
    given = first.get("input")
    hidden = first["type"] in ("missing", "extra_forbidden") or isinstance(given, dict)
    shown = "" if hidden else f" (got {short_repr(given)})"
    more = f" [+{len(errors) - 1} more]" if len(errors) > 1 else ""
    where = f"{loc}: " if loc else ""  # a check across fields (a model validator) has no field
    return f"{source}: {where}{msg}{shown}{more}"
