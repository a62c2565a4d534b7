"""The simulator's compiled code as the commands meet it: compiled once for the types a roll passes,
loaded from the on-disk cache by a fresh process, compiled without a cache where numba finds no
place for one, and Ctrl-C still a KeyboardInterrupt. (Its physics: test_sim_physics.py,
test_sim_press.py.)"""

from __future__ import annotations

import hashlib
import inspect
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numba
import numpy as np
import pytest

from dough_cli import compiled, geometry
from dough_cli.backends import make_backend
from dough_cli.backends.base import roll_motion
from dough_cli.backends.sim import (
    band,
    contact,
    flow,
    march,
    physics,
    press,
    render,
    resistance,
    section,
    sums,
    warm,
)
from dough_cli.backends.sim.physics import DoughLog, cylinder_log
from dough_cli.config import ActionBounds, DoughConfig, SimBackendConfig, WorkspaceConfig, load_config
from dough_cli.perception import features, table
from dough_cli.perception.features import Perceiver
from dough_cli.types import RollAction

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
SIM = load_config(SimBackendConfig, CONFIGS / "sim.yaml")
JIT_OFF = numba.config.DISABLE_JIT
pytestmark = pytest.mark.skipif(JIT_OFF, reason="NUMBA_DISABLE_JIT: nothing is compiled")
NO_CACHE = JIT_OFF or type(contact.solve_press._cache).__name__ == "NullCache"


def dough(name: str) -> DoughConfig:
    return load_config(DoughConfig, CONFIGS / "doughs" / f"{name}.yaml")


def kernels() -> dict[str, numba.core.registry.CPUDispatcher]:
    """Every compiled function of the simulator, of perception and of its geometry, by module.name."""
    out = {}
    modules = (band, contact, features, flow, geometry, march, press, render, resistance, section, sums,
               table)
    for module in modules:
        for name, value in vars(module).items():
            if isinstance(value, numba.core.registry.CPUDispatcher) and value.__module__ == module.__name__:
                out[f"{module.__name__.rsplit('.', 1)[1]}.{name}"] = value
    return out


def test_warm_up_compiles_each_kernel_for_the_types_a_roll_passes():
    """A kernel called with other argument types (an int for a float, a view for a contiguous
    array) is compiled again, at the first roll: after warm_up, rolls, frames and the indenter
    add no signature, and each kernel Python calls has exactly one."""
    warm.warm_up()
    before = {name: len(k.signatures) for name, k in kernels().items()}
    bounds = load_config(ActionBounds, CONFIGS / "actions.yaml")
    workspace = load_config(WorkspaceConfig, CONFIGS / "workspace.yaml")
    with make_backend(SIM, dough("C"), bounds, workspace) as backend:
        state = Perceiver()(backend.reset(1))
        for alpha in (1, -1):
            action = RollAction(ell=0.07, delta=0.5 * state.h)
            backend.execute(roll_motion(state, action, alpha, bounds, workspace, slack=1e-6))
        backend.press_indenter(0.06, 0.004)
    log = DoughLog(dough("C"), SIM.band, SIM.numerics, np.random.default_rng(1), 0.03)
    log.press(log.local_state()[3], 0.2 * log.local_state()[2], 0.05, 0.1, iterations=3)
    assert {name: len(k.signatures) for name, k in kernels().items()} == before
    called_from_python = (
        "press.press_log", "section.lab", "section.flat_widths", "section.upper_profiles", "sums.areas",
        "band._band_over", "render._sensor_raw", "render._covered_pixels", "march.enter_box",
        "march.bracket", "march.refine", "features._in_large_groups", "features._window_mean",
        "press.reached", "press.cubes", "press.centroid_terms", "sums.centres_and_weights", "render._crop",
        "render._block_corners", "features._dough_images", "features._means_at",
        "geometry._not_inside_extremes", "table._strided_valid", "section.surface_grid",
        "section.grid_local", "section.to_local", "section.centre_heights",
        "section.reslice",
    )  # fmt: skip
    assert all(before[name] == 1 for name in called_from_python)


def called_kernels(func, seen=None) -> set:
    """The kernels `func` calls, directly or through others, by name (`solve_press`) or through a
    module (`section.cut`)."""
    seen = set() if seen is None else seen
    names = func.__code__.co_names
    for value in (func.__globals__.get(n) for n in names):
        candidates = [value]
        if inspect.ismodule(value):  # module.attribute: the attribute's name is in co_names too
            candidates = [getattr(value, n, None) for n in names]
        for callee in candidates:
            if isinstance(callee, numba.core.registry.CPUDispatcher) and callee not in seen:
                seen.add(callee)
                called_kernels(callee.py_func, seen)
    return seen


@pytest.mark.skipif(NO_CACHE, reason="no on-disk cache")
def test_a_kernel_that_calls_another_files_kernel_is_stale_when_that_file_changes():
    """numba checks only a kernel's own file before it loads the kernel from its cache, and a callee
    from another file is compiled into it: each such file must be in its `depends`."""
    for name, kernel in kernels().items():
        func = kernel.py_func
        callees = {callee.__module__ for callee in called_kernels(func)} - {func.__module__}
        stamp = kernel._cache._cache_file._source_stamp
        stamped = set(stamp[1]) if isinstance(stamp, tuple) else set()
        for module in callees:
            source = Path(sys.modules[module].__file__).read_bytes()
            assert hashlib.sha256(source).hexdigest() in stamped, (name, module)


def test_a_kernel_without_a_cache_directory_still_compiles(monkeypatch):
    """numba refuses cache=True where it finds no writable cache directory (here: a function with
    no source file); compiled.jit then compiles it without a cache instead of failing the import."""
    namespace: dict = {}
    exec("def add_one(x):\n    return x + 1.0\n", namespace)  # noqa: S102
    monkeypatch.setattr(compiled, "_warned_uncached", False)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        add_one = compiled.jit(namespace["add_one"])
        add_two = compiled.jit(namespace["add_one"])
    assert [str(w.message) for w in caught if "compiled in every process" in str(w.message)] != []
    assert len(caught) == 1  # one warning, not one per kernel
    assert add_one(1.0) == 2.0 and add_two(2.0) == 3.0


@pytest.mark.skipif(NO_CACHE, reason="no on-disk cache")
def test_a_fresh_process_loads_the_compiled_press_from_the_cache():
    warm.warm_up()  # compiles (or loads) and saves the kernels here first
    probe = (
        "from dough_cli.cpu import pin_kernels\n"
        "pin_kernels()\n"
        "from dough_cli.backends.sim import press, section, warm\n"
        "warm.warm_up()\n"
        "from dough_cli.backends.sim import march, render\n"
        "for kernel in (press.press_log, section.lab, section.flat_widths, section.upper_profiles,\n"
        "               march.enter_box, march.bracket, march.refine, render._sensor_raw,\n"
        "               render._covered_pixels):\n"
        "    stats = kernel.stats\n"
        "    print(sum(stats.cache_misses.values()), sum(stats.cache_hits.values()))\n"
    )
    run = [sys.executable, "-c", probe]
    out = subprocess.run(run, capture_output=True, text=True, timeout=120, env={**os.environ}, check=True)
    counts = [tuple(int(x) for x in line.split()) for line in out.stdout.splitlines()]
    assert counts == [(0, 1)] * 9  # each kernel loaded once from the cache, none compiled


def test_ctrl_c_inside_a_kernel_call_stays_a_keyboard_interrupt(monkeypatch):
    """numba turns a SIGINT that lands while it converts a kernel's results into a SystemError caused
    by the KeyboardInterrupt; a roll gives the KeyboardInterrupt back, and leaves other errors be."""

    def interrupted(*args):  # as numba raises it: one SystemError wrapped in another
        try:
            raise SystemError("_numba_unpickle returned a result with an exception set") from (
                KeyboardInterrupt()
            )
        except SystemError as inner:
            raise SystemError("CPUDispatcher returned a result with an exception set") from inner

    def broken(*args):
        raise SystemError("a real fault")

    log = cylinder_log(dough("A"), SIM.band, SIM.numerics, 0.1)
    _, _, height, s_h, _ = log.local_state()
    monkeypatch.setattr(physics, "press_log", interrupted)
    with pytest.raises(KeyboardInterrupt):
        log.roll(s_h, 0.5 * height, 0.06, 1, SIM.press_speed, SIM.roll_speed)
    monkeypatch.setattr(physics, "press_log", broken)
    with pytest.raises(SystemError, match="a real fault"):
        log.roll(s_h, 0.5 * height, 0.06, 1, SIM.press_speed, SIM.roll_speed)


def test_kernel_arrays_reach_numpy_with_its_own_dtype():
    """numba's float64 dtype object is not numpy's, and np.maximum.at on such values leaves its fast
    path (30 times slower per frame): what the log hands to numpy carries numpy's."""
    log = cylinder_log(dough("A"), SIM.band, SIM.numerics, 0.1)
    _, _, h, s_h, _ = log.local_state()
    contact_ = log.press(s_h, 0.5 * h, 0.06, 0.05)
    arrays = [*log.lab(), log.flats(), log.area(log.r), contact_.chord, contact_.allow_top, contact_.plastic]
    assert all(a.dtype is np.dtype(a.dtype.type) for a in arrays)
