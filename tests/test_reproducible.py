"""Same config and seed, same bytes: on this machine run after run, and across the numpy and
OpenBLAS kernels that differ between x86-64 CPUs (README, "Reproducible")."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

GOLDEN = Path(__file__).parent / "golden" / "A-golden-1x12.csv"
BEFORE_ISSUE_14 = Path(__file__).parent / "golden" / "A-golden-1x12-before-issue-14.csv"
COLLECT = [
    "collect", "--dough", "A", "--session", "golden", "--set", "protocol.initialisations=1",
    "--set", "protocol.rolls_per_init=12", "--set", "frames.every=0",
]  # fmt: skip
ABOVE_X86_V2 = "X86_V3 X86_V4 AVX512_ICL AVX512_SPR"


def _collect(tmp_path: Path, extra_env: dict[str, str] | None = None) -> bytes:
    env = {**os.environ, **(extra_env or {})}
    cmd = [str(Path(sys.executable).parent / "dough"), *COLLECT, "--data", str(tmp_path)]
    subprocess.run(cmd, check=True, env=env, capture_output=True, timeout=120, cwd=Path(__file__).parents[1])
    return (tmp_path / "sim" / "A" / "golden" / "transitions.csv").read_bytes()


def _has_avx2_fma() -> bool:
    from dough_cli import _cpu_has

    return _cpu_has("avx2", "fma")


def test_importing_dough_pins_the_kernels_before_numpy_loads():
    probe = (
        "import json, dough_cli, numpy, threadpoolctl; "
        "from numpy._core._multiarray_umath import __cpu_features__ as f; import os; "
        "print(json.dumps({'npy': os.environ.get('NPY_DISABLE_CPU_FEATURES'), "
        "'blas': os.environ.get('OPENBLAS_CORETYPE'), 'x86_v4': f.get('X86_V4'), "
        "'arch': [i.get('architecture') for i in threadpoolctl.threadpool_info()]}))"
    )
    out = json.loads(subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=60,
                                    check=True).stdout)  # fmt: skip
    if "NPY_DISABLE_CPU_FEATURES" not in os.environ:
        assert set(out["npy"].split()) == {"X86_V4", "AVX512_ICL", "AVX512_SPR"}
    assert out["x86_v4"] is False  # numpy's AVX-512 kernels are off, on any CPU
    preset = os.environ.get("OPENBLAS_CORETYPE")
    if preset is not None:  # the machine's own setting wins
        assert out["blas"] == preset
    elif _has_avx2_fma():
        assert out["blas"] == "Haswell" and set(out["arch"]) == {"Haswell"}
    else:
        assert out["blas"] is None  # forcing Haswell kernels here would crash


@pytest.mark.skipif(not _has_avx2_fma(), reason="the golden bytes were made with AVX2 + FMA kernels")
def test_a_collect_gives_the_golden_bytes_whatever_numpy_vector_kernels_the_cpu_has(tmp_path):
    """The committed golden session was made on an x86-64 CPU with AVX2 (OpenBLAS Haswell kernels),
    with the simulator's compiled kernels (the default). The same collect gives it byte for byte
    here, and with numpy restricted to its baseline kernels (as on a CPU without AVX2)."""
    assert _collect(tmp_path / "native") == GOLDEN.read_bytes()
    older = _collect(tmp_path / "baseline", {"NPY_DISABLE_CPU_FEATURES": ABOVE_X86_V2})
    assert older == GOLDEN.read_bytes()


def test_the_numpy_reference_path_gives_the_golden_session_to_round_off(tmp_path):
    """DOUGH_SIM_KERNEL=numpy runs the reference code the kernels are tested against: the same
    session, apart from the last bits of the sums the two paths add up in another order."""
    golden = np.loadtxt(GOLDEN, delimiter=",", skiprows=1, usecols=range(6, 19))
    path = tmp_path / "numpy.csv"
    path.write_bytes(_collect(tmp_path / "numpy", {"DOUGH_SIM_KERNEL": "numpy"}))
    reference = np.loadtxt(path, delimiter=",", skiprows=1, usecols=range(6, 19))
    np.testing.assert_allclose(reference, golden, rtol=1e-12, atol=1e-15)


@pytest.mark.skipif(not _has_avx2_fma(), reason="the golden bytes were made with AVX2 + FMA kernels")
def test_the_rules_before_issue_14_still_give_that_simulators_bytes(tmp_path):
    """The converged physics is a set of switches: with every one as it was (rules.BEFORE_ISSUE_14)
    and the numerics and force scale of then, the same collect gives the golden session the simulator
    gave before issue 14, byte for byte, so a comparison of before and after runs the old code."""
    from typer.testing import CliRunner

    from dough_cli.backends.sim import rules
    from dough_cli.cli.app import app

    settings = [
        arg for key, value in rules.BEFORE_ISSUE_14_SETTINGS.items() for arg in ("--set", f"{key}={value}")
    ]
    with rules.switched(rules.BEFORE_ISSUE_14):
        result = CliRunner().invoke(app, [*COLLECT, *settings, "--data", str(tmp_path)])
    assert result.exit_code == 0, result.output
    session = tmp_path / "sim" / "A" / "golden" / "transitions.csv"
    assert session.read_bytes() == BEFORE_ISSUE_14.read_bytes()
    assert session.read_bytes() != GOLDEN.read_bytes()  # and the converged physics is another dough
