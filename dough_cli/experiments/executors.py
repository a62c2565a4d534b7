"""Where trials run: in this process, in a pool of local processes, or on a Ray cluster.

Every executor calls the same pure `run(spec)` on the same specs and yields the results as they
finish; the store puts them in canonical order, so each executor writes the same files.

The process pool is our own, a few lines over `multiprocessing` pipes, not `concurrent.futures`:
`ProcessPoolExecutor` talks to its workers through queues guarded by named POSIX semaphores, which
the `spawn` start method has to register with multiprocessing's resource tracker; when `dough
compare` is killed with SIGKILL, the tracker finds them unreleased and prints "resource_tracker:
There appear to be N leaked semaphore objects to clean up at shutdown". A pipe per worker needs no
semaphore, so a killed run leaves nothing behind and prints nothing.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import multiprocessing.connection
import os
import signal
import threading
import traceback
from collections.abc import Callable, Iterator, Sequence
from typing import Any, TypeVar

from ..cpu import pinned_environ, pinned_variables
from ..errors import ConfigError, DoughError

EXECUTORS = ("serial", "process", "ray")
RAY_HINT = "pip install -e '.[distributed]'"

S = TypeVar("S")
R = TypeVar("R")
_DONE = object()


# Each worker is a Python process holding the models: far more than the cores only costs memory.
MAX_WORKERS = 256


def check_executor(executor: str, workers: int | None = None, address: str | None = None) -> None:
    """ConfigError for options that do not fit together, or Ray asked for but not installed; call it
    before any work so a typo does not surface after the models are loaded."""
    if executor not in EXECUTORS:
        raise ConfigError(f"--executor {executor!r}: use one of {', '.join(EXECUTORS)}")
    if address is not None and executor != "ray":
        raise ConfigError(f"--address {address}: only --executor ray connects to a cluster")
    if workers is not None and executor == "serial":
        raise ConfigError(
            f"--workers {workers}: the serial executor runs every trial in this process; add --executor "
            "process (or ray), or drop --workers"
        )
    if workers is not None and not 1 <= workers <= MAX_WORKERS:
        raise ConfigError(
            f"--workers {workers}: must be from 1 to {MAX_WORKERS} (more processes than cores only cost "
            "memory)"
        )
    if executor == "ray":
        _import_ray()


def execute(
    specs: Sequence[S],
    run: Callable[[S], R],
    *,
    executor: str = "serial",
    workers: int | None = None,
    address: str | None = None,
) -> Iterator[R]:
    """Yield run(spec) for every spec, in completion order. `run` must be a module-level function (it
    is sent to other processes by reference). Stopping the iteration cancels what has not started."""
    check_executor(executor, workers, address)
    ray = _import_ray() if executor == "ray" else None
    if not specs:
        return iter(())
    if executor == "serial":
        return (run(s) for s in specs)
    if executor == "process":
        return _process_pool(specs, run, workers or os.cpu_count() or 1)
    return _ray(ray, specs, run, workers, address)


def _exit_with_parent() -> None:
    """In a worker: end it when the parent dies. A worker busy with a trial would otherwise run it to
    the end after a `kill -9` of `dough compare`, for nobody."""
    parent = multiprocessing.parent_process()

    def watch() -> None:
        multiprocessing.connection.wait([parent.sentinel])
        os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


class RemoteTraceback(Exception):
    """The traceback of an exception raised in a worker (its `__cause__`), as text."""

    def __init__(self, text: str):
        super().__init__(text)
        self.text = text

    def __str__(self) -> str:
        return f'\n"""\n{self.text}"""'


class WorkerDied(DoughError):
    """A worker process ended without answering (killed, out of memory, a crash in C): neither the
    config's fault nor the data's, so the base class's exit code, as running out of memory has."""


def _worker(conn: multiprocessing.connection.Connection, run: Callable[[Any], Any]) -> None:
    """A worker: take a spec from the pipe, send back ("ok", result) or ("error", exc, traceback);
    None or a closed pipe ends it. Ctrl-C is the parent's to handle: it stops the workers itself."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _exit_with_parent()
    while True:
        try:
            spec = conn.recv()
        except (EOFError, OSError):
            return
        if spec is None:
            return
        try:
            answer: tuple = ("ok", run(spec))
        except Exception as exc:  # every error goes back to the parent, which raises it
            answer = ("error", exc, traceback.format_exc())
        try:
            conn.send(answer)
        except (EOFError, OSError):
            return
        except Exception as exc:  # the answer does not pickle (nothing was sent): say so instead
            what = "result" if answer[0] == "ok" else f"error ({answer[1]!r})"
            conn.send(("error", RuntimeError(f"a trial's {what} cannot be sent back: {exc}"), ""))


@contextlib.contextmanager
def _sigint_ignored() -> Iterator[None]:
    """Ignore Ctrl-C while starting workers: a spawned interpreter keeps an ignored SIGINT ignored,
    so a Ctrl-C (sent to the whole process group) reaches only the parent, which stops the workers
    itself, and no worker prints a KeyboardInterrupt traceback of its own."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _process_pool(specs: Sequence[S], run: Callable[[S], R], workers: int) -> Iterator[R]:
    """`workers` processes, each given the next spec in order as it answers. Stopping the iteration
    (or an error, or Ctrl-C) ends them: idle ones are told to stop, busy ones are terminated."""
    # spawn, not fork: a fresh interpreter per worker behaves the same on Linux, macOS and Windows,
    # and forking a parent that runs a progress-bar thread is unsafe.
    ctx = multiprocessing.get_context("spawn")
    todo = iter(specs)
    pool: list[tuple[multiprocessing.connection.Connection, Any]] = []
    busy: dict[multiprocessing.connection.Connection, Any] = {}  # connection -> its worker

    def feed(conn, proc) -> None:
        spec = next(todo, _DONE)
        if spec is _DONE:
            return
        try:
            conn.send(spec)
        except OSError:
            raise _died(proc) from None
        busy[conn] = proc

    try:
        for _ in range(min(workers, len(specs))):
            conn, child = ctx.Pipe()
            proc = ctx.Process(target=_worker, args=(child, run), daemon=True, name="dough-trial")
            # A spawned worker loads numpy afresh: it gets the pinned kernels even if this process
            # was not started through the `dough` entry point.
            with _sigint_ignored(), pinned_environ():
                proc.start()
            child.close()
            pool.append((conn, proc))
            feed(conn, proc)
        while busy:
            by_sentinel = {proc.sentinel: conn for conn, proc in busy.items()}
            for ready in multiprocessing.connection.wait([*busy, *by_sentinel]):
                conn = by_sentinel.get(ready, ready)
                if conn not in busy:
                    continue  # its answer and its exit were both ready: handled already
                proc = busy.pop(conn)
                try:
                    answer = conn.recv()
                except (EOFError, OSError):
                    raise _died(proc) from None
                if answer[0] == "error":
                    _, exc, text = answer
                    if text:
                        exc.__cause__ = RemoteTraceback(text)
                    raise exc
                feed(conn, proc)
                yield answer[1]
    finally:
        for conn, proc in pool:
            if conn in busy:
                proc.terminate()  # its trial is lost either way: a killed run loses the trials in flight
            else:
                with contextlib.suppress(OSError):
                    conn.send(None)
        for conn, proc in pool:
            proc.join(5.0)
            if proc.is_alive():
                proc.kill()
                proc.join(1.0)
            conn.close()


def _died(proc) -> WorkerDied:
    proc.join(1.0)
    return WorkerDied(
        f"a trial worker (pid {proc.pid}) ended without an answer (exit code {proc.exitcode}); the "
        "finished trials are kept: rerun the same command to do the rest"
    )


def _import_ray():
    try:
        import ray
    except ImportError:
        raise ConfigError(f"--executor ray needs Ray, which is not installed: {RAY_HINT}") from None
    return ray


def _ray(ray, specs: Sequence[S], run: Callable[[S], R], workers: int | None, address: str | None):
    started = False
    if not ray.is_initialized():
        # Ray's workers are started by its raylets, not by this process: the pin goes in as their
        # runtime environment (it assumes the cluster's CPUs are x86-64 like this one).
        cluster = {"address": address} if address is not None else {"num_cpus": workers}
        try:
            ray.init(**cluster, runtime_env={"env_vars": pinned_variables()})
        except (ConnectionError, RuntimeError, ValueError) as exc:
            where = f"the Ray cluster at {address}" if address else "a local Ray cluster"
            raise ConfigError(f"--executor ray: cannot start or reach {where} ({exc})") from None
        started = True
    task = ray.remote(num_cpus=1)(run)
    pending = [task.remote(s) for s in specs]
    try:
        while pending:
            finished, pending = ray.wait(pending, num_returns=1)
            for ref in finished:
                yield ray.get(ref)
    finally:
        for ref in pending:
            ray.cancel(ref)
        if started:
            ray.shutdown()
