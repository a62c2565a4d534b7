"""The collect protocol: sessions of the planned size, the restart rule, determinism, crash and resume.

Mechanics run on a small scripted world (`ToyWorld`) whose perception is exact (its perceiver reads
back the state a frame was rendered from); one test runs the real simulator and perception end to
end."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from conftest import CONFIGS, cli, one_line_error, tiny_collect_config

from dough_cli.backends.base import check_action
from dough_cli.collect import COLLECT_ENDINGS, collect, exploration_policy, load_session_config, resume_target
from dough_cli.config.backend import BackendConfig, HardwareBackendConfig
from dough_cli.config.collect import CollectConfig, ProgressRule, load_collect_config
from dough_cli.config.project import load_named
from dough_cli.env import ENDINGS, frame_to_keep
from dough_cli.env.roll_env import EpisodeRules
from dough_cli.errors import ConfigError, DataError, PerceptionError
from dough_cli.perception.features import Features
from dough_cli.recording import SessionReader, read_transitions
from dough_cli.types import CameraIntrinsics, DepthFrame, DoughState, RollMotion

CAMERA_Z = 0.5
INTRINSICS = CameraIntrinsics(160, 120, 150.0, 150.0, 79.5, 59.5)
# A camera straight above the workspace centre: image x = world x, image y = world -y.
POSE = np.array([[1, 0, 0, 0.45], [0, -1, 0, 0.0], [0, 0, -1, CAMERA_Z], [0, 0, 0, 1]], dtype=float)


def exact(state: DoughState, pixels: np.ndarray) -> Features:
    """What perception would report if it read `state` exactly off the `pixels` (N, 2) of the dough."""
    nothing = np.empty((0, 3))
    return Features(state, None, nothing, np.empty(0), pixels, None, None, 0.0, None)


def episode_world_seed(session_seed: int, episode: int) -> int:
    """The backend reset seed of initialisation `episode` (the environment's seeding)."""
    world, _ = np.random.SeedSequence(session_seed, spawn_key=(episode,)).spawn(2)
    return int(world.generate_state(1)[0])


class ToyWorld:
    """A log along world y that lengthens by less and less as it nears `l_stop` (keeping l * w * h).
    Frames are rendered top-down; `perceive` reads back the state the frame was rendered from."""

    name = "toy"

    def __init__(self, l_stop: float = 0.12, fail_at_roll: int | None = None, lost_at_reset: bool = False):
        self.l_stop, self.fail_at_roll, self.lost_at_reset = l_stop, fail_at_roll, lost_at_reset
        self.rolls = 0
        self.closed = False
        self._truth: dict[int, tuple[DepthFrame, Features | None]] = {}

    def _frame(self) -> DepthFrame:
        s = self.state
        v, u = np.indices((INTRINSICS.height, INTRINSICS.width))
        x = 0.45 + (u - INTRINSICS.cx) / INTRINSICS.fx * CAMERA_Z
        y = -(v - INTRINSICS.cy) / INTRINSICS.fy * CAMERA_Z
        on = (np.abs(x - s.x_h) <= s.w / 2) & (np.abs(y - s.y_h) <= s.l / 2)
        depth_m = np.where(on, CAMERA_Z - s.h, CAMERA_Z) + self.rng.normal(0, 2e-4, on.shape)
        frame = DepthFrame(
            np.round(depth_m / 1.25e-4).astype(np.uint16), 1.25e-4, INTRINSICS, POSE, self.clock
        )
        rows, cols = np.flatnonzero(on.any(axis=1)), np.flatnonzero(on.any(axis=0))
        seen = exact(s, np.array([[rows[0], cols[0]], [rows[-1], cols[-1]]]))
        self._truth[id(frame)] = (frame, None if self.lost_at_reset and self.clock == 0 else seen)
        return frame

    def reset(self, seed: int) -> DepthFrame:
        self.rng = np.random.default_rng(seed)
        self.state = DoughState(
            0.041, 0.041, 0.035, 0.45 + self.rng.normal(0, 0.005), self.rng.normal(0, 0.005)
        )
        self.clock = 0.0
        return self._frame()

    def observe(self) -> DepthFrame:
        return self._frame()

    def execute(self, motion: RollMotion) -> DepthFrame:
        if self.fail_at_roll is not None and self.rolls == self.fail_at_roll:
            raise KeyboardInterrupt  # the operator pulls the plug mid-session
        self.rolls += 1
        s, a = self.state, motion.action
        gain = 0.5 * a.delta * (a.ell / 0.08) * max(0.0, 1 - s.l / self.l_stop) * self.rng.uniform(0.8, 1.2)
        l = s.l + gain
        side = math.sqrt(s.l * s.w * s.h / l)
        self.state = DoughState(l, min(side, l), side, s.x_h + self.rng.normal(0, 1e-3), s.y_h)
        self.clock += 2 * a.ell / 0.03
        return self._frame()

    def close(self) -> None:
        self.closed = True

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def features(self, frame: DepthFrame) -> Features:
        seen = self._truth[id(frame)][1]
        if seen is None:
            raise PerceptionError("no dough in the frame")
        return seen

    def perceiver(self) -> ToyWorld:
        return self  # exact perception has no state to carry from frame to frame


def run(cfg: CollectConfig, root, world: ToyWorld | None = None, **kwargs):
    world = world or ToyWorld()
    return collect(cfg, data_root=root, backend=world, perceiver=world.perceiver, **kwargs), world


def test_a_session_holds_initialisations_times_rolls(tmp_path, tiny_config):
    result, world = run(tiny_config, tmp_path)
    assert result.transitions == result.added == 10 and not world.closed  # a given backend stays open
    df = read_transitions(result.directory / "transitions.csv")
    assert len(df) == 10 and set(df["episode"]) == {0, 1} and df["step"].tolist() == [0, 1, 2, 3, 4] * 2
    assert result.directory == tmp_path / "sim" / "A" / "A-s0"
    episodes = SessionReader(result.directory).episodes()
    assert episodes["reason"].tolist() == ["step_cap", "step_cap"]  # its rolls_per_init, the total
    meta = SessionReader(result.directory).meta
    assert meta["status"] == "complete" and meta["transitions"] == 10 and meta["seed"] == 0
    assert meta["manifest"]["version"] and "git_commit" in meta["manifest"]
    assert load_session_config(result.directory) == tiny_config
    rerun = load_collect_config(result.directory / "config.yaml")  # the stored config.yaml runs as is
    assert rerun == tiny_config


def test_every_action_lies_in_the_bounds_of_its_state(tmp_path):
    cfg = tiny_collect_config("A", "protocol.rolls_per_init=20")
    result, _ = run(cfg, tmp_path)
    df = read_transitions(result.directory / "transitions.csv")
    assert (df["ell"] >= df["w"]).all() and (df["ell"] <= cfg.bounds.ell_max).all()
    assert (df["delta"] >= cfg.bounds.delta_min).all() and (df["delta"] <= df["h"]).all()
    assert set(df["alpha"]) == {-1, 1}
    # rows chain: each state is the previous next-state, and times run on the backend's clock
    first = df[df["episode"] == 0]
    assert np.array_equal(first["l"].to_numpy()[1:], first["l_next"].to_numpy()[:-1])
    assert np.array_equal(first["t_start"].to_numpy()[1:], first["t_end"].to_numpy()[:-1])
    assert first["t_start"].iloc[0] == 0.0


def test_same_seed_same_bytes_other_seed_other_bytes(tmp_path, tiny_config):
    a, _ = run(tiny_config, tmp_path / "a")
    b, _ = run(tiny_config, tmp_path / "b")
    c, _ = run(tiny_config.model_copy(update={"seed": 1}), tmp_path / "c")
    csv = "transitions.csv"
    assert (a.directory / csv).read_bytes() == (b.directory / csv).read_bytes()
    assert c.session == "A-s1"
    assert (c.directory / csv).read_bytes().split(b"\n")[1] != (a.directory / csv).read_bytes().split(b"\n")[
        1
    ]


def test_a_ball_that_ends_early_is_not_made_up_for(tmp_path):
    """The paper's protocol: exactly `initialisations` balls; one that stalls (with the progress rule
    asked for) ends there, and the session holds what the balls gave."""
    cfg = tiny_collect_config(
        "A", "protocol.initialisations=3", "protocol.rolls_per_init=40",
        "protocol.restart.progress={window: 3, min_share: 0.5}",
    )  # fmt: skip
    result, _ = run(cfg, tmp_path, ToyWorld(l_stop=0.07))
    episodes = SessionReader(result.directory).episodes()
    assert len(episodes) == 3 and set(episodes["reason"]) == {"stalled"}
    assert result.transitions == episodes["rolls"].sum() < 3 * 40
    assert SessionReader(result.directory).meta["status"] == "complete"
    # an initialisation's seed does not depend on how many came before it
    assert episodes["seed"].tolist() == [episode_world_seed(0, i) for i in range(3)]


def test_without_the_progress_rule_every_ball_rolls_to_its_cap(tmp_path):
    cfg = tiny_collect_config("A", "protocol.initialisations=2", "protocol.rolls_per_init=30")
    result, _ = run(cfg, tmp_path, ToyWorld(l_stop=0.07))
    episodes = SessionReader(result.directory).episodes()
    assert episodes["reason"].tolist() == ["step_cap", "step_cap"] and result.transitions == 60
    # what the session says step_cap means: a collect has no cap but rolls_per_init
    said = SessionReader(result.directory).meta["end_reasons"]["step_cap"]
    assert said.endswith("collect: protocol.rolls_per_init)"), said


def test_a_too_long_log_ends_its_initialisation(tmp_path):
    cfg = tiny_collect_config(
        "A", "protocol.initialisations=3", "protocol.rolls_per_init=8", "protocol.restart.max_length=0.06"
    )
    result, _ = run(cfg, tmp_path, ToyWorld(l_stop=0.5))
    episodes = SessionReader(result.directory).episodes()
    assert episodes["reason"].tolist() == ["too_long"] * 3
    assert (episodes["l_end"] > 0.06).all()


@pytest.mark.parametrize("limit", [0.01, "ball"])
def test_a_length_limit_no_longer_than_the_ball_is_refused_before_anything_is_written(tmp_path, limit):
    limit = tiny_collect_config("A").dough.ball_diameter_m if limit == "ball" else limit
    override = f"protocol.restart.max_length={limit!r}"
    err = one_line_error(cli("collect", "--dough", "A", "--set", override, "--data", str(tmp_path)), 2)
    assert f"after --set: protocol.restart.max_length: {limit * 1e3:.4g} mm" in err
    assert "not longer than a fresh ball of dough A (40.9 mm across)" in err and "null for no limit" in err
    assert not tmp_path.exists() or not any(tmp_path.iterdir())
    assert tiny_collect_config("A", "protocol.restart.max_length=null").protocol.restart.max_length is None


def test_balls_lost_from_view_end_the_session_with_what_it_has(tmp_path):
    cfg = tiny_collect_config("A", "protocol.initialisations=3")
    result, _ = run(cfg, tmp_path, ToyWorld(lost_at_reset=True))
    episodes = SessionReader(result.directory).episodes()
    assert episodes["reason"].tolist() == ["lost_from_view"] * 3 and result.transitions == 0


def test_restart_reasons(tiny_config):
    progress = ProgressRule(window=3, min_share=0.5)
    rule = tiny_config.protocol.restart.model_copy(update={"progress": progress})
    rules = EpisodeRules(tiny_config.bounds, tiny_config.workspace, max_steps=50, restart=rule)

    def ending(state, lengths, steps=1):
        return rules.ending(state, steps, lengths)[0]

    ball = DoughState(0.041, 0.041, 0.035, 0.45, 0.0)
    assert ending(ball, [0.041]) is None
    assert ending(ball, [0.041], steps=50) == "step_cap"
    assert ending(DoughState(0.2, 0.09, 0.01, 0.45, 0.0), [0.2]) == "no_action"
    assert ending(DoughState(0.2, 0.03, 0.004, 0.45, 0.0), [0.2]) == "no_action"
    assert ending(DoughState(0.1, 0.03, 0.02, 0.7, 0.0), [0.1]) == "left_workspace"
    assert ending(DoughState(0.31, 0.02, 0.015, 0.45, 0.0), [0.31]) == "too_long"
    state = DoughState(0.07, 0.03, 0.02, 0.45, 0.0)
    early = [0.04, 0.05, 0.06, 0.07]  # 30 mm over the first 3 rolls
    assert ending(state, early) is None  # not 2 windows yet
    assert ending(state, early + [0.075, 0.08, 0.0849]) == "stalled"  # 14.9 mm < half of 30
    assert ending(state, early + [0.075, 0.08, 0.0851]) is None  # 15.1 mm
    slow = [0.041, 0.042, 0.043, 0.044, 0.0445, 0.045, 0.0456]  # a stiff ball: 3 mm, then 1.6 mm
    assert ending(state, slow) is None  # relative to its own start, it still progresses
    assert rules.ending(state, 1, early + [0.075, 0.08, 0.0849])[1] == (
        "l grew 14.9 mm in the last 3 rolls, 30.0 mm in the first"
    )
    default = EpisodeRules(tiny_config.bounds, tiny_config.workspace, restart=tiny_config.protocol.restart)
    assert default.ending(state, 1, early + [0.07] * 10)[0] is None  # no progress rule by default
    assert set(COLLECT_ENDINGS) <= set(ENDINGS)


def test_sampled_actions_are_uniform_over_the_state_box(tiny_config):
    policy = exploration_policy(tiny_config)
    policy.reset(None, np.random.default_rng(3))
    state = DoughState(0.06, 0.03, 0.025, 0.45, 0.0)
    draws = [policy.act(state) for _ in range(4000)]
    for action in draws:
        check_action(action, state, tiny_config.bounds)
    ell = np.array([a.ell for a in draws])
    delta = np.array([a.delta for a in draws])
    assert abs(ell.mean() - (0.03 + 0.08) / 2) < 1e-3 and ell.min() < 0.031 and ell.max() > 0.079
    top = 0.025 - tiny_config.bounds.tip_clearance
    assert abs(delta.mean() - (0.005 + top) / 2) < 5e-4 and delta.min() < 0.0052 and delta.max() > top - 2e-4


def test_an_existing_session_is_never_overwritten(tmp_path, tiny_config):
    run(tiny_config, tmp_path)
    with pytest.raises(DataError, match=r"--resume \S*/sim/A/A-s0`"):
        run(tiny_config, tmp_path)


def kill_and_cut(cfg, root, at_roll: int) -> None:
    """Run until roll `at_roll` is being executed, then leave a half-written row behind."""
    with pytest.raises(KeyboardInterrupt):
        run(cfg, root, ToyWorld(fail_at_roll=at_roll))
    csv = root / "sim" / "A" / "A-s0" / "transitions.csv"
    with open(csv, "a") as f:
        f.write("A-s0,0,7,A,sim,3")


@pytest.mark.parametrize("at_roll", [3, 5, 9])
def test_a_killed_sim_session_resumes_to_the_uninterrupted_bytes(tmp_path, tiny_config, at_roll):
    whole, _ = run(tiny_config, tmp_path / "whole")
    kill_and_cut(tiny_config, tmp_path / "killed", at_roll)
    directory = tmp_path / "killed" / "sim" / "A" / "A-s0"
    assert SessionReader(directory).meta["status"] == "incomplete"
    assert len(read_transitions(directory / "transitions.csv", allow_partial=True)) == at_roll
    cfg, root, name = resume_target(tmp_path / "killed", "A-s0")
    resumed, _ = run(cfg, root, session=name, resume=True)
    assert resumed.repaired == ("transitions.csv",) and resumed.added == 10 - at_roll
    for name in ("transitions.csv", "episodes.csv"):
        assert (directory / name).read_bytes() == (whole.directory / name).read_bytes()
    meta = SessionReader(directory).meta
    assert meta["status"] == "complete" and len(meta["resumes"]) == 1
    again, _ = run(cfg, root, session="A-s0", resume=True)  # resuming a complete session adds nothing
    assert again.added == 0 and again.transitions == 10


def test_a_renamed_session_folder_resumes_with_the_rows_own_session_name(tmp_path, tiny_config):
    whole, _ = run(tiny_config, tmp_path / "whole")
    kill_and_cut(tiny_config, tmp_path / "killed", at_roll=3)
    renamed = tmp_path / "killed" / "sim" / "A" / "kept"
    (tmp_path / "killed" / "sim" / "A" / "A-s0").rename(renamed)
    cfg, root, name = resume_target(tmp_path / "killed", "kept")
    resumed, _ = run(cfg, root, session=name, resume=True)
    assert resumed.directory == renamed and resumed.added == 7
    assert (renamed / "transitions.csv").read_bytes() == (whole.directory / "transitions.csv").read_bytes()


def test_a_resume_of_rows_whose_episodes_row_is_gone_says_what_to_do(tmp_path, tiny_config):
    result, _ = run(tiny_config, tmp_path)
    episodes = result.directory / "episodes.csv"
    episodes.write_text(episodes.read_text().split("\n", 1)[0] + "\n")  # the rows of both balls lost
    with pytest.raises(DataError, match=r"rows past initialisation 0, .*; the session is inconsistent"):
        run(tiny_config, tmp_path, resume=True)


def test_a_collect_refused_for_its_session_builds_no_world(tmp_path, tiny_config, monkeypatch):
    """On the rig, building the world connects to the arm and its controller, which a second client
    takes over from the run driving it: an existing session, or one another process writes, is
    refused before the world is built."""
    world, built = ToyWorld(), []
    monkeypatch.setattr("dough_cli.collect.make_backend", lambda *args: built.append(args) or world)
    first = collect(tiny_config, data_root=tmp_path, perceiver=world.perceiver)
    assert len(built) == 1
    with pytest.raises(DataError, match="already exists"):
        collect(tiny_config, data_root=tmp_path, perceiver=world.perceiver)
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys; from dough_cli.recording.lock import acquire; "
         "lock = acquire(sys.argv[1]); print(flush=True); sys.stdin.read()", str(first.directory)],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        holder.stdout.readline()
        with pytest.raises(DataError, match=f"in use by pid {holder.pid}"):
            collect(tiny_config, data_root=tmp_path, resume=True, perceiver=world.perceiver)
    finally:
        holder.communicate("")
    assert len(built) == 1


def test_resume_finds_sessions_only_where_they_belong(tmp_path, tiny_config):
    result, _ = run(tiny_config, tmp_path / "data")
    cfg, root, name = resume_target(tmp_path / "data", "A-s0")
    assert cfg == tiny_config and root == (tmp_path / "data").resolve() and name == "A-s0"
    moved = tmp_path / "elsewhere" / "A-s0"
    moved.parent.mkdir()
    result.directory.rename(moved)
    with pytest.raises(DataError, match=r"must sit at <data>/sim/A/A-s0"):
        resume_target(tmp_path, str(moved))


def test_a_session_kept_elsewhere_and_linked_into_its_place_resumes(tmp_path, tiny_config):
    kill_and_cut(tiny_config, tmp_path / "data", at_roll=3)
    kept = tmp_path / "data" / "sim" / "A" / "A-s0"
    kept.rename(tmp_path / "big disk")
    kept.symlink_to(tmp_path / "big disk")
    cfg, root, name = resume_target(tmp_path / "data", "A-s0")
    assert root == tmp_path / "data" and name == "A-s0"
    resumed, _ = run(cfg, root, session=name, resume=True)
    assert resumed.added == 7


def test_a_resume_notices_a_world_that_changed(tmp_path, tiny_config):
    kill_and_cut(tiny_config, tmp_path, at_roll=3)
    with pytest.raises(DataError, match=r"re-running initialisation 0 .* different row 0") as refused:
        run(tiny_config, tmp_path, ToyWorld(l_stop=0.2), resume=True)
    # the same code on another CPU computes other last bits (docs/reproducibility.md)
    assert "another machine" in str(refused.value) and "resume it on the machine" in str(refused.value)


def test_a_backend_that_cannot_rewind_restarts_the_interrupted_initialisation(tmp_path):
    rig = load_named(BackendConfig, "backends", "rig", CONFIGS)
    cfg = tiny_collect_config("A").model_copy(update={"backend": rig})
    assert isinstance(cfg.backend, HardwareBackendConfig)
    with pytest.raises(KeyboardInterrupt):
        run(cfg, tmp_path, ToyWorld(fail_at_roll=3))
    resumed, _ = run(cfg, tmp_path, resume=True)
    episodes = SessionReader(resumed.directory).episodes()
    assert episodes["reason"].tolist() == ["interrupted", "step_cap"] and episodes["rolls"].tolist() == [3, 5]
    assert resumed.transitions == 8  # the interrupted ball is one of the session's two, as on the real rig


def test_resume_refuses_a_different_config(tmp_path, tiny_config):
    with pytest.raises(KeyboardInterrupt):
        run(tiny_config, tmp_path, ToyWorld(fail_at_roll=2))
    changed = tiny_collect_config("A", "protocol.restart.max_length=0.2")
    with pytest.raises(ConfigError, match=r"protocol.restart.max_length differs from the config the session"):
        run(changed, tmp_path, resume=True)


def test_resume_reads_a_session_recorded_before_a_field_was_added_with_its_default(tmp_path, tiny_config):
    """A session's meta.json holds the config as it was then: a field the config has gained since
    (at its default) is not a difference, a changed value still is."""
    with pytest.raises(KeyboardInterrupt):
        run(tiny_config, tmp_path, ToyWorld(fail_at_roll=2))
    meta_path = tmp_path / "sim" / "A" / "A-s0" / "meta.json"
    meta = json.loads(meta_path.read_text())
    del meta["config"]["protocol"]["restart"]["progress"]  # as a session written without that field
    meta_path.write_text(json.dumps(meta))
    resumed, _ = run(tiny_config, tmp_path, resume=True)
    assert resumed.transitions == 10
    changed = tiny_collect_config("A", "protocol.restart.progress={window: 4, min_share: 0.2}")
    with pytest.raises(ConfigError, match=r"protocol.restart.progress differs"):
        run(changed, tmp_path, resume=True)


def test_frames_are_kept_cropped_to_the_dough(tmp_path, tiny_config):
    result, world = run(tiny_config, tmp_path)
    reader = SessionReader(result.directory)
    assert len(reader.frame_paths()) == 2 * (5 + 1)  # the fresh ball and the frame after every roll
    frame = reader.frame(1, 5)
    assert frame.depth.shape[0] < INTRINSICS.height and frame.depth.shape[1] < INTRINSICS.width
    full = world.observe()  # same dough, same camera: every raised pixel must be inside the crop
    cut = frame_to_keep(full, tiny_config.frames, world.features(full))
    raised = lambda f: int((f.depth * f.depth_scale < CAMERA_Z - 0.01).sum())  # noqa: E731
    assert raised(cut) == raised(full) > 0
    margin = tiny_config.frames.margin_px
    rows = np.flatnonzero((cut.depth * cut.depth_scale < CAMERA_Z - 0.01).any(axis=1))
    assert rows[0] == margin and rows[-1] == cut.depth.shape[0] - margin - 1


def test_frame_policy_every_and_none(tmp_path):
    sparse, _ = run(tiny_collect_config("A", "frames.every=2", "frames.crop=false"), tmp_path / "a")
    names = sorted(p.name for p in SessionReader(sparse.directory).frame_paths())
    assert names[:3] == ["e000_s000.npz", "e000_s002.npz", "e000_s004.npz"] and len(names) == 6
    assert SessionReader(sparse.directory).frame(0, 2).depth.shape == (INTRINSICS.height, INTRINSICS.width)
    none, _ = run(tiny_collect_config("A", "frames.every=0"), tmp_path / "b")
    assert SessionReader(none.directory).frame_paths() == []


def test_real_sim_collect_is_byte_identical_and_perceivable(tmp_path):
    """The simulator and perception end to end: 1 initialisation x 10 rolls, twice."""
    from dough_cli.perception.features import extract_state

    cfg = tiny_collect_config("A", "protocol.initialisations=1", "protocol.rolls_per_init=10")
    first = collect(cfg, data_root=tmp_path / "a")
    second = collect(cfg, data_root=tmp_path / "b")
    csv = "transitions.csv"
    assert (first.directory / csv).read_bytes() == (second.directory / csv).read_bytes()
    df = read_transitions(first.directory / csv)
    assert len(df) == 10 and df["t_end"].iloc[-1] > 0
    reader = SessionReader(first.directory)
    last = reader.frame(0, 10)
    assert last.depth.size < 640 * 480 / 2  # cropped
    state = extract_state(last)  # perception reads a cropped frame back to the recorded state
    assert frame_to_keep(last, cfg.frames, None).depth.shape == last.depth.shape  # no dough found: whole
    assert abs(state.l - df["l_next"].iloc[-1]) < 0.003 and abs(state.h - df["h_next"].iloc[-1]) < 0.002


def test_a_seed_past_what_the_session_files_hold_is_refused_as_the_option_not_the_file(tmp_path):
    err = one_line_error(cli("collect", "--dough", "A", "--seed", str(2**63), "--data", str(tmp_path)), 2)
    assert "'--seed'" in err and "9223372036854775807" in err and "configs/collect" not in err, err
    assert not tmp_path.exists() or not any(tmp_path.iterdir())


@pytest.mark.parametrize("seed", [[], ["--seed", "3"]])
def test_a_bad_field_of_the_file_dough_names_is_not_said_to_come_after_a_set_not_given(configs_dir, seed):
    path = configs_dir / "collect" / "A.yaml"
    path.write_text(path.read_text().replace("rolls_per_init: 150", "rolls_per_init: 0"))
    err = one_line_error(cli("collect", "--dough", "A", *seed, "--configs", str(configs_dir)), 2)
    assert err.startswith(f"error: {path}: protocol.rolls_per_init: "), err
    err = one_line_error(cli("collect", "--dough", "A", "--configs", str(configs_dir), "--set", "seed=1"), 2)
    assert err.startswith(f"error: {path} after --set: protocol.rolls_per_init: "), err


def test_a_dough_without_a_protocol_of_its_own_is_told_to_borrow_one(tmp_path):
    err = one_line_error(cli("collect", "--dough", "B", "--data", str(tmp_path)), 2)
    assert "no collect protocol for dough B" in err, err
    assert "--config configs/collect/A.yaml --dough B" in err, err
    assert "--dough Z: no config named 'Z'" in one_line_error(cli("collect", "--dough", "Z"), 2)


def test_a_seed_given_twice_by_option_and_set_is_refused_not_left_to_the_last(tmp_path):
    args = ["collect", "--dough", "A", "--seed", "3", "--set", "seed=5", "--data", str(tmp_path)]
    err = one_line_error(cli(*args), 2)
    assert "--seed 3" in err and "--set seed=5" in err and "give one" in err, err
    assert not tmp_path.exists() or not any(tmp_path.iterdir())


def test_a_world_collect_built_is_closed_when_its_environment_is_refused(tmp_path, tiny_config, monkeypatch):
    """The world comes before the environment (on the rig it connects); an environment that cannot be
    made over it (its checks refuse the config) still closes the world collect built."""
    import dough_cli.collect as collect_module

    world = ToyWorld()
    monkeypatch.setattr(collect_module, "make_backend", lambda *args: world)

    def refused(*args, **kwargs):
        raise ConfigError("workspace: the refusal under test")

    monkeypatch.setattr(collect_module, "make_env", refused)
    with pytest.raises(ConfigError, match="refusal under test"):
        collect(tiny_config, data_root=tmp_path, perceiver=world.perceiver)
    assert world.closed
