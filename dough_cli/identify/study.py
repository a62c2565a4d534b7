"""A study of `dough identify`: Optuna's TPE sampler over a study's free parameters, each trial one
evaluation of the targets (`targets.evaluate`), kept in SQLite so that the same command resumes it.

The study lives at DATA/identify/<study>.db; every trial records each target's measurement and
residual as user attributes, so `--show` prints the best trial's table without simulating anything.
With one worker the sampler's seed fixes every trial's parameters (a study reruns trial for trial);
with several, trials are proposed while others are still running, so which parameters are tried
depends on timing (each trial's own evaluation stays deterministic).
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import os
import signal
import sys
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ..config.identify import IdentifyConfig, StudyConfig
from ..config.paper import Paper
from ..cpu import pinned_environ
from ..errors import ConfigError, DataError, DoughError
from ..interrupt import exit_code, interrupts
from ..stiffness import ForceModel
from .targets import TargetResult, evaluate, moves_band, objective

STUDY_DIR = "identify"


@dataclass(frozen=True)
class StudySettings:
    """Everything a worker process needs to run trials of one study."""

    name: str
    storage: str
    doughs: list[str]
    space: StudyConfig
    cfg: IdentifyConfig
    paper: Paper
    configs: Path
    data_root: Path

    @property
    def database(self) -> Path:
        return Path(self.storage.removeprefix("sqlite:///"))


def _optuna():
    try:
        import optuna
    except ImportError:  # pragma: no cover - optuna is a dependency; a broken install is the user's
        raise ConfigError("dough identify needs optuna: pip install optuna") from None
    optuna.logging.set_verbosity(logging.WARNING)
    # A failed trial is logged with the traceback of its error: the line that names the error is
    # what a user reads; the traceback of a refused parameter set or a Ctrl-C is noise.
    logging.getLogger("optuna.study._optimize").addFilter(_without_traceback)
    return optuna


def _without_traceback(record: logging.LogRecord) -> bool:
    record.exc_info, record.exc_text = None, None
    return True


def _load(settings: StudySettings, create: bool, stream: tuple[int, ...] = ()):
    """The study, with a sampler seeded by the study's seed and `stream`: (trials already run, worker).
    A resumed study or a second worker seeded alike would propose the same startup points again."""
    optuna = _optuna()
    from sqlalchemy.exc import DatabaseError  # optuna's storage is SQLAlchemy's

    seed = int(np.random.SeedSequence((settings.cfg.seed, *stream)).generate_state(1)[0])
    sampler = optuna.samplers.TPESampler(seed=seed, n_startup_trials=8)
    # SQLite makes a file it is asked to open (and fails where its folder is missing): showing a study
    # that was never run must leave the data folder as it is.
    if not create and not settings.database.is_file():
        raise DataError(f"{settings.database}: no study {settings.name!r} (no such file); run one first")
    try:
        if create:
            return optuna.create_study(study_name=settings.name, storage=settings.storage, sampler=sampler,
                                       direction="minimize", load_if_exists=True)  # fmt: skip
        return optuna.load_study(study_name=settings.name, storage=settings.storage, sampler=sampler)
    except KeyError:
        raise DataError(f"{settings.storage}: holds no study {settings.name!r}; run one first") from None
    except (optuna.exceptions.StorageInternalError, DatabaseError) as exc:
        raise _storage_error(settings.database, exc) from None


def _storage_error(database: Path, exc: BaseException) -> DataError:
    """The one line for a study database SQLite cannot use: a file that is no database or was cut
    short (sqlite3.DatabaseError), or one the file system will not let it write (OperationalError:
    read-only, full, no permission). Optuna wraps the second in StorageInternalError."""
    import sqlite3

    cause: BaseException | None = exc
    while cause is not None and not isinstance(cause, sqlite3.Error):
        cause = getattr(cause, "orig", None) or cause.__cause__
    reason = str(cause or exc).splitlines()[0]
    if isinstance(cause, sqlite3.OperationalError):
        return DataError(f"{database}: cannot write the study ({reason}); write elsewhere (--data)")
    return DataError(
        f"{database}: not a readable study database ({reason}); restore it from a copy, or move it aside "
        "to start the study again"
    )


def _check_space(study, settings: StudySettings) -> None:
    """Refuse a study whose trials moved other parameters than its config frees. One it does not free
    could not be shown against its bounds, and --write-configs would write what the study does not
    move; one the trials did not move has no value in the best trial (shown and written without it),
    and trials moving it would be ranked against trials that did not. A study with no parameter yet
    (no trial, or none got past its start) is anyone's."""
    stored = {name for trial in study.trials for name in trial.params}
    if not stored:
        return
    free = set(settings.space.free)
    missing, added = sorted(stored - free), sorted(free - stored)
    if missing or added:
        differs = [f"does not free {', '.join(missing)}"] if missing else []
        differs += [f"frees {', '.join(added)}"] if added else []
        which = (
            f"which the trials in {settings.database} moved" if not added
            else f"which the trials in {settings.database} did not move" if not missing
            else f"unlike the trials in {settings.database}, which moved {', '.join(sorted(stored))}"
        )  # fmt: skip
        raise ConfigError(
            f"{settings.configs / 'identify.yaml'}: studies.{settings.name}.free {' but '.join(differs)}, "
            f"{which}; free exactly the parameters the trials moved, or give the changed parameters a "
            "study of another name"
        )


def _work(settings: StudySettings, n_trials: int, stream: tuple[int, int], callbacks=()) -> None:
    """One worker: `n_trials` trials of the shared study (in a spawned process for --workers), each
    followed by optuna's `callbacks`."""

    def run(trial) -> float:
        space = settings.space.free
        params = {name: trial.suggest_float(name, p.low, p.high, log=p.log) for name, p in space.items()}
        results = evaluate(params, settings.doughs, settings.cfg, settings.paper, settings.configs,
                           settings.data_root, settings.cfg.palpation.fit_seed)  # fmt: skip
        trial.set_user_attr("targets", [asdict(r) for r in results])
        return objective(results)

    study = _load(settings, create=True, stream=stream)
    # A parameter set the simulation refuses (a DoughError) is a failed trial; the study goes on.
    study.optimize(run, n_trials=n_trials, callbacks=list(callbacks), catch=(DoughError,))


def _unless_interrupt(unraisable) -> None:
    """Python's report of an exception it cannot raise, but for an interrupt: one raised in a callback
    from C is dropped there, and the parent sends another."""
    if not isinstance(unraisable.exc_value, KeyboardInterrupt):
        sys.__unraisablehook__(unraisable)


def _worker(settings: StudySettings, n_trials: int, stream: tuple[int, int]) -> None:
    """`_work` in a spawned process. Ctrl-C reaches the whole process group: only the parent acts on
    it, ending each worker by SIGTERM, which the worker takes as an interrupt of its trial and ends
    on without a traceback."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    sys.unraisablehook = _unless_interrupt
    try:
        with interrupts((signal.SIGTERM,)) as seen:
            try:
                _work(settings, n_trials, stream)
            except Exception:
                if seen:  # closing the interrupted trial failed (two workers found the database locked)
                    raise KeyboardInterrupt from None
                raise
    except KeyboardInterrupt:
        raise SystemExit(exit_code()) from None


def run_study(settings: StudySettings, trials: int, workers: int = 1,
              progress: Callable[[int, int], None] | None = None) -> None:  # fmt: skip
    """Add `trials` trials to the study (made if new), on `workers` processes."""
    if not moves_band(settings.space.free):
        # Every trial reads the committed force model (targets.evaluate): one missing is no failed
        # trial of a parameter set but the same error in each, so it is refused before the study.
        ForceModel.load(settings.data_root / "calibration" / "force_model.json")
    settings.database.parent.mkdir(parents=True, exist_ok=True)
    study = _load(settings, create=True)
    _check_space(study, settings)
    done = len(study.trials)
    if workers == 1:
        callbacks = [lambda s, t: progress(len(s.trials) - done, trials)] if progress else []
        _work(settings, trials, (done, 0), callbacks)
        return
    shares = [trials // workers + (i < trials % workers) for i in range(workers)]
    context = multiprocessing.get_context("spawn")
    with pinned_environ():
        processes = [
            context.Process(target=_worker, args=(settings, n, (done, i))) for i, n in enumerate(shares) if n
        ]
        for p in processes:
            p.start()
    try:
        for p in processes:
            p.join()
    except KeyboardInterrupt:
        # Each closes its trial as failed and ends; the caller says what was kept. A SIGTERM that lands
        # in a callback from C (numba compiling) is lost there, so it is sent until each has ended.
        while any(p.is_alive() for p in processes):
            for p in (p for p in processes if p.is_alive()):
                with contextlib.suppress(ProcessLookupError):  # it ended since
                    os.kill(p.pid, signal.SIGTERM)
            for p in processes:
                p.join(timeout=1)
        raise
    failed = [p.exitcode for p in processes if p.exitcode != 0]
    if failed:
        raise DataError(f"{settings.storage}: {len(failed)} of {len(processes)} workers failed; run it again")
    if progress:
        progress(trials, trials)


@dataclass(frozen=True)
class StudySummary:
    trials: int
    best_value: float
    best_params: dict[str, float]
    targets: list[TargetResult]
    history: list[float]  # each finished trial's objective, in order


def summarise(settings: StudySettings) -> StudySummary:
    """The best trial of a finished (or running) study, read from its storage."""
    study = _load(settings, create=False)
    _check_space(study, settings)
    done = [t for t in study.trials if t.value is not None]
    if not done:
        raise DataError(f"{settings.storage}: study {settings.name!r} has no finished trial yet")
    best = min(done, key=lambda t: t.value)
    targets = [TargetResult(**r) for r in best.user_attrs.get("targets", [])]
    return StudySummary(len(done), float(best.value), dict(best.params), targets, [t.value for t in done])
