"""Recording as a wrapper around the environment, as Gymnasium's own `RecordEpisodeStatistics`
wraps one: every roll becomes a transitions.csv row the moment it is executed (flushed and
fsynced), every ended episode an episodes.csv row, and the frames the policy keeps go to frames/.
Whatever acts in the env, our policies or any Gymnasium agent, is recorded the same way.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Mapping
from dataclasses import replace
from typing import Any

import gymnasium as gym

from ..config.collect import FramePolicy
from ..errors import ConfigError, DataError, PerceptionError
from ..perception.features import Features
from ..recording import EpisodeRecord, SessionWriter, TransitionRecord, crop_frame
from ..types import DepthFrame, DoughState
from ..units import short_repr


def frame_to_keep(frame: DepthFrame, policy: FramePolicy, features: Features | None) -> DepthFrame:
    """The frame as the policy stores it: whole, or cut to the pixels where perception found the
    dough (`features`, perceived from this frame) plus `margin_px` on every side. It carries the
    table plane perception read it with (`DepthFrame.table`): a plane fitted again on a crop, or
    carried over from frames that are not kept, would read another state. Without features (no
    dough found) it is kept whole, as it came."""
    if features is None:
        return frame
    if features.plane is not None:  # None: a perceiver that reads no table (the sim's true state)
        frame = replace(frame, table=features.plane.as_record())
    if not policy.crop:
        return frame
    rows, cols = features.pixels[:, 0], features.pixels[:, 1]
    m = policy.margin_px
    return crop_frame(
        frame, int(cols.min()) - m, int(rows.min()) - m, int(cols.max()) + 1 + m, int(rows.max()) + 1 + m
    )


class SessionRecorder(gym.Wrapper):
    """Writes the episodes of the wrapped `DoughRollEnv` into an open session (`SessionWriter`).

    Episode k of the session is the one reset with options {"episode": k} (else they are counted
    on from the episodes the session holds); the session holds each once, in order, so any other k is
    a ConfigError, and an episode the agent resets before it ended is recorded as ended by `reset`.
    frames: which frames to keep (`every`, `crop`, `margin_px`); with
    `ends`, the first and last frame of each episode are kept too (what `dough roll` stores); the
    last of an episode lost from view is the frame after its last roll, in which perception found no
    dough, kept under the index that roll's next state would have had.
    `expect(lines)` makes the next episode check its rows against lines already on disk instead of
    writing them (a collect resume re-running an interrupted initialisation)."""

    def __init__(self, env: gym.Env, writer: SessionWriter, *, session: str, dough: str, backend: str,
                 frames: FramePolicy | None = None, ends: bool = False) -> None:  # fmt: skip
        super().__init__(env)
        self.writer, self.session, self.dough, self.backend_kind = writer, session, dough, backend
        self.frames, self.ends = frames or FramePolicy(), ends
        self.added = 0  # rows written (not checked) by this recorder
        self.ended: list[EpisodeRecord] = []  # the episodes.csv rows it wrote
        self._next: int | None = None  # the session's next episode (`_next_episode`)
        self._expected: list[str] = []
        self._episode: int | None = None
        self._step = 0
        self._l_start = math.nan

    def expect(self, lines: list[str]) -> None:
        self._expected = list(lines)

    def reset(self, *, seed=None, options=None):
        self._check_next(options)
        given_up = self._ongoing()
        # The env checks the options first: one it refuses leaves the episode in progress, and the
        # recorder's count of it, as they were.
        try:
            obs, info = self.env.reset(seed=seed, options=options)
        except PerceptionError:
            self._start(options, given_up)
            seed = self.env.unwrapped.world_seed
            self._append_episode(EpisodeRecord(self._episode, seed, 0, "lost_from_view", math.nan, math.nan))
            raise
        self._start(options, given_up)
        self._l_start = info["state"].l
        if self.ends or self._keeps(0):
            self._save(0)
        if info["end_reason"] is not None:
            self._end(info)
        return obs, info

    def step(self, action):
        if self._episode is None:
            return self.env.step(action)  # the env raises: not reset, or the episode has ended
        obs, reward, terminated, truncated, info = self.env.step(action)
        transition = info["transition"]
        if transition is not None:
            record = TransitionRecord(
                session=self.session, episode=self._episode, step=self._step, dough=self.dough,
                backend=self.backend_kind, seed=info["world_seed"], transition=transition,
            )  # fmt: skip
            self._step += 1
            if self._keeps(self._step):
                self._save(self._step)
            self._write(record)
        if terminated or truncated:
            # A wrapper's truncation (gym.make's max_episode_steps: TimeLimit) is a step cap the env
            # itself never saw, so it names no reason of its own.
            self._end(info if info["end_reason"] or not truncated else {**info, "end_reason": "step_cap"})
        return obs, reward, terminated, truncated, info

    # ------------------------------------------------------------------ internals
    def _next_episode(self) -> int:
        if self._next is None:  # a resumed session goes on after the episodes it holds
            self._next = len(self.writer.recorded_episodes())
        return self._next

    def _check_next(self, options) -> None:
        """ConfigError, before anything is reset, for an "episode" option other than the next: the
        session's files hold each episode once, in order, and a reader refuses any other."""
        asked, n = options.get("episode") if isinstance(options, Mapping) else None, self._next_episode()
        if isinstance(asked, numbers.Real) and not isinstance(asked, bool) and asked != n:
            raise ConfigError(
                f"reset option episode {short_repr(asked)}: the session holds each episode once, in "
                f"order, so the next is episode {n}; give {n} or leave episode out"
            )

    def _ongoing(self) -> EpisodeRecord | None:
        """The episodes.csv row of the episode in progress, were the agent to give it up now."""
        if self._episode is None:
            return None
        base = self.env.unwrapped
        return EpisodeRecord(self._episode, base.world_seed, self._step, "reset", self._l_start, base.state.l)

    def _start(self, options, given_up: EpisodeRecord | None) -> None:
        """Record the episode the reset gave up (`_ongoing`), if any, then count the episode the env
        has just reset to: its "episode" option, else the next one."""
        if given_up is not None:
            self._append_episode(given_up)
        episode = (options or {}).get("episode")
        self._episode = self._next_episode() if episode is None else int(episode)
        self._next = self._episode + 1
        self._step = 0

    def _keeps(self, index: int) -> bool:
        every = self.frames.every
        return bool(every) and index % every == 0

    def _save(self, index: int, lost: bool = False) -> None:
        """Store the env's last frame, whole where it is `lost` (it holds no dough to crop to)."""
        base = self.env.unwrapped
        frame = frame_to_keep(base.frame, self.frames, None if lost else base.features)
        self.writer.save_frame(self._episode, index, frame)

    def _write(self, record: TransitionRecord) -> None:
        if not self._expected:
            self.writer.append(record)
            self.added += 1
            return
        if record.to_line() != self._expected.pop(0):
            raise DataError(
                f"{self.writer.directory}: re-running initialisation {record.episode} for the resume gave "
                f"a different row {record.step} than the one recorded (the code or the simulator changed "
                "since, or this is another machine, whose CPU kernels give other last bits: "
                "docs/reproducibility.md); resume it on the machine that recorded it, or start a new session"
            )

    def _end(self, info) -> None:
        reason = info["end_reason"]
        if self.ends and reason == "lost_from_view":
            # The frame perception could not read came after roll `_step` and holds no state: it is
            # kept under the next index, never over the frame that state `_step` was read from.
            self._save(self._step + 1, lost=True)
        elif self.ends and self._step > 0:
            self._save(self._step)
        seed, l_end = info["world_seed"], info["state"].l
        self._append_episode(EpisodeRecord(self._episode, seed, self._step, reason, self._l_start, l_end))

    def _append_episode(self, record: EpisodeRecord) -> None:
        self.writer.append_episode(record)
        self.ended.append(record)
        self._episode = None


class TruthRecorder(gym.Wrapper):
    """Hands `write(step, perceived, true)` every state the episode records (the fresh ball's and
    the state after each executed roll, step 0, 1, ...) with the simulator's true state beside it,
    and `rig(step, reading)` what the rig reported of each roll it began (step 0, 1, ... as
    transitions.csv counts them; a roll a fault cut short, which transitions.csv has no row of,
    under the step it would have had). The wrapped env must put them in its info
    (`DoughRollEnv(true_state=True)`); where the backend reveals neither (a replay) nothing is
    handed on."""

    def __init__(
        self, env: gym.Env, write: Callable[[int, DoughState, DoughState], None],
        rig: Callable[[int, Any], None] = lambda step, reading: None,
    ) -> None:  # fmt: skip
        super().__init__(env)
        self.write, self.rig, self._step = write, rig, 0

    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        self._step = 0
        self._hand_on(info)
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        reading = info.get("rig_reading")
        if reading is not None:
            self.rig(self._step, reading)
        if info["transition"] is not None:  # a state of the episode's record: its truth beside it
            self._step += 1
            self._hand_on(info)
        return obs, reward, terminated, truncated, info

    def _hand_on(self, info) -> None:
        true = info.get("sim_true_state")
        if true is not None:
            self.write(self._step, info["state"], true)
