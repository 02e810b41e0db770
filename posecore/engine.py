"""How per-scene work is fanned out: one owner for it. Every per-scene stage (render, measure, track, evaluate) is a
pure function of its inputs, so a command maps a picklable function over its items with an :class:`Engine` and
gets the results back in item order, whatever ran them:

- :class:`LocalEngine` (``--engine local``, the default): in this process for one worker or one item (from the
  main thread), else a spawn-context process pool of ``workers`` processes on this machine; the commands' engine
  keeps one pool per worker environment until it is closed;
- :class:`RayEngine` (``--engine ray``): one Ray task per item on a Ray cluster (``--address``; none starts a
  local Ray instance with ``workers`` CPUs). Ray is an optional extra (``pip install .[ray]``), imported only here
  and only when this engine is made.

A task that moves a progress bar takes a keyword ``progress`` (a :class:`Progress`, default :data:`NO_PROGRESS`)
and calls ``progress.add(n)`` as units (frames) are done, passing it down to where they are done; a map given
``on_report`` calls ``fn(item, progress=...)`` with one that reaches ``on_report`` in the driver, whichever engine
runs the task, and ``fn(item)`` otherwise. Per-worker state (loaded models, a renderer) is kept by the task's own
cached loader in its module, so it is loaded once per worker process, not once per item. Workers of both engines
set the thread counts given as ``env`` before their first task (what the local pools always did: one rendering
thread per process).

Where tasks write into a folder (``synth generate`` and the research harness write finished files there) every
node must see that folder: a shared filesystem (NFS, Lustre, a mounted bucket). :meth:`Engine.check_shared`
checks it before the work starts, with a probe file one of the workers writes and the driver reads.
"""

from __future__ import annotations

import logging
import os
import threading
import time
import uuid
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from posecore.errors import UserError

__all__ = ["ENGINES", "NO_PROGRESS", "Engine", "LocalEngine", "Progress", "RayEngine", "TaskFailed", "as_engine",
           "make_engine", "thread_env"]

ENGINES = ("local", "ray")
PROBE_PREFIX = ".engine-probe-"
# Ray retries a task whose worker died (killed, out of memory, a lost node) this many times; an exception the task
# raises itself is deterministic (a bad asset) and is never retried.
MAX_RETRIES = 3
# For tests only: a worker re-roots the probe's folder under this one (plus its pid), as a node whose disk is not
# the driver's would see another folder under the same path.
_PROBE_REROOT_ENV = "POSEBOP_ENGINE_PROBE_REROOT"

log = logging.getLogger("posecore.engine")


class Progress:
    """What a task tells the driver's progress bar with: :meth:`add` as units (frames) are done. This class is the
    no-op one (:data:`NO_PROGRESS`: nobody listens); an engine hands a task one that reaches its map's
    ``on_report``."""

    def add(self, n: int = 1) -> None:
        """``n`` more units are done."""


NO_PROGRESS = Progress()


class _Forward(Progress):
    """A progress that hands each ``add`` to ``send``: the driver's ``on_report`` in process, the pool's queue
    in a pool worker, the Ray progress actor in a Ray worker."""

    def __init__(self, send: Callable[[int], Any]) -> None:
        self._send = send

    def add(self, n: int = 1) -> None:
        self._send(n)


def _call(fn: Callable[..., Any], item: Any, send: Callable[[int], Any] | None) -> Any:
    """``fn(item)``, or ``fn(item, progress=...)`` forwarding to ``send`` when someone listens."""
    return fn(item) if send is None else fn(item, progress=_Forward(send))


def thread_env(threads: int = 1) -> dict[str, str]:
    """The thread-count variables of a worker process: llvmpipe's (``LP_NUM_THREADS``, rendering) and the BLAS/
    OpenMP ones, ``threads`` each, so that ``workers`` processes use ``workers`` cores."""
    return {k: str(threads) for k in ("LP_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                                      "MKL_NUM_THREADS")}


class TaskFailed(RuntimeError):
    """A task raised something that is not bad input (a bug, a worker that died beyond its retries): the message
    names the item and gives the worker's error."""


class Engine:
    """Runs ``fn`` over items (see the module docstring). ``workers``: how many items at once (the local pool's
    size; a local Ray instance's CPUs)."""

    name = "engine"

    def __init__(self, workers: int = 1) -> None:
        self.workers = max(1, int(workers))

    def map(self, fn: Callable[[Any], Any], items: Sequence[Any], *, cpus: float = 1.0,
            env: Mapping[str, str] | None = None, label: Callable[[Any], str] = str,
            on_done: Callable[[int, Any], None] | None = None,
            on_report: Callable[[int], None] | None = None) -> list:
        """``[fn(item) for item in items]``, in item order. ``cpus``: what one task needs (Ray schedules by it);
        ``env``: variables each worker process sets before running a task; ``label(item)``: how an error names
        the item (``scene 3``); ``on_done(index, result)`` as each item finishes (in any order); with
        ``on_report`` each task is called ``fn(item, progress=p)`` and ``on_report(n)`` receives its
        ``p.add(n)`` calls here, in this process. A task's UserError is re-raised (bad input:
        exit 2); another exception propagates (local) or is a :class:`TaskFailed` naming the item (Ray)."""
        raise NotImplementedError

    @property
    def runs_elsewhere(self) -> bool:
        """Whether every task runs in another process, so that several threads of this one may call :meth:`map`
        at once (their tasks share the workers)."""
        return True

    def check_shared(self, folder: Path, read_only: bool = False) -> None:
        """UserError unless the workers see ``folder`` as this process does (nothing to check locally)."""

    def close(self) -> None:
        """Release what the engine started."""

    def __enter__(self) -> Engine:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# ---------------------------------------------------------------------------------------------------- local
# A pool process's end of the driver's progress queue (set by _local_init): a multiprocessing queue reaches a pool
# worker only through the pool's start, never as a task's argument. Read by _pool_task alone.
_pool_queue = None


def _local_init(env: Mapping[str, str], queue) -> None:
    """A pool process's start: its thread counts, and the queue its tasks' progress goes into."""
    global _pool_queue
    os.environ.update(env)
    _pool_queue = queue


def _pool_task(fn: Callable[..., Any], item: Any, reports: bool) -> Any:
    """What a pool process runs for one item: ``fn(item)``, with a progress into the driver's queue if
    ``reports``."""
    return _call(fn, item, _pool_queue.put if reports else None)


class LocalEngine(Engine):
    """This machine: in process for one worker, or for one item (called from another thread, a kept pool's worker
    runs it), else a spawn pool of ``min(workers, items)`` processes. With ``keep_pool`` a pool (of ``workers``
    processes) per ``env`` outlives a :meth:`map` and serves the next ones with that ``env`` until :meth:`close`,
    so what a worker keeps between tasks (the evaluator's renderer and GT renders) serves every call of a command,
    and a command that alternates two kinds of task (tracker runs and their scoring) starts no process after the
    first of each."""

    name = "local"

    def __init__(self, workers: int = 1, keep_pool: bool = False) -> None:
        super().__init__(workers)
        self.keep_pool = keep_pool
        self._pools: dict[tuple, tuple] = {}  # sorted env items -> (pool, progress queue)
        self._lock = threading.Lock()

    @property
    def runs_elsewhere(self) -> bool:
        # called from a thread, a kept pool runs even a single item in a worker (see map)
        return self.workers > 1 and self.keep_pool

    def _open_pool(self, env: dict[str, str], n: int, with_queue: bool):
        import multiprocessing as mp

        ctx = mp.get_context("spawn")
        queue = ctx.Queue() if with_queue else None
        return ctx.Pool(n, initializer=_local_init, initargs=(env, queue)), queue

    def map(self, fn, items, *, cpus=1.0, env=None, label=str, on_done=None, on_report=None) -> list:
        items = list(items)
        results: list = [None] * len(items)
        # one item runs here, in the caller's thread, unless a thread other than the main one calls (threads of
        # a command share a kept pool's workers, never this process's renderers)
        in_thread = threading.current_thread() is not threading.main_thread()
        if self.workers <= 1 or (len(items) <= 1 and not (self.keep_pool and in_thread)):
            for i, item in enumerate(items):
                results[i] = _call(fn, item, on_report)
                if on_done is not None:
                    on_done(i, results[i])
            return results
        env = dict(env or {})
        key = tuple(sorted(env.items()))
        if self.keep_pool:
            with self._lock:  # threads of a command may share the engine
                if key not in self._pools:
                    self._pools[key] = self._open_pool(env, self.workers, True)
                pool, queue = self._pools[key]
        else:
            pool, queue = self._open_pool(env, min(self.workers, len(items)), on_report is not None)
        try:
            reports = on_report is not None
            pending = {i: pool.apply_async(_pool_task, (fn, item, reports)) for i, item in enumerate(items)}

            def drain() -> None:
                while queue is not None and not queue.empty():
                    n = queue.get()
                    if on_report is not None:
                        on_report(n)

            while pending:
                drain()
                for i in [i for i, r in pending.items() if r.ready()]:
                    results[i] = pending.pop(i).get()  # re-raises the worker's exception
                    if on_done is not None:
                        on_done(i, results[i])
                if pending:
                    time.sleep(0.05)
            drain()
        except BaseException:
            if self.keep_pool:  # tasks of this call may still run in it: the next call starts a clean pool
                self._close_pool(key)
            raise
        finally:
            if not self.keep_pool:
                pool.terminate()
                pool.join()
        return results

    def _close_pool(self, key: tuple) -> None:
        with self._lock:
            entry = self._pools.pop(key, None)
        if entry is not None:
            entry[0].terminate()
            entry[0].join()

    def close(self) -> None:
        for key in list(self._pools):
            self._close_pool(key)


# ------------------------------------------------------------------------------------------------------ ray
def _ray_task(fn, item, env: Mapping[str, str], sink):
    """What a Ray worker runs for one item: the worker's thread counts, then ``fn(item)``, with a progress into
    the driver's progress actor ``sink`` when there is one."""
    for k, v in env.items():
        os.environ[k] = v
    return _call(fn, item, None if sink is None else sink.add.remote)


def _probe_write(folder: str, name: str, token: str) -> str:
    """Write the probe file ``folder/name`` holding ``token`` (on a worker); returns the worker's node and pid."""
    import socket

    root = Path(folder)
    reroot = os.environ.get(_PROBE_REROOT_ENV)
    if reroot:  # tests: this worker's own disk
        root = Path(reroot) / str(os.getpid()) / root.relative_to(root.anchor)
        root.mkdir(parents=True, exist_ok=True)
    (root / name).write_text(token)
    return f"{socket.gethostname()} pid {os.getpid()}"


def _probe_read(path: str, size: int, digest: str) -> bool:
    """Whether the file ``path`` holds what the driver read there (on a worker)."""
    import hashlib

    p = Path(path)
    reroot = os.environ.get(_PROBE_REROOT_ENV)
    if reroot:
        p = Path(reroot) / str(os.getpid()) / p.relative_to(p.anchor)
    try:
        data = p.read_bytes()
    except OSError:
        return False
    return len(data) == size and hashlib.sha256(data).hexdigest() == digest


class _ProgressSink:
    """A Ray actor adding up the tasks' progress; the driver takes the sum every poll."""

    def __init__(self) -> None:
        self.n = 0

    def add(self, n: int) -> None:
        self.n += n

    def take(self) -> int:
        n, self.n = self.n, 0
        return n


def _ray_module():
    try:
        import ray
    except ImportError:
        raise UserError("--engine ray: Ray is not installed; install the extra: pip install 'temporal-pose[ray]' "
                        "(or pip install ray)") from None
    return ray


def _check_reachable(address: str) -> None:
    """UserError when nothing answers at a ``HOST:PORT`` address (Ray itself would retry for minutes)."""
    import socket

    if address == "auto" or "://" in address or ":" not in address:
        return
    host, _, port = address.rpartition(":")
    try:
        with socket.create_connection((host, int(port)), timeout=5):
            return
    except (OSError, ValueError) as exc:
        raise UserError(f"--address {address}: no Ray cluster answers there ({exc})") from None


class RayEngine(Engine):
    """One Ray task per item. ``address``: a cluster (``auto``: the one ``ray start`` made on this machine,
    ``ray://host:port``, ``host:port``); None starts a local instance of ``workers`` CPUs (stopped by
    :meth:`close`). When Ray is already initialised in this process (tests share one instance) it is used as is."""

    name = "ray"

    def __init__(self, workers: int = 1, address: str | None = None) -> None:
        super().__init__(workers)
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no usage report over the network
        ray = _ray_module()
        self._ray = ray
        self._started = False
        if not ray.is_initialized():
            kwargs: dict[str, Any] = dict(include_dashboard=False, logging_level=logging.WARNING,
                                          log_to_driver=True, configure_logging=True)
            if address is None:
                kwargs["num_cpus"] = self.workers
            else:
                _check_reachable(address)
            try:  # "local": a new instance, even where RAY_ADDRESS or a running cluster would be joined otherwise
                ray.init(address="local" if address is None else address, **kwargs)
            except (ConnectionError, ValueError, RuntimeError) as exc:
                raise UserError(f"--address {address}: cannot connect to a Ray cluster: {exc}") from None
            self._started = True
        self.workers = max(1, int(ray.cluster_resources().get("CPU", self.workers)))
        self._remote = ray.remote(_ray_task)

    def map(self, fn, items, *, cpus=1.0, env=None, label=str, on_done=None, on_report=None) -> list:
        ray = self._ray
        items = list(items)
        env = dict(env or {})
        sink = ray.remote(num_cpus=0)(_ProgressSink).remote() if on_report is not None else None
        fn_ref = ray.put(fn)  # once, not once per task
        task = self._remote.options(num_cpus=cpus, max_retries=MAX_RETRIES, retry_exceptions=False)
        refs = [task.remote(fn_ref, item, env, sink) for item in items]
        index = {ref: i for i, ref in enumerate(refs)}
        results: list = [None] * len(items)
        pending = list(refs)
        try:
            while pending:
                ready, pending = ray.wait(pending, num_returns=len(pending), timeout=0.1)
                if sink is not None:
                    on_report(ray.get(sink.take.remote()))
                for ref in ready:
                    i = index[ref]
                    results[i] = self._get(ref, label(items[i]))
                    if on_done is not None:
                        on_done(i, results[i])
            if sink is not None:
                on_report(ray.get(sink.take.remote()))
        except BaseException:
            for ref in pending:
                ray.cancel(ref, force=True)
            raise
        finally:
            if sink is not None:
                ray.kill(sink)
        return results

    def _get(self, ref, what: str):
        ray = self._ray
        try:
            return ray.get(ref)
        except ray.exceptions.RayTaskError as exc:
            cause = exc.cause
            if isinstance(cause, UserError):  # bad input, as the local engine reports it (exit 2)
                try:
                    err = type(cause)(f"{what}: {cause}")
                except Exception:
                    err = UserError(f"{what}: {cause}")
                raise err from None
            if isinstance(cause, OSError) and cause.filename is not None:  # the user's path, as locally
                raise OSError(cause.errno, f"{what}: {cause.strerror}", cause.filename) from None
            first = str(cause).strip().splitlines()[0] if str(cause).strip() else ""
            raise TaskFailed(f"{what} failed on a Ray worker: {type(cause).__name__}: {first}\n"
                             f"the worker's traceback:\n{exc}") from None
        except ray.exceptions.RayError as exc:  # the worker or its node died more than MAX_RETRIES times
            raise TaskFailed(f"{what} failed on Ray after {MAX_RETRIES} retries: {type(exc).__name__}: "
                             f"{str(exc).splitlines()[0] if str(exc) else ''}") from None

    def check_shared(self, folder: Path, read_only: bool = False) -> None:
        """A task writes ``FOLDER/.engine-probe-<uuid>`` and this process reads it (``read_only``: a task reads a
        file of the folder and compares it with what this process read). UserError when they do not agree."""
        ray = self._ray
        folder = Path(folder).resolve()
        why = (f"workers do not see {folder}: --engine ray needs a filesystem that every node mounts at the same "
               "path (NFS, Lustre, a mounted bucket)")
        if read_only:
            import hashlib

            sample = next((p for p in sorted(folder.iterdir()) if p.is_file()), None)
            if sample is None:
                return
            data = sample.read_bytes()
            ok = ray.get(ray.remote(_probe_read).options(num_cpus=0).remote(
                str(sample), len(data), hashlib.sha256(data).hexdigest()))
            if not ok:
                raise UserError(f"{why}: a worker does not read {sample.name} there as this machine does")
            return
        name = f"{PROBE_PREFIX}{uuid.uuid4().hex}"
        token = uuid.uuid4().hex
        probe = folder / name
        try:
            where = ray.get(ray.remote(_probe_write).options(num_cpus=0).remote(str(folder), name, token))
        except ray.exceptions.RayTaskError as exc:
            raise UserError(f"{why}: a worker could not write there ({type(exc.cause).__name__}: "
                            f"{exc.cause})") from None
        try:
            seen = probe.read_text() if probe.is_file() else None
        finally:
            probe.unlink(missing_ok=True)
        if seen != token:
            raise UserError(f"{why}: the probe file {name} a worker ({where}) wrote there is not here")

    def close(self) -> None:
        if self._started and self._ray.is_initialized():
            self._ray.shutdown()
        self._started = False


def make_engine(kind: str = "local", workers: int = 1, address: str | None = None) -> Engine:
    """The engine of ``--engine KIND`` (``local`` or ``ray``); UserError for another name, or for ``--address``
    without Ray."""
    if kind == "local":
        if address is not None:
            raise UserError("--address: only with --engine ray")
        return LocalEngine(workers, keep_pool=True)  # callers close it (the commands: `with`)
    if kind == "ray":
        return RayEngine(workers, address)
    raise UserError(f"--engine: unknown engine '{kind}' (choose from {', '.join(ENGINES)})")


def as_engine(workers: int | Engine) -> Engine:
    """``workers`` itself when it is an engine, else a :class:`LocalEngine` of that many processes (so that a
    function taking ``workers`` takes an engine too)."""
    return workers if isinstance(workers, Engine) else LocalEngine(int(workers))
