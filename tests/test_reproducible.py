"""Same config and seed, same bytes: on this machine run after run, and across the numpy and
OpenBLAS kernels that differ between x86-64 CPUs (README, "Reproducible")."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from dough_cli.cpu import ABOVE_AVX2, OPENBLAS_AVX2, cpu_has, pin_kernels, pinned_environ, pinned_variables

GOLDEN = Path(__file__).parent / "golden" / "A-golden-1x12.csv"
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
    return cpu_has("avx2", "fma")


_KERNELS = (
    "import json, os, sys, threadpoolctl; "
    "from numpy._core._multiarray_umath import __cpu_features__ as f; "
    "print(json.dumps({'npy': os.environ.get('NPY_DISABLE_CPU_FEATURES'), "
    "'blas': os.environ.get('OPENBLAS_CORETYPE'), 'x86_v4': f.get('X86_V4'), "
    "'arch': [i.get('architecture') for i in threadpoolctl.threadpool_info() "
    "if i.get('internal_api') == 'openblas']}))"
)


def _kernels_after(prelude: str) -> dict:
    """The kernels a fresh Python runs after `prelude`, then `import numpy`."""
    env = {k: v for k, v in os.environ.items() if k not in ("NPY_DISABLE_CPU_FEATURES", "OPENBLAS_CORETYPE")}
    out = subprocess.run([sys.executable, "-c", f"{prelude}\n{_KERNELS}"], capture_output=True, text=True,
                         timeout=60, check=True, env=env).stdout  # fmt: skip
    return json.loads(out.strip().splitlines()[-1])


def _assert_pinned(out: dict) -> None:
    assert set(out["npy"].split()) == {"X86_V4", "AVX512_ICL", "AVX512_SPR"}
    assert out["x86_v4"] is False  # numpy's AVX-512 kernels are off, on any CPU
    if _has_avx2_fma():
        assert out["blas"] == "Haswell" and set(out["arch"]) == {"Haswell"}
    else:
        assert out["blas"] is None  # forcing Haswell kernels here would crash


def test_the_dough_entry_point_pins_the_kernels_before_numpy_loads():
    prelude = (
        "import sys; sys.argv = ['dough', '--version']\n"
        "from dough_cli.cli.entry import main\n"
        "try:\n    main()\nexcept SystemExit:\n    pass"
    )
    _assert_pinned(_kernels_after(prelude))


def test_importing_the_package_pins_nothing():
    out = _kernels_after("import dough_cli, dough_cli.config, dough_cli.backends.sim")
    assert out["npy"] is None and out["blas"] is None


def test_pin_kernels_leaves_a_variable_the_caller_set():
    env = {"OPENBLAS_CORETYPE": "Sandybridge"}
    assert pin_kernels(env) is False  # numpy is loaded in this process: too late for it here
    assert env["OPENBLAS_CORETYPE"] == "Sandybridge" and env["NPY_DISABLE_CPU_FEATURES"] == ABOVE_AVX2


def test_this_test_process_runs_the_pinned_kernels():
    """tests/conftest.py pins before numpy loads, so in-process references and the `dough`
    subprocesses compared with them run the same kernels (it refuses to start otherwise)."""
    from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__

    wanted = pinned_variables()["NPY_DISABLE_CPU_FEATURES"]
    assert os.environ["NPY_DISABLE_CPU_FEATURES"].split() == wanted.split()
    # numpy picks a kernel by dispatch target, not by single feature: on an AVX-512 CPU the pin leaves
    # AVX512F reported as present, and turns off every target that uses it.
    above = [target for target in __cpu_dispatch__ if target in wanted.split()]
    assert above and not any(__cpu_features__[target] for target in above)
    if _has_avx2_fma():
        from threadpoolctl import threadpool_info

        blas = [lib for lib in threadpool_info() if lib["internal_api"] == "openblas"]
        assert blas and all(lib["architecture"] == OPENBLAS_AVX2 for lib in blas)


@pytest.mark.skipif(not _has_avx2_fma(), reason="the golden bytes were made with AVX2 + FMA kernels")
def test_a_collect_gives_the_golden_bytes_whatever_numpy_vector_kernels_the_cpu_has(tmp_path):
    """The committed golden session was made on an x86-64 CPU with AVX2 (OpenBLAS Haswell kernels).
    The same collect gives it byte for byte with the pin as `dough` sets it, with the pin forced to
    AVX2 explicitly, and with numpy restricted to its baseline kernels (as on a CPU without AVX2)."""
    assert _collect(tmp_path / "native") == GOLDEN.read_bytes()
    forced = {"NPY_DISABLE_CPU_FEATURES": ABOVE_AVX2, "OPENBLAS_CORETYPE": OPENBLAS_AVX2}
    assert _collect(tmp_path / "forced", forced) == GOLDEN.read_bytes()
    older = _collect(tmp_path / "baseline", {"NPY_DISABLE_CPU_FEATURES": ABOVE_X86_V2})
    assert older == GOLDEN.read_bytes()


def test_spawned_workers_get_the_pin_even_from_an_unpinned_parent(monkeypatch):
    """The process pool starts its workers inside pinned_environ(): a worker inherits the variables
    for the spawn, and the parent's environment is as it was afterwards."""
    import multiprocessing

    monkeypatch.delenv("NPY_DISABLE_CPU_FEATURES", raising=False)
    monkeypatch.delenv("OPENBLAS_CORETYPE", raising=False)
    with pinned_environ():
        assert os.environ["NPY_DISABLE_CPU_FEATURES"] == ABOVE_AVX2
        ctx = multiprocessing.get_context("spawn")
        parent, child = ctx.Pipe()
        proc = ctx.Process(target=_report_environ, args=(child,))
        proc.start()
    seen = parent.recv()
    proc.join(30)
    assert seen["NPY_DISABLE_CPU_FEATURES"] == ABOVE_AVX2
    assert seen.get("OPENBLAS_CORETYPE") == (OPENBLAS_AVX2 if _has_avx2_fma() else None)
    assert "NPY_DISABLE_CPU_FEATURES" not in os.environ and "OPENBLAS_CORETYPE" not in os.environ


def _report_environ(conn) -> None:
    conn.send({k: v for k, v in os.environ.items() if k in ("NPY_DISABLE_CPU_FEATURES", "OPENBLAS_CORETYPE")})
