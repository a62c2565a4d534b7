"""Simulated palpation reads back the paper's Table I (the force scale of docs/simulator.md).

This pins `palpation_factor` and the band stiffness to the physics: a change to the dough or band
model that moves the reading fails here, and kappa has to be measured again (docs/simulator.md,
"Force scale").
"""

from __future__ import annotations

from pathlib import Path

import pytest

from dough_cli.backends import make_backend
from dough_cli.config import DoughConfig, load_config
from dough_cli.perception.features import extract_state
from dough_cli.stiffness import calibrate_force_model, load_calibration_config, palpate_dough

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


@pytest.fixture(scope="module")
def calibration():
    return load_calibration_config(CONFIGS)


@pytest.fixture(scope="module")
def force_model(calibration, tmp_path_factory):
    cfg = calibration
    dough = load_config(DoughConfig, CONFIGS / "doughs" / "B.yaml")
    with make_backend(cfg.backend, dough, cfg.bounds, cfg.workspace) as backend:
        model, _, _ = calibrate_force_model(
            backend, cfg.force.ells, cfg.force.deltas, 1, tmp_path_factory.mktemp("calibration")
        )
    return model


@pytest.mark.parametrize(("dough", "paper"), [("A", 0.49), ("B", 0.85), ("C", 1.23)])
def test_simulated_palpation_returns_table_one_within_20_percent(calibration, force_model, dough, paper):
    """The identified doughs read Table I to within 20 %: C and B read low by 10-16 % on balls the
    identification did not fit (its residual, docs/identification.md), A within a few per cent."""
    cfg = load_config(DoughConfig, CONFIGS / "doughs" / f"{dough}.yaml")
    assert cfg.material.design_stiffness_n_per_mm == paper
    estimate = palpate_dough(calibration, cfg, force_model, extract_state)
    assert estimate.mean == pytest.approx(paper, rel=0.2)
