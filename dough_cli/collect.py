"""Random exploration (paper Sec. IV-C, V-D): roll fresh balls with random actions and record every
transition, for the dynamics model to learn from.

Per roll: ell ~ U[w, ell_max], delta ~ U[delta_min, h - tip_clearance] (the paper: h), alpha = +-1
with equal odds, all from one generator per initialisation; the hand rolls at the highest point
(`roll_motion`).

It is the episode loop (`loop.run_episode`) with the random sampler as its policy, in an
environment without a goal, recorded by a `SessionRecorder`.

A session rolls `initialisations` fresh balls, as the paper did (A: 4 x 150 rolls, C: 6 x 100). A
ball ends (`COLLECT_ENDINGS`, explained in `env.ENDINGS`) at its step cap (`rolls_per_init`), or
early where it physically must: the log is longer than `restart.max_length`, no action is allowed (w >
ell_max or h - tip_clearance < delta_min: a slab), the highest point left the workspace, perception
lost the dough, or the backend refused the motion; and, only with `restart.progress`, once its
progress diminishes relative to its own first rolls. No further ball makes up for one that ended
early: the session holds what the balls gave, and episodes.csv says how each ended.
Initialisation i gets `SeedSequence(seed, spawn_key=(i,))`: its reset seed and action generator do
not depend on how many initialisations came before, so the same seed gives the same session byte for
byte.

Resume: completed rows stay. On the simulator the unfinished initialisation is re-run from its seed
and every recorded row is checked against the re-run (the result equals an uninterrupted session);
on other backends the world cannot be rewound, so it ends as "interrupted" and the next begins.
"""

from __future__ import annotations

import functools
import os
import time
from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext, suppress
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from .backends import Backend, make_backend
from .config.base import as_read_now, format_validation_error
from .config.collect import CollectConfig
from .env import ENDINGS, SessionRecorder, make_env
from .errors import ConfigError, DataError, DoughError, with_note
from .interrupt import signal_name, signal_of, until_done
from .loop import StepRecord, raise_on_fault, run_episode
from .perception.features import Perceiver
from .planning import RandomPlanner
from .policies import PlannerPolicy
from .recording import EpisodeRecord, SessionReader, SessionWriter, find_session, read_meta, session_path
from .recording.lock import acquire
from .recording.schema import given_session
from .recording.write import refuse_existing
from .runs import build_manifest, first_difference, resolved_config_dump
from .types import DoughState
from .units import counted

# Backends whose world is a pure function of (reset seed, motions), so a killed initialisation can be
# re-run to exactly where it stopped.
REWINDABLE_BACKENDS = frozenset({"sim"})

# The endings an initialisation can have (every one is a key of env.ENDINGS).
COLLECT_ENDINGS = (
    "step_cap", "stalled", "too_long", "no_action", "left_workspace", "unsafe", "lost_from_view",
    "hardware_fault", "interrupted",
)  # fmt: skip


@dataclass(frozen=True)
class CollectProgress:
    """Reported after every recorded (or, on resume, re-checked) roll and once at the start."""

    done: int
    total: int
    episode: int
    state: DoughState | None


@dataclass(frozen=True)
class CollectResult:
    directory: Path
    session: str
    transitions: int
    added: int
    episodes: tuple[EpisodeRecord, ...]
    repaired: tuple[str, ...]
    elapsed_s: float


def default_session_name(cfg: CollectConfig) -> str:
    return f"{cfg.dough.name}-s{cfg.seed}"


def exploration_policy(cfg: CollectConfig) -> PlannerPolicy:
    """The paper's random sampler (Sec. IV-C): ell ~ U[w, ell_max], delta ~ U[delta_min,
    h - tip_clearance]; the environment adds alpha = +-1 from the same generator."""
    b = cfg.bounds
    return PlannerPolicy(RandomPlanner(b.ell_max, b.delta_min, b.tip_clearance))


def load_session_config(directory: Path | str) -> CollectConfig:
    """The resolved config a session was recorded with (from its meta.json)."""
    reader = SessionReader(directory)
    source = f"{reader.directory}/meta.json config"
    if reader.meta.get("kind") == "roll":
        raise DataError(
            f"{reader.directory}: a roll session (written by `dough roll`), not a collect session; "
            "`dough collect --resume` cannot continue it (a roll is not resumed: run `dough roll` again)"
        )
    if "config" not in reader.meta:
        raise DataError(
            f"{source}: missing; not a session `dough collect` wrote, so it cannot be resumed or read as one"
        )
    try:
        return CollectConfig.model_validate(reader.meta.get("config"))
    except ValidationError as exc:  # recorded by another version of the package
        raise DataError(f"{format_validation_error(source, exc)}; start a new session") from None


def resume_target(data_root: Path | str, ref: str) -> tuple[CollectConfig, Path, str]:
    """(config, data root, session name) to resume the session `ref` (a folder or a name)."""
    # Absolute but with its links kept: a session kept elsewhere and linked into its place sits there.
    directory = Path(os.path.abspath(find_session(data_root, ref)))
    cfg = load_session_config(directory)
    expected = Path(cfg.backend.kind) / cfg.dough.name / directory.name
    if directory.parts[-3:] != expected.parts:
        raise DataError(
            f"{directory}: a {cfg.backend.kind} session of dough {cfg.dough.name} must sit at "
            f"<data>/{expected}; move it back to resume it"
        )
    return cfg, directory.parents[2], directory.name


class _Collector:
    def __init__(self, cfg: CollectConfig, recorder: SessionRecorder, progress):
        self.cfg, self.recorder, self.progress = cfg, recorder, progress
        self.writer = recorder.writer
        self.policy = exploration_policy(cfg)
        self.total = cfg.protocol.total
        self.done = 0
        self.episodes: list[EpisodeRecord] = []

    def _report(self, episode: int, state: DoughState | None) -> None:
        if self.progress is not None:
            self.progress(CollectProgress(self.done, self.total, episode, state))

    def _count(self, episode: int, step: StepRecord) -> None:
        self.done += 1
        self._report(episode, step.transition.next_state)

    def _ended(self, record: EpisodeRecord) -> None:
        self.episodes.append(record)
        # The progress bar counts the most a session can hold; a ball that ended early gives up the
        # rolls it did not make.
        self.total -= self.cfg.protocol.rolls_per_init - record.rolls

    def pending_rows(self) -> tuple[int, list[str]]:
        """On resume: (first initialisation to run, recorded rows of it that a re-run must match)."""
        rows, lines = self.writer.recorded, self.writer.recorded_lines()
        per_episode = rows["episode"].value_counts()
        for record in (EpisodeRecord(*r) for r in self.writer.recorded_episodes().itertuples(index=False)):
            if per_episode.get(record.episode, 0) != record.rolls:
                raise DataError(
                    f"{self.writer.directory}: episodes.csv says initialisation {record.episode} has "
                    f"{counted(record.rolls, 'roll')}, transitions.csv holds "
                    f"{per_episode.get(record.episode, 0)}; "
                    "the session is inconsistent, start a new one"
                )
            self._ended(record)
        first = len(self.episodes)
        if (rows["episode"] > first).any():
            raise DataError(
                f"{self.writer.directory}: transitions.csv has rows past initialisation {first}, which "
                "episodes.csv does not say ended; the session is inconsistent, start a new one"
            )
        unfinished = rows[rows["episode"] == first]
        self.done = len(rows) - len(unfinished)
        if len(unfinished) and self.cfg.backend.kind not in REWINDABLE_BACKENDS:
            seed, l_start = int(unfinished["seed"].iloc[0]), float(unfinished["l"].iloc[0])
            l_end = float(unfinished["l_next"].iloc[-1])
            record = EpisodeRecord(first, seed, len(unfinished), "interrupted", l_start, l_end)
            self.writer.append_episode(record)
            self._ended(record)
            self.done += len(unfinished)
            return first + 1, []
        return first, lines[self.done :]

    def run(self, first: int, replay: list[str]) -> None:
        self._report(first, None)
        self.recorder.expect(replay)
        for episode in range(first, self.cfg.protocol.initialisations):
            run = run_episode(
                self.recorder, self.policy, seed=self.cfg.seed, episode=episode,
                max_steps=self.cfg.protocol.rolls_per_init, on_step=functools.partial(self._count, episode),
            )  # fmt: skip
            raise_on_fault(run, f"every completed roll is in {self.writer.directory}; fix it, then --resume")
            self._ended(self.recorder.ended[-1])


def collect(
    cfg: CollectConfig,
    *,
    data_root: Path | str = "data",
    session: str | None = None,
    resume: bool = False,
    progress: Callable[[CollectProgress], None] | None = None,
    argv: list[str] | None = None,
    backend: Backend | None = None,
    perceiver: Callable[[], Perceiver] = Perceiver,
) -> CollectResult:
    """Run (or, with `resume`, continue) the session `session` (default `<dough>-s<seed>`) under
    `<data_root>/<backend kind>/<dough>/`: the exploration policy in the environment, recorded as
    it goes. `backend` defaults to `make_backend(cfg.backend, ...)` (closed at the end; a given
    backend is left open); `perceiver` makes each initialisation's perceiver.
    A new session refuses an existing folder; a resume refuses a config that differs from the
    recorded one."""
    started = time.perf_counter()
    name = default_session_name(cfg) if given_session(session) is None else session
    directory = session_path(data_root, cfg.backend.kind, cfg.dough.name, name)
    # The refusals come first, then the world, then the files: on the rig, building the world connects
    # to the arm, and a second client takes its controller over from the run driving it; a world that
    # cannot be built (a missing driver, an unreachable rig) leaves nothing written.
    with _claim(directory, resume):
        world = (
            backend
            if backend is not None
            else make_backend(cfg.backend, cfg.dough, cfg.bounds, cfg.workspace)
        )
        try:
            env = make_env(
                world, cfg.dough, cfg.bounds, cfg.workspace, max_steps=cfg.protocol.rolls_per_init,
                restart=cfg.protocol.restart, perceiver=perceiver,
            )  # fmt: skip
            with _open_session(cfg, directory, name, resume, build_manifest(cfg.seed, argv)) as writer:
                # A folder renamed since keeps the name its rows were recorded under: one session per file.
                recorded = writer.recorded["session"]
                row_name = str(recorded.iloc[0]) if len(recorded) else name
                recorder = SessionRecorder(
                    env, writer, session=row_name, dough=cfg.dough.name, backend=cfg.backend.kind,
                    frames=cfg.frames,
                )  # fmt: skip
                collector = _Collector(cfg, recorder, progress)
                stopped_by, ended = None, False
                try:
                    first, replay = collector.pending_rows() if resume else (0, [])
                    collector.run(first, replay)
                except KeyboardInterrupt as exc:  # Ctrl-C, SIGTERM, SIGHUP: the session says which
                    stopped_by = signal_name(signal_of(exc))
                    raise
                # e.g. a rig that failed, a full disk, a dry run's output piped into `head`: the session
                # says so; the package's own errors name the session already, the system's do not
                except (DoughError, OSError) as exc:
                    ended, said = True, "meta.json says why it stopped"
                    try:
                        until_done(functools.partial(_record_end, writer, cfg, None, str(exc)))
                    except OSError as unsaid:  # the same full disk: the error that stopped it goes on
                        said = f"meta.json could not say why it stopped: {unsaid.strerror or unsaid}"
                    if not isinstance(exc, OSError):
                        raise
                    rolls = counted(len(writer.recorded_lines()), "roll")
                    raise with_note(
                        exc, f"session {directory} kept ({rolls}; {said}; --resume continues it)"
                    ) from exc
                finally:
                    if not ended:
                        until_done(functools.partial(_record_end, writer, cfg, stopped_by, None))
        except BaseException:
            if backend is None:
                # an error of its own (a dry run's summary meeting the same closed pipe) must not hide
                # the one that stopped the run
                with suppress(Exception):
                    world.close()
            raise
        if backend is None:
            world.close()
    return CollectResult(
        directory=directory, session=name, transitions=collector.done, added=recorder.added,
        episodes=tuple(collector.episodes), repaired=tuple(writer.repaired),
        elapsed_s=time.perf_counter() - started,
    )  # fmt: skip


def _record_end(writer: SessionWriter, cfg: CollectConfig, stopped_by: str | None, error: str | None) -> None:
    """meta.json says how far the session got and, if a signal or an error stopped it, which."""
    endings = writer.recorded_episodes()["reason"].tolist()
    writer.meta.pop("interrupted", None)
    writer.meta.pop("error", None)
    status = "failed" if error else "incomplete"
    writer.update_meta(
        status="complete" if len(endings) >= cfg.protocol.initialisations else status,
        transitions=len(writer.recorded_lines()),
        episodes=endings,
        **({"interrupted": stopped_by} if stopped_by else {}),
        **({"error": error} if error else {}),
    )


def _claim(directory: Path, resume: bool) -> AbstractContextManager[Any]:
    """Refuse now what `_open_session` would refuse of the folder: an existing one for a new
    session; for a resume, one that another process writes (its lock, held from here to the end:
    re-entrant, so the writer takes it again)."""
    if not resume:
        refuse_existing(directory)
        return nullcontext()
    read_meta(directory)  # not a session folder: say so before a lock file is made in it
    return acquire(directory)


def _open_session(
    cfg: CollectConfig, directory: Path, name: str, resume: bool, manifest: dict[str, Any]
) -> SessionWriter:
    """A writer on a new session folder, or on the existing one after checking its config."""
    if not resume:
        meta = {
            "session": name, "dough": cfg.dough.name, "backend": cfg.backend.kind, "seed": cfg.seed,
            "status": "running", "transitions": 0, "manifest": manifest, "resumes": [],
            "config": cfg.model_dump(mode="json"),
            "end_reasons": {k: ENDINGS[k] for k in COLLECT_ENDINGS},
        }  # fmt: skip
        return SessionWriter.create(directory, meta, resolved_config_dump(cfg))
    writer = SessionWriter.resume(directory)
    recorded = as_read_now(CollectConfig, writer.meta.get("config"))
    changed = first_difference(recorded, cfg.model_dump(mode="json"))
    if changed:
        writer.close()
        raise ConfigError(
            f"{directory}: {changed} differs from the config the session was recorded with; a resume "
            "continues with the recorded config (drop --set/--config), or start a new session"
        )
    writer.update_meta(status="running", resumes=[*writer.meta.get("resumes", []), manifest])
    return writer
