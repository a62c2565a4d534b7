"""What `dough identify` writes besides its study: the best parameters into the dough and band
configs (`--write-configs`), and the figure of a study's search."""

from __future__ import annotations

import re
from pathlib import Path

from ..config import DoughConfig
from ..config.identify import Between
from ..config.project import load_named, resolve_config
from ..errors import ConfigError, DataError
from ..experiments.report_identify import CHECK_FORMAT, check_path
from ..runs import _git, build_manifest, write_atomic, write_json_atomic
from .study import StudySummary
from .targets import TargetResult


def write_check(data_root: Path, study: str, seed: int, results: list[TargetResult]) -> Path:
    """What `dough identify --check` measured, for the report: DATA/identify/<study>.check.json."""
    path = check_path(data_root, study)
    targets = [{"name": r.name, "measured": r.measured, "wanted": r.wanted, "residual": r.residual,
                "met": r.met, "detail": r.detail} for r in results]  # fmt: skip
    record = {"format": CHECK_FORMAT, "study": study, "palpation_seed": seed, "targets": targets,
              "manifest": build_manifest(None)}  # fmt: skip
    path.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(path, record)
    return path


def _set_field(text: str, section: str, field: str, value: float, path: Path) -> str:
    """`text` (a YAML file) with `field:` under the top-level `section:` set to `value`, its comment
    and layout kept."""
    block = re.search(rf"^{re.escape(section)}:\s*(#.*)?\n((?:[ \t]+.*\n|\s*\n)*)", text, re.M)
    if block is None:
        raise DataError(f"{path}: no `{section}:` block to write {section}.{field} into")
    body = block.group(2)
    line = re.compile(rf"^([ \t]+{re.escape(field)}:[ \t]*)([^\s#]+)", re.M)
    if not line.search(body):
        raise DataError(f"{path}: no `{field}:` under `{section}:`; add it, then write again")
    body = line.sub(lambda m: f"{m.group(1)}{value:.6g}", body, count=1)
    return text[: block.start(2)] + body + text[block.end(2) :]


Edits = dict[Path, list[tuple[str, str, float]]]  # config file -> its (section, field, value) edits


def _edits(params: dict[str, float], doughs: list[str], configs: Path) -> Edits:
    """The edits that write `params` into configs/doughs/<dough>.yaml (`material.*`, every dough of
    the study) and configs/sim.yaml (`band.*`)."""
    targets: Edits = {}
    for name, value in params.items():
        section, field = name.split(".", 1)
        files = [resolve_config("doughs", d, configs) for d in doughs] if section == "material" else [
            resolve_config("top", "sim", configs)]  # fmt: skip
        for path in files:
            targets.setdefault(path, []).append((section, field, value))
    return targets


def _apply(targets: Edits) -> list[Path]:
    """Make the edits, each file replaced whole once its text is complete; returns the files."""
    for path, edits in targets.items():
        text = path.read_text(encoding="utf-8")
        for section, field, value in edits:
            text = _set_field(text, section, field, value, path)
        write_atomic(path, text)
    return list(targets)


def between_shares(between: Between, configs: Path) -> dict[str, float]:
    """Each of `between.doughs`' share of the way from the first end's water to the second's, checked
    before --write-configs writes any file (it writes material, never water, so the shares stay)."""
    lo, hi = (load_named(DoughConfig, "doughs", name, configs) for name in between.ends)
    if lo.water_g == hi.water_g:
        raise ConfigError(
            f"{configs / 'identify.yaml'}: between.ends {' and '.join(between.ends)} hold the same water "
            f"({lo.water_g:g} g), so nothing lies between them; name two doughs of different water"
        )
    shares = {}
    for name in between.doughs:
        dough = load_named(DoughConfig, "doughs", name, configs)
        share = (dough.water_g - lo.water_g) / (hi.water_g - lo.water_g)
        if not 0.0 <= share <= 1.0:
            raise ConfigError(
                f"dough {name}: its water {dough.water_g:g} g is not between {lo.name}'s and {hi.name}'s"
            )
        shares[name] = share
    return shares


def _write_between(between: Between, shares: dict[str, float], configs: Path) -> list[Path]:
    """Write the material `fields` of the doughs `between` the two identified `ends`, each at its share
    (`between_shares`) of the way between theirs (as the ends' files now hold them). Returns the files
    written; write_identified has checked that they may be."""
    lo, hi = (load_named(DoughConfig, "doughs", name, configs) for name in between.ends)
    written = []
    for name, share in shares.items():
        params = {f"material.{f}": (1 - share) * getattr(lo.material, f) + share * getattr(hi.material, f)
                  for f in between.fields}  # fmt: skip
        written += _apply(_edits(params, [name], configs))
    return written


def write_identified(params: dict[str, float], doughs: list[str], between: Between | None, configs: Path,
                     force: bool) -> list[Path]:  # fmt: skip
    """`--write-configs`: `params` into the study's doughs (`material.*`) and configs/sim.yaml
    (`band.*`), then the doughs `between` its ends, if any. Whatever would refuse a file (a `between`
    that does not hold, a committed config without `force`: git tracks it) is checked for every file
    before the first is written. Returns the files written."""
    shares = between_shares(between, configs) if between is not None else {}
    targets = _edits(params, doughs, configs)
    paths = [*targets, *(resolve_config("doughs", name, configs) for name in shares)]
    committed = [p for p in paths if _git("ls-files", "--error-unmatch", str(p.resolve())) is not None]
    if committed and not force:
        raise ConfigError(
            f"{', '.join(map(str, committed))}: committed configs; pass --force to write the parameters "
            "into them (git keeps what they were)"
        )
    written = _apply(targets)
    if between is not None:
        written += _write_between(between, shares, configs)
    return written


def plot_search(summary: StudySummary, title: str, path: Path) -> Path:
    """Each trial's objective and the best so far, against the trial number (log scale)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..plots import save_figure

    values = summary.history
    best = [min(values[: i + 1]) for i in range(len(values))]
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(range(1, len(values) + 1), values, "o", ms=3, color="tab:gray", label="trial")
    ax.plot(range(1, len(values) + 1), best, "-", color="tab:blue", label="best so far")
    ax.set_yscale("symlog", linthresh=1e-2)
    ax.set_xlabel("trial")
    ax.set_ylabel("objective: sum of squared residuals")
    ax.set_title(f"{title}: {summary.trials} trials, best {summary.best_value:.3g}")
    ax.legend(loc="upper right")
    fig.tight_layout()
    return save_figure(fig, path)
