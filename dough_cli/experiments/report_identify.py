"""The report's identification section: every target `dough identify --check` measured at the
committed parameters (DATA/identify/<study>.check.json), apart from the held-out claims."""

from __future__ import annotations

import json
import math
from pathlib import Path

from ..errors import DataError
from .tables import md_header, md_row

CHECK_FORMAT = "dough-identify-check"
CHECK_DIR = "identify"  # DATA/identify/, beside the studies


def check_path(data_root: Path | str, study: str) -> Path:
    return Path(data_root) / CHECK_DIR / f"{study}.check.json"


def _is_number(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _is_target(t) -> bool:
    """Whether `t` holds every field the section prints, of the type `write_check` writes."""
    return (isinstance(t, dict) and all(isinstance(t.get(k), str) for k in ("name", "wanted", "detail"))
            and isinstance(t.get("met"), bool) and _is_number(t.get("residual"))
            and (t.get("measured") is None or _is_number(t.get("measured"))))  # fmt: skip


def read_checks(data_root: Path) -> list[dict]:
    """The check records under DATA/identify/, by study name; a damaged one is a DataError."""
    records = []
    for path in sorted((Path(data_root) / CHECK_DIR).glob("*.check.json")):
        try:
            record = json.loads(path.read_text(encoding="utf-8"))
            ok = record.get("format") == CHECK_FORMAT and isinstance(record.get("study"), str)
            ok = ok and isinstance(record.get("targets"), list) and all(map(_is_target, record["targets"]))
        except (OSError, ValueError, AttributeError):
            ok = False
        if not ok:
            raise DataError(f"{path}: not a `dough identify --check` record; run the check again")
        records.append(record)
    return records


def _measured(value: float) -> str:
    return "not measured" if value is None or not math.isfinite(value) else f"{value:.3g}"


def identification_section(data_root: Path) -> list[str]:
    """Markdown lines: each study's targets with measured value, residual and whether met."""
    records = read_checks(data_root)
    lines = [
        "## Identification targets (fitted, not held out)",
        "",
        "The simulator's least-known parameters were fitted by `dough identify` to these planner-free "
        "observations of the paper (docs/identification.md); every claim above is held out. Measured by "
        "`dough identify --dough STUDY --check` at the committed parameters, on palpation balls the "
        "study did not fit.",
        "",
    ]
    if not records:
        return [*lines, "Not measured: run `dough identify --dough A --check` (and C).", ""]
    lines += md_header("study", "target", "measured", "wanted", "residual", "met", "detail")
    lines += [md_row(record["study"], t["name"], _measured(t["measured"]), t["wanted"],
                     f"{t['residual']:.3g}", "yes" if t["met"] else "no", t["detail"])
              for record in records for t in record["targets"]]  # fmt: skip
    met = sum(t["met"] for r in records for t in r["targets"])
    total = sum(len(r["targets"]) for r in records)
    return [*lines, "", f"{met} of {total} targets met.", ""]
