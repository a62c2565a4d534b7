"""Optional backend capabilities are checked before any work starts, with one clear line."""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import CONFIGS, tiny_collect_config
from typer.testing import CliRunner

from dough_cli.backends import Palpates, PressesIndenter, RevealsTruth, make_backend, require
from dough_cli.cli.app import app
from dough_cli.collect import collect
from dough_cli.config import ReplayBackendConfig, SimBackendConfig
from dough_cli.errors import ConfigError
from dough_cli.stiffness import ForceModel, load_calibration_config, palpate_dough

runner = CliRunner()


@pytest.fixture(scope="module")
def session(tmp_path_factory) -> Path:
    cfg = tiny_collect_config("A", "protocol.initialisations=1", "protocol.rolls_per_init=2")
    return collect(cfg, data_root=tmp_path_factory.mktemp("cap"), session="rec").directory


def test_the_simulator_has_every_capability_and_a_replay_none(session):
    cfg = tiny_collect_config()
    sim = make_backend(SimBackendConfig(), cfg.dough, cfg.bounds, cfg.workspace)
    replay = make_backend(ReplayBackendConfig(session=session), cfg.dough, cfg.bounds, cfg.workspace)
    for capability in (Palpates, PressesIndenter, RevealsTruth):
        require(sim, capability, "do it")
        with pytest.raises(ConfigError, match=f"backend.kind=replay cannot do it .*no {capability.__name__}"):
            require(replay, capability, "do it")


def test_palpating_a_replay_is_refused_before_the_first_ball(session):
    calibration = load_calibration_config(
        CONFIGS, overrides=[f"backend={{kind: replay, session: {session}}}"]
    )
    cfg = tiny_collect_config()
    ells, deltas = [e for e in (0.04, 0.06, 0.08) for _ in range(3)], [0.002, 0.004, 0.006] * 3
    force = ForceModel().fit(ells, deltas, [10 * e * d for e, d in zip(ells, deltas, strict=True)])
    calls = []
    with pytest.raises(ConfigError, match="cannot palpate the dough"):
        palpate_dough(calibration, cfg.dough, force, calls.append)
    assert calls == []  # nothing was perceived: no ball was reset


def test_calibrate_stiffness_on_a_replay_is_one_line_and_exit_2(session, tmp_path):
    result = runner.invoke(
        app,
        [
            "calibrate-stiffness", "--force-model", "--configs", str(CONFIGS), "--data", str(tmp_path),
            "--set", f"backend={{kind: replay, session: {session}}}",
        ],
    )  # fmt: skip
    assert result.exit_code == 2, result.output
    assert "cannot press the band onto the force sensor's indenter" in result.output
    assert "Traceback" not in result.output
    assert not (tmp_path / "calibration" / "force_model.json").exists()


def test_a_simulator_built_without_a_dough_presses_the_indenter_and_refuses_a_ball():
    cfg = tiny_collect_config()
    with make_backend(SimBackendConfig(), None, cfg.bounds, cfg.workspace) as alone:
        with make_backend(SimBackendConfig(), cfg.dough, cfg.bounds, cfg.workspace) as around_a:
            assert alone.press_indenter(0.06, 0.01) == around_a.press_indenter(0.06, 0.01)
        with pytest.raises(ConfigError, match="sim backend was built without a dough"):
            alone.reset(0)
