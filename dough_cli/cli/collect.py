"""`dough collect`: random exploration into a session folder (thin: parse, load, call `collect`)."""

from __future__ import annotations

import shlex
import sys
from collections import Counter
from pathlib import Path

import typer

from ..errors import ConfigError
from ..interrupt import interruptible
from ..units import counted, short_text
from . import common

HELP = (
    "Roll fresh dough balls with random actions and record every transition (paper Sec. V-D).\n\n"
    "Writes DATA/<backend>/<dough>/<session>/ with meta.json (resolved config, seed, version, git commit), "
    "config.yaml, transitions.csv (one row per roll), episodes.csv (why each initialisation ended) and "
    "frames/ (every frame with --view live or save, which sets frames.every to 1; a resumed session keeps "
    "its recorded frames.every).\n\n"
    "Each row reaches the disk as it is written: a killed run keeps every completed roll, and "
    "`dough collect --resume SESSION` continues it. Ctrl-C, SIGTERM and SIGHUP stop it (exit 130, "
    "143, 129; on the rig the arm is stopped first), discarding only the roll in progress. The same "
    "seed gives a byte-identical transitions.csv.\n\n"
    "One writer per session: while a collect (or resume) runs, another on the same session is refused "
    "(exit 3) with the running one's process id."
)

DoughOption = common.option(str | None, "--dough", "-d", metavar="NAME", help="Dough to collect on, a name "
    "in CONFIGS/doughs/, with its protocol from CONFIGS/collect/<dough>.yaml (A, C) unless --config is "
    "given.")  # fmt: skip
ConfigOption = common.option(Path | None, "--config", "-c", metavar="PATH", help="Collect config file "
    "(default: from --dough).")  # fmt: skip
SessionOption = common.option(str | None, "--session", metavar="NAME", help="Session folder name (default: "
    "<dough>-s<seed>).")  # fmt: skip
ResumeOption = common.option(str | None, "--resume", metavar="SESSION", help="Continue SESSION (its name "
    "under --data, or its folder) with the config it was recorded with; a cut-off last row is repaired "
    "first.")  # fmt: skip


@common.handles_errors
@interruptible
def command(
    dough: DoughOption = None,
    config: ConfigOption = None,
    seed: common.SeedOption = None,
    session: SessionOption = None,
    resume: ResumeOption = None,
    backend: common.BackendOption = None,
    dry_run: common.DryRunOption = False,
    overrides: common.SetOption = None,
    configs: common.ConfigsOption = Path("configs"),
    data: common.DataOption = Path("data"),
    view: common.ViewOption = "off",
) -> None:
    from ..backends.hardware.dry_run import output_root, resolve_backend
    from ..collect import CollectProgress, collect, default_session_name, resume_target
    from ..config.base import parse_override
    from ..config.collect import CollectConfig, load_collect_config
    from ..config.project import available_names, resolve_config
    from ..recording.lock import report_to
    from ..recording.schema import META_FILE, given_session, session_path
    from ..view import check_view_mode

    given_session(session)
    check_view_mode(view)  # before the rolls: a missing viz extra must not cost a session
    if resume is not None and not resume.strip():
        raise ConfigError("--resume: empty; give the name or the folder of the session to continue")
    if resume is not None:
        options = {"--dough": dough, "--config": config, "--seed": seed, "--session": session,
                   "--set": overrides, "--backend": backend, "--dry-run": dry_run or None}  # fmt: skip
        given = ", ".join(flag for flag, value in options.items() if value is not None and value != [])
        if given:
            raise ConfigError(f"--resume continues a session with its recorded config; drop {given}")
        cfg, data_root, name = resume_target(data, resume)
        if view != "off" and cfg.frames.every != 1:  # a resume continues with the recorded config
            typer.echo(f"--view {view}: the session keeps the frames it was recorded with "
                       f"(frames.every {cfg.frames.every})", err=True)  # fmt: skip
    else:
        protocols = available_names("collect", configs)
        if config is None and dough is None:
            names = ", ".join(protocols) or f"none in {configs}/collect"
            raise ConfigError(
                f"say which dough: --dough NAME ({names}), or give a collect config with --config PATH"
            )
        borrows = dough not in protocols and dough in available_names("doughs", configs) and protocols
        if config is None and borrows:
            raise ConfigError(
                f"--dough {dough}: no collect protocol for dough {dough} ({Path(configs) / 'collect'} holds "
                f"{', '.join(protocols)}); collect it with another's protocol: --config "
                f"{Path(configs) / 'collect' / protocols[0]}.yaml --dough {dough}"
            )
        where = f"--dough {short_text(str(dough), 100)}"
        path = config if config is not None else resolve_config("collect", dough, configs, where=where)
        seeds = [text for text in overrides or () if parse_override(text)[0] == ["seed"]]
        if seed is not None and seeds:
            given = short_text(seeds[0], 100)
            raise ConfigError(f"--seed {seed} and --set {given} both set the session's seed; give one")
        extra = ([f"dough={dough}"] if dough else []) + ([f"seed={seed}"] if seed is not None else [])
        rig, overrides = resolve_backend(backend, overrides, configs, dry_run, CollectConfig)
        cfg = load_collect_config(path, configs_dir=configs, overrides=overrides, options=extra)
        cfg = common.on_backend(cfg, rig, dry_run)
        if view != "off" and cfg.frames.every != 1:
            # The view shows every roll's frame, so a viewed collect keeps them all.
            every = cfg.frames.every
            typer.echo(f"--view {view}: keeping every frame (frames.every 1, not {every})", err=True)
            cfg = cfg.model_copy(update={"frames": cfg.frames.model_copy(update={"every": 1})})
        data_root = output_root(data, cfg.backend, dry_run)
        name = default_session_name(cfg) if session is None else session

    with report_to(lambda line: typer.echo(line, err=True)), common.progress_bar() as bar:
        task = bar.add_task(f"{name}", total=cfg.protocol.total)

        def show(p: CollectProgress) -> None:
            bar.update(task, completed=p.done, description=f"{name} init {p.episode}")

        try:
            result = collect(
                cfg, data_root=data_root, session=name, resume=resume is not None, progress=show,
                argv=sys.argv,
            )  # fmt: skip
        except KeyboardInterrupt as exc:
            made = session_path(data_root, cfg.backend.kind, cfg.dough.name, name) / META_FILE
            if resume is None and not made.is_file():  # stopped while the world was built (a rig connecting)
                raise common.interrupted(exc, " before the session was made; nothing was written") from None
            where = "" if Path(data_root) == Path("data") else f" --data {shlex.quote(str(data_root))}"
            rerun = f"dough collect --resume {name}{where}"
            raise common.interrupted(exc, f"; every completed roll is on disk: {rerun}") from None

    endings = ", ".join(f"{k} {v}" for k, v in Counter(r.reason for r in result.episodes).items())
    repaired = f"; repaired a cut-off last line in {', '.join(result.repaired)}" if result.repaired else ""
    typer.echo(
        f"{counted(result.transitions, 'transition')} ({result.added} new) in "
        f"{counted(len(result.episodes), 'initialisation')} "
        f"-> {result.directory} [{result.elapsed_s:.1f} s; endings: {endings or 'none'}]{repaired}"
    )
    common.show_view(result.directory, view)
