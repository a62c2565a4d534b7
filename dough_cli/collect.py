"""Random exploration (paper Sec. IV-C, V-D): roll fresh balls with random actions and record every
transition, for the dynamics model to learn from.

Per roll: ell ~ U[w, ell_max], delta ~ U[delta_min, h - tip_clearance] (the paper: h), alpha = +-1
with equal odds, all from one generator per initialisation; the hand rolls at the highest point
(`roll_motion`).

A session holds `initialisations * rolls_per_init` transitions. An initialisation ends (`REASONS`)
when it used its `rolls_per_init`, when the total is reached, or early: when the length grew by less
than `restart.min_gain` over the last `restart.window` rolls (the paper's "progress diminishes"),
when the log is longer than `restart.max_length`, when no action is allowed (w > ell_max or
h - tip_clearance < delta_min), when the highest point left the workspace, when perception lost the
dough, or when the backend refused the motion. Further initialisations make up the total.
Initialisation i gets `SeedSequence(seed, spawn_key=(i,))`: its reset seed and action generator do
not depend on how many initialisations came before, so the same seed gives the same session byte for
byte.

Resume: completed rows stay. On the simulator the unfinished initialisation is re-run from its seed
and every recorded row is checked against the re-run (the result equals an uninterrupted session);
on other backends the world cannot be rewound, so it ends as "interrupted" and the next begins.
"""

from __future__ import annotations

import functools
import math
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError

from .backends.base import Backend, make_backend, roll_motion, state_bounds
from .config.base import format_validation_error
from .config.collect import CollectConfig, FramePolicy
from .config.rig import ActionBounds
from .errors import ConfigError, DataError, PerceptionError, SafetyError
from .perception.features import Perceiver, extract_features
from .recording import (
    EpisodeRecord,
    SessionReader,
    SessionWriter,
    TransitionRecord,
    crop_frame,
    find_session,
    session_path,
)
from .runs import build_manifest, resolved_config_dump
from .types import DepthFrame, DoughState, RollAction, Transition

REASONS = {
    "rolls_per_init": "used all protocol.rolls_per_init rolls",
    "total_reached": "the session reached its total",
    "stalled": "l grew by less than restart.min_gain over the last restart.window rolls",
    "too_long": "l exceeded restart.max_length",
    "no_action": "no action allowed: w > ell_max or h - tip_clearance < delta_min",
    "left_workspace": "the highest point left the workspace",
    "lost": "perception found no dough in the frame",
    "unsafe": "the backend refused the motion (nothing moved)",
    "interrupted": "the run was stopped and this backend cannot rewind to resume it",
}

# Backends whose world is a pure function of (reset seed, motions), so a killed initialisation can be
# re-run to exactly where it stopped.
REWINDABLE_BACKENDS = frozenset({"sim"})


@dataclass(frozen=True)
class Perceived:
    """What collect needs from perception: the state, and where the dough is in the image as a pixel
    box (u0, v0, u1, v1), end-exclusive; None keeps frames whole."""

    state: DoughState
    pixel_box: tuple[int, int, int, int] | None


Perceive = Callable[[DepthFrame], Perceived]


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


def episode_seeds(session_seed: int, episode: int) -> tuple[int, np.random.Generator]:
    """(backend reset seed, action generator) of initialisation `episode`."""
    world, policy = np.random.SeedSequence(session_seed, spawn_key=(episode,)).spawn(2)
    return int(world.generate_state(1)[0]), np.random.default_rng(policy)


def sample_action(
    state: DoughState, bounds: ActionBounds, rng: np.random.Generator
) -> tuple[RollAction, int]:
    """The paper's random action: ell ~ U[w, ell_max], delta ~ U[delta_min, h - tip_clearance],
    alpha = +-1."""
    box = state_bounds(state, bounds)
    ell = float(rng.uniform(box.ell_lo, box.ell_hi))
    delta = float(rng.uniform(box.delta_lo, box.delta_hi))
    alpha = 2 * int(rng.integers(2)) - 1
    return RollAction(ell=ell, delta=delta), alpha


def restart_reason(state: DoughState, lengths: list[float], cfg: CollectConfig) -> str | None:
    """Why this initialisation should end before the next roll (a `REASONS` key), or None.
    `lengths`: perceived l after each roll so far, the fresh ball's first (m)."""
    rule, ws = cfg.protocol.restart, cfg.workspace
    if not state_bounds(state, cfg.bounds).feasible:
        return "no_action"
    if not ws.contains(state.x_h, state.y_h):
        return "left_workspace"
    if rule.max_length is not None and state.l > rule.max_length:
        return "too_long"
    if len(lengths) > rule.window and lengths[-1] - lengths[-1 - rule.window] < rule.min_gain:
        return "stalled"
    return None


def perceive_frame(frame: DepthFrame, perceiver: Perceiver | None = None) -> Perceived:
    """Perception's state, and the pixel box of the dough pixels it found (for cropping frames).
    `perceiver` carries the table plane over from the initialisation's earlier frames."""
    features = extract_features(frame) if perceiver is None else perceiver.features(frame)
    rows, cols = features.pixels[:, 0], features.pixels[:, 1]
    box = (int(cols.min()), int(rows.min()), int(cols.max()) + 1, int(rows.max()) + 1)
    return Perceived(features.state, box)


def frame_to_keep(frame: DepthFrame, policy: FramePolicy, perceived: Perceived | None = None) -> DepthFrame:
    """The frame as the policy stores it: whole, or cut to the dough's pixels plus `margin_px` on
    every side (enough table for perception to fit its plane again). Pass `perceived` when the
    frame was already perceived; otherwise it is perceived here (no dough found: kept whole)."""
    if not policy.crop:
        return frame
    if perceived is None:
        try:
            perceived = perceive_frame(frame)
        except PerceptionError:
            return frame
    if perceived.pixel_box is None:
        return frame
    u0, v0, u1, v1 = perceived.pixel_box
    m = policy.margin_px
    return crop_frame(frame, u0 - m, v0 - m, u1 + m, v1 + m)


def _first_difference(a: Any, b: Any, where: str = "") -> str | None:
    """Dotted path of the first field where two JSON-like values differ, or None."""
    if isinstance(a, dict) and isinstance(b, dict):
        for key in list(a) + [k for k in b if k not in a]:
            found = _first_difference(a.get(key), b.get(key), f"{where}.{key}" if where else key)
            if found:
                return found
        return None
    return None if a == b else (where or "(top level)")


def load_session_config(directory: Path | str) -> CollectConfig:
    """The resolved config a session was recorded with (from its meta.json)."""
    reader = SessionReader(directory)
    source = f"{reader.directory}/meta.json config"
    try:
        return CollectConfig.model_validate(reader.meta.get("config"))
    except ValidationError as exc:  # recorded by another version of the package
        raise DataError(f"{format_validation_error(source, exc)}; start a new session") from None


def resume_target(data_root: Path | str, ref: str) -> tuple[CollectConfig, Path, str]:
    """(config, data root, session name) to resume the session `ref` (a folder or a name)."""
    directory = find_session(data_root, ref).resolve()
    cfg = load_session_config(directory)
    expected = Path(cfg.backend.kind) / cfg.dough.name / directory.name
    if directory.parts[-3:] != expected.parts:
        raise DataError(
            f"{directory}: a {cfg.backend.kind} session of dough {cfg.dough.name} must sit at "
            f"<data>/{expected}; move it back to resume it"
        )
    return cfg, directory.parents[2], directory.name


class _Collector:
    def __init__(
        self,
        cfg: CollectConfig,
        writer: SessionWriter,
        backend: Backend,
        perceive: Perceive | None,
        progress: Callable[[CollectProgress], None] | None,
        session: str,
    ):
        self.cfg, self.writer, self.backend, self.perceive = cfg, writer, backend, perceive
        self.progress, self.session = progress, session
        self.total = cfg.protocol.total
        self.done = 0
        self.added = 0
        self.episodes: list[EpisodeRecord] = []

    def _report(self, episode: int, state: DoughState | None) -> None:
        if self.progress is not None:
            self.progress(CollectProgress(self.done, self.total, episode, state))

    def _keep_frame(self, episode: int, index: int, frame: DepthFrame, perceived: Perceived) -> None:
        policy = self.cfg.frames
        if policy.every and index % policy.every == 0:
            self.writer.save_frame(episode, index, frame_to_keep(frame, policy, perceived))

    def _end(self, record: EpisodeRecord) -> None:
        self.writer.append_episode(record)
        self.episodes.append(record)

    def pending_rows(self) -> tuple[int, list[str]]:
        """On resume: (first initialisation to run, recorded rows of it that a re-run must match)."""
        rows, lines = self.writer.recorded, self.writer.recorded_lines()
        self.episodes = [EpisodeRecord(*r) for r in self.writer.recorded_episodes().itertuples(index=False)]
        per_episode = rows["episode"].value_counts()
        first = len(self.episodes)
        for record in self.episodes:
            if per_episode.get(record.episode, 0) != record.rolls:
                raise DataError(
                    f"{self.writer.directory}: episodes.csv says initialisation {record.episode} has "
                    f"{record.rolls} rolls, transitions.csv holds {per_episode.get(record.episode, 0)}; "
                    "the session is inconsistent, start a new one"
                )
        if (rows["episode"] > first).any():
            raise DataError(f"{self.writer.directory}: transitions.csv has rows past initialisation {first}")
        unfinished = rows[rows["episode"] == first]
        self.done = len(rows) - len(unfinished)
        if len(unfinished) and self.cfg.backend.kind not in REWINDABLE_BACKENDS:
            seed, l_start, l_end = (
                int(unfinished["seed"].iloc[0]),
                unfinished["l"].iloc[0],
                unfinished["l_next"].iloc[-1],
            )
            self._end(
                EpisodeRecord(first, seed, len(unfinished), "interrupted", float(l_start), float(l_end))
            )
            self.done += len(unfinished)
            return first + 1, []
        return first, lines[self.done :]

    def run_episode(self, episode: int, replay: list[str]) -> EpisodeRecord:
        cfg = self.cfg
        seed, rng = episode_seeds(cfg.seed, episode)
        frame = self.backend.reset(seed)
        # One Perceiver per initialisation: a resumed session re-perceives each one from its start.
        perceive = self.perceive or functools.partial(perceive_frame, perceiver=Perceiver())
        try:
            seen = perceive(frame)
        except PerceptionError:
            return EpisodeRecord(episode, seed, 0, "lost", math.nan, math.nan)
        self._keep_frame(episode, 0, frame, seen)
        state = seen.state
        lengths, step = [state.l], 0
        while True:
            if self.done >= self.total:
                reason = "total_reached"
            elif step >= cfg.protocol.rolls_per_init:
                reason = "rolls_per_init"
            else:
                reason = restart_reason(state, lengths, cfg)
            if reason:
                break
            action, alpha = sample_action(state, cfg.bounds, rng)
            motion = roll_motion(state, action, alpha, cfg.bounds, cfg.workspace)
            try:
                after = self.backend.execute(motion)
            except SafetyError:
                reason = "unsafe"
                break
            try:
                seen = perceive(after)
            except PerceptionError:
                reason = "lost"
                break
            record = TransitionRecord(
                session=self.session, episode=episode, step=step, dough=cfg.dough.name,
                backend=cfg.backend.kind, seed=seed,
                transition=Transition(state, action, alpha, seen.state, frame.timestamp, after.timestamp),
            )  # fmt: skip
            self._keep_frame(episode, step + 1, after, seen)
            if step < len(replay):
                if record.to_line() != replay[step]:
                    raise DataError(
                        f"{self.writer.directory}: re-running initialisation {episode} for the resume gave "
                        f"a different row {step} than the one recorded (the code or the simulator changed "
                        "since); start a new session"
                    )
            else:
                self.writer.append(record)
                self.added += 1
            self.done += 1
            frame, state = after, seen.state
            lengths.append(state.l)
            step += 1
            self._report(episode, state)
        return EpisodeRecord(episode, seed, step, reason, lengths[0], lengths[-1])

    def run(self, first: int, replay: list[str]) -> None:
        self._report(first, None)
        episode = first
        limit = self.cfg.protocol.initialisation_limit
        while self.done < self.total:
            if episode >= limit:
                endings = Counter(r.reason for r in self.episodes)
                raise ConfigError(
                    f"protocol.max_initialisations: {limit} initialisations gave {self.done} of {self.total} "
                    f"transitions (ended: {dict(endings)}); relax protocol.restart or raise "
                    "protocol.max_initialisations in a new session"
                )
            self._end(self.run_episode(episode, replay if episode == first else []))
            episode += 1


def collect(
    cfg: CollectConfig,
    *,
    data_root: Path | str = "data",
    session: str | None = None,
    resume: bool = False,
    progress: Callable[[CollectProgress], None] | None = None,
    argv: list[str] | None = None,
    backend: Backend | None = None,
    perceive: Perceive | None = None,
) -> CollectResult:
    """Run (or, with `resume`, continue) the session `session` (default `<dough>-s<seed>`) under
    `<data_root>/<backend kind>/<dough>/`. `backend` defaults to `make_backend(cfg.backend, ...)`
    (closed at the end; a given backend is left open); `perceive` to `perceive_frame` with one
    `Perceiver` per initialisation.
    A new session refuses an existing folder; a resume refuses a config that differs from the
    recorded one."""
    started = time.perf_counter()
    name = session or default_session_name(cfg)
    directory = session_path(data_root, cfg.backend.kind, cfg.dough.name, name)
    # The world first: if it cannot be built (a missing driver, an unreachable rig) nothing is written.
    world = (
        backend if backend is not None else make_backend(cfg.backend, cfg.dough, cfg.bounds, cfg.workspace)
    )
    try:
        with _open_session(cfg, directory, name, resume, build_manifest(cfg.seed, argv)) as writer:
            collector = _Collector(cfg, writer, world, perceive, progress, name)
            try:
                first, replay = collector.pending_rows() if resume else (0, [])
                collector.run(first, replay)
            finally:
                on_disk = len(writer.recorded_lines())
                writer.update_meta(
                    status="complete" if on_disk >= cfg.protocol.total else "incomplete",
                    transitions=on_disk,
                    episodes=writer.recorded_episodes()["reason"].tolist(),
                )
    finally:
        if backend is None:
            world.close()
    return CollectResult(
        directory=directory, session=name, transitions=collector.done, added=collector.added,
        episodes=tuple(collector.episodes), repaired=tuple(writer.repaired),
        elapsed_s=time.perf_counter() - started,
    )  # fmt: skip


def _open_session(
    cfg: CollectConfig, directory: Path, name: str, resume: bool, manifest: dict[str, Any]
) -> SessionWriter:
    """A writer on a new session folder, or on the existing one after checking its config."""
    if not resume:
        meta = {
            "session": name, "dough": cfg.dough.name, "backend": cfg.backend.kind, "seed": cfg.seed,
            "status": "running", "transitions": 0, "manifest": manifest, "resumes": [],
            "config": cfg.model_dump(mode="json"), "end_reasons": REASONS,
        }  # fmt: skip
        return SessionWriter.create(directory, meta, resolved_config_dump(cfg))
    writer = SessionWriter.resume(directory)
    changed = _first_difference(writer.meta.get("config"), cfg.model_dump(mode="json"))
    if changed:
        writer.close()
        raise ConfigError(
            f"{directory}: {changed} differs from the config the session was recorded with; a resume "
            "continues with the recorded config (drop --set/--config), or start a new session"
        )
    writer.update_meta(status="running", resumes=[*writer.meta.get("resumes", []), manifest])
    return writer
