"""The online tracker for a control loop: GTSAM in a worker process, ``predict`` from shared memory.

``Tracker.predict`` takes no lock, but gtsam's Python bindings keep the GIL while GTSAM runs, so in one process a
1 kHz ``predict`` thread waits for ``update``'s GTSAM calls (milliseconds). :class:`RealtimeTracker` keeps the
same API and moves the :class:`~tracker.tracker.Tracker` into a worker process (``multiprocessing``, spawn
context). After each frame the worker publishes a snapshot of every track into shared memory; ``predict`` reads
the newest consistent snapshot and extrapolates it in the caller's process with
:func:`tracker.snapshot.predict_tracks`, the function ``Tracker.predict`` uses, so both give the same results
from the same state. ``predict`` never waits for the worker (see Consistency).

``update`` sends the frame and returns at once (tens of microseconds: pickling the detections); ``update(...,
wait=True)`` or :meth:`RealtimeTracker.sync` wait until the worker has processed everything sent so far. When
the worker falls more than ``max_pending`` frames behind, further frames are dropped (not queued) and counted in
``stats["dropped_updates_worker_behind"]``: a control loop wants fresh state, not a growing backlog.

Shared-memory layout (one block, native byte order, all fields 8 bytes)::

    control   int64[8]    magic, gen (newest published generation), processed (frames the worker finished),
                          worker_errors (frames whose update raised), capacity, ring size, worker pid, 0
    ring      float64[R, 3]  per processed frame k (slot k % R): worker time for the frame (s), time from the
                             caller's ``update`` to the snapshot being visible (s), the frame's t
    buffer 0  int64[4] (seq, n, gen, 0) + capacity records
    buffer 1  the same

A record (:func:`record_dtype`, all float64 or int64): track_id, obj_id, n_meas, flags (2 = passthrough
score), t, score, T_wo (4x4), cov (6x6), viewpoint (3: the batch's camera centre, NaN for none), then the motion
model's snapshot fields (``MotionModel.snapshot_fields``: none for constant pose; twist (6) and cov_twist (6x6)
for constant velocity; 824 bytes a record there).

Consistency (a seqlock on a double buffer, its sequence words behind a process-shared lock): generation g goes
to buffer ``g % 2``; the worker makes that buffer's ``seq`` odd (under the lock), writes ``n`` and the records
(no lock), then makes ``seq`` even again and sets ``gen = g`` (under the lock). A reader reads ``gen`` and that
buffer's ``seq`` under the lock (retry if odd), copies the records without it, and accepts the copy only when
``seq``, read again under the lock, is unchanged; otherwise it retries on the newest generation. numpy has no
memory barriers, and weakly ordered CPUs (ARM: Jetson and most robot computers) may make stores visible out of
program order; the lock (a POSIX semaphore: acquire and release are memory barriers) orders the record copy
against the sequence words on every CPU, so the scheme does not rely on x86's store order. The lock guards a
few integer loads and stores only, never the copy or the records' writing: the reader takes it with a
non-blocking try (``sem_trywait``: atomic instructions, no system call) and, on the rare
collision with the worker's own few stores, serves its previous snapshot and looks again at the next call. The
writer never waits for a copy (it reuses a buffer only one full generation later), and a reader only retries
when the worker published twice during one copy. Readers cache the parsed snapshot per generation, so most
``predict`` calls read one integer (an aligned 8-byte load, never torn; a stale value only delays the new
snapshot by a call). The latency ring and ``processed`` are written and read under the same lock.
"""

from __future__ import annotations

import contextlib
import logging
import math
import multiprocessing as mp
import os
import pickle
import queue
import signal
import threading
import time
import traceback
import weakref
from collections import Counter
from collections.abc import Iterator, Mapping, Sequence
from multiprocessing import shared_memory
from types import MappingProxyType

import numpy as np

from tracker.config import TrackerConfig
from tracker.inputs import update_args
from tracker.motion_models import motion_model
from tracker.snapshot import EMPTY_BATCH, SnapshotBatch, predict_tracks
from tracker.types import Detection, TrackState

log = logging.getLogger("tracker")

__all__ = ["RealtimeTracker", "WorkerDied", "record_dtype"]

_RECORD_FIELDS = [
    ("track_id", np.int64), ("obj_id", np.int64), ("n_meas", np.int64), ("flags", np.int64),
    ("t", np.float64), ("score", np.float64), ("T_wo", np.float64, (4, 4)), ("cov", np.float64, (6, 6)),
    ("viewpoint", np.float64, (3,)),  # the batch's (the same in every record; NaN for None)
]
_HAS_SCORE = 2  # flags bit (bit 1, "has twist", is gone: every record has its model's fields)


def record_dtype(config: TrackerConfig) -> np.dtype:
    """The shared-memory record of one track for ``config``'s motion model (see the module docstring)."""
    return np.dtype(_RECORD_FIELDS + [(name, np.float64, shape)
                                      for name, shape in motion_model(config.motion).snapshot_fields()])
_MAGIC = 0x54524B5348  # "TRKSH"
_CTRL = 8  # int64 control words
_BUF_HDR = 4  # int64 words before each buffer's records
RING = 4096
_C_MAGIC, _C_GEN, _C_PROCESSED, _C_ERRORS, _C_CAPACITY, _C_RING, _C_PID = range(7)
_WRITER_LOCK_TIMEOUT_S = 1.0  # readers hold the lock for a few loads: longer means one died inside it


class _LockAbandoned(RuntimeError):
    """The hand-off lock stayed taken (its holder, a reader in the caller's process, died inside it)."""


class WorkerDied(RuntimeError):
    """The tracker's worker process is gone (crashed, killed or closed)."""


class _Layout:
    """Numpy views of the shared block and the hand-off protocol (see the module docstring). ``lock``: a
    multiprocessing lock shared by the worker and the caller (its acquire and release are the barriers)."""

    def __init__(self, buf, capacity: int, dtype: np.dtype, lock, ring: int = RING):
        self.capacity, self.ring_size = capacity, ring
        self.motion_fields = tuple(n for n in dtype.names if n not in {f[0] for f in _RECORD_FIELDS})
        self.lock = lock
        off = 0
        self.ctrl = np.ndarray((_CTRL,), np.int64, buf, off)
        off += _CTRL * 8
        self.ring = np.ndarray((ring, 3), np.float64, buf, off)
        off += ring * 3 * 8
        self.hdr, self.recs = [], []
        for _ in range(2):
            self.hdr.append(np.ndarray((_BUF_HDR,), np.int64, buf, off))
            off += _BUF_HDR * 8
            self.recs.append(np.ndarray((capacity,), dtype, buf, off))
            off += capacity * dtype.itemsize

    @staticmethod
    def size(capacity: int, dtype: np.dtype, ring: int = RING) -> int:
        return (_CTRL + ring * 3 + 2 * _BUF_HDR) * 8 + 2 * capacity * dtype.itemsize

    # ----------------------------------------------------------------- writer (the worker)
    @contextlib.contextmanager
    def _writer_lock(self) -> Iterator[None]:
        if not self.lock.acquire(timeout=_WRITER_LOCK_TIMEOUT_S):
            raise _LockAbandoned("shared-memory hand-off lock abandoned")
        try:
            yield
        finally:
            self.lock.release()

    def publish(self, batch: SnapshotBatch) -> int:
        """Write ``batch`` as the next generation; returns how many tracks did not fit (0 unless over
        capacity). Raises ``_LockAbandoned`` when a reader died holding the lock."""
        g = int(self.ctrl[_C_GEN]) + 1  # only this process writes gen
        b = g % 2
        hdr, recs = self.hdr[b], self.recs[b]
        n = min(len(batch), self.capacity)
        with self._writer_lock():
            hdr[0] += 1  # odd: being written; the release orders it before the records' stores
        r = recs[:n]
        r["track_id"], r["obj_id"], r["n_meas"] = batch.track_id[:n], batch.obj_id[:n], batch.n_meas[:n]
        r["flags"] = batch.has_score[:n] * _HAS_SCORE
        r["t"], r["score"] = batch.t[:n], batch.score[:n]
        r["T_wo"], r["cov"] = batch.T_wo[:n], batch.cov[:n]
        r["viewpoint"] = np.nan if batch.viewpoint is None else batch.viewpoint
        if n:  # (the empty batch may lack the fields)
            for name in self.motion_fields:
                r[name] = batch.motion[name][:n]
        hdr[1] = n
        hdr[2] = g
        with self._writer_lock():  # the acquire orders the records' stores before these
            hdr[0] += 1  # even: complete
            self.ctrl[_C_GEN] = g
        return len(batch) - n

    def record_frame(self, processed: int, worker_s: float, visible_s: float, t: float) -> None:
        """Log one processed frame in the latency ring and count it (under the lock: ``update_latencies``
        must not see the count before the slot)."""
        with self._writer_lock():
            slot = self.ring[processed % self.ring_size]
            slot[0], slot[1], slot[2] = worker_s, visible_s, t
            self.ctrl[_C_PROCESSED] = processed + 1

    # ----------------------------------------------------------------- reader
    def read(self, tries: int = 100) -> tuple[int, np.ndarray] | None:
        """(generation, copy of its records) of the newest consistent snapshot, or None when the worker held
        the lock or every try was overwritten mid-copy (the caller then keeps its previous snapshot). Never
        blocks."""
        lock = self.lock
        for _ in range(tries):
            if not lock.acquire(False):
                return None
            try:
                g = int(self.ctrl[_C_GEN])
                b = g % 2
                hdr = self.hdr[b]
                s1, n, g_buf = int(hdr[0]), int(hdr[1]), int(hdr[2])
            finally:
                lock.release()
            if s1 & 1 or g_buf != g:  # being rewritten for generation g + 2: look again
                continue
            recs = self.recs[b][: max(0, min(n, self.capacity))].copy()
            if not lock.acquire(False):
                return None
            try:
                s2 = int(hdr[0])
            finally:
                lock.release()
            if s2 == s1:
                return g, recs
        return None

    def read_frames(self, since: int) -> tuple[int, np.ndarray]:
        """(frames processed, copy of the ring rows of frames ``since`` .. processed - 1, at most the ring's
        size): for ``update_latencies``, waiting briefly for the lock (no rows when a worker killed inside it
        never gives it back)."""
        if not self.lock.acquire(timeout=_WRITER_LOCK_TIMEOUT_S):
            return since, np.zeros((0, 3))
        try:
            done = int(self.ctrl[_C_PROCESSED])
            start = max(since, done - self.ring_size)
            return done, self.ring[np.arange(start, done) % self.ring_size].copy()
        finally:
            self.lock.release()


def _to_batch(recs: np.ndarray, motion_fields: Sequence[str]) -> SnapshotBatch:
    recs.setflags(write=False)  # the batch's arrays are read-only views of this private copy
    motion = MappingProxyType({name: recs[name] for name in motion_fields})
    view = recs["viewpoint"][0] if len(recs) and np.isfinite(recs["viewpoint"][0]).all() else None
    return SnapshotBatch(recs["track_id"], recs["obj_id"], recs["t"], recs["T_wo"], recs["cov"], motion,
                         recs["score"], (recs["flags"] & _HAS_SCORE) != 0, recs["n_meas"], view)


# --------------------------------------------------------------------- the worker process
def _worker_main(shm_name: str, capacity: int, lock, config: TrackerConfig, radius, cmd_q, reply,
                 log_level: int):
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle; it closes us
    logging.basicConfig(level=log_level, format="%(message)s")
    from tracker.tracker import Tracker  # gtsam is imported here only

    shm = shared_memory.SharedMemory(name=shm_name)
    lay = _Layout(shm.buf, capacity, record_dtype(config), lock)
    lay.ctrl[_C_PID] = os.getpid()
    parent = mp.parent_process()
    tracker = Tracker(config, radius)
    reply.send(("ready", os.getpid()))
    last = tracker.snapshot()
    processed = 0
    next_check = time.monotonic() + 0.25
    try:
        while True:
            now = time.monotonic()
            if now >= next_check:  # also while busy: a dead parent must not leave us running
                next_check = now + 0.25
                if parent is not None and not parent.is_alive():
                    break
            try:
                msg = cmd_q.get(timeout=0.25)
            except queue.Empty:
                continue
            kind = msg[0]
            if kind == "update":
                a = time.perf_counter()
                try:
                    t, T_wc, dets = pickle.loads(msg[1])
                    tracker.update(t, T_wc, dets)
                except Exception:  # noqa: BLE001 - never let one frame stop the worker
                    lay.ctrl[_C_ERRORS] += 1
                    log.error("tracker worker: update failed:\n%s", traceback.format_exc())
                snap = tracker.snapshot()
                try:
                    if snap is not last:
                        lost = lay.publish(snap)
                        if lost:
                            tracker.stats["dropped_tracks_over_shm_capacity"] += lost
                        last = snap
                    b = time.perf_counter()
                    lay.record_frame(processed, b - a, b - msg[2], msg[3])
                except _LockAbandoned:  # only a reader in the parent takes it: the parent died inside it
                    log.error("tracker worker: the shared-memory lock was abandoned; exiting")
                    break
                processed += 1
            elif kind == "sync":
                reply.send(("sync", msg[1], dict(tracker.stats), tracker.last_update_time))
            elif kind == "stop":
                break
    finally:
        lay = None  # drop the views before unmapping
        try:
            shm.close()
        except BufferError:
            pass


# --------------------------------------------------------------------- the caller's side
def _cleanup(proc, shm, cmd_q, reply) -> None:
    """Stop the worker and free the shared memory (also run by the finalizer at exit or garbage collection)."""
    try:
        if proc.is_alive():
            try:
                cmd_q.put(("stop",))
            except (OSError, ValueError):
                pass
            proc.join(2.0)
        if proc.is_alive():
            proc.terminate()
            proc.join(2.0)
        if proc.is_alive():
            proc.kill()
            proc.join(2.0)
    finally:
        cmd_q.cancel_join_thread()
        cmd_q.close()
        reply.close()
        try:
            shm.close()
        except BufferError:  # a predict in flight still holds a view; the mapping goes when it is released
            pass
        try:
            shm.unlink()
        except FileNotFoundError:
            pass


class RealtimeTracker:
    """``Tracker``'s online API with the factor graphs in a worker process and ``predict`` served from shared
    memory (see the module docstring).

    ``config`` / ``models_info`` / ``instances``: as for :class:`~tracker.tracker.Tracker`. ``max_pending``:
    frames the worker may be behind before ``update`` drops new ones. ``start_timeout``: seconds to wait for
    the worker to start (it imports gtsam; about a second). The constructor returns once the worker is ready.

    ``update`` raises :class:`WorkerDied` when the worker is gone; ``predict`` never raises for it and keeps
    extrapolating the last snapshot (check :attr:`alive`). Use as a context manager or call :meth:`close`; the
    worker also exits by itself within about 0.25 s when this process dies.

    The worker is started with multiprocessing's spawn context, which imports the main module again in the
    worker: a script creating a RealtimeTracker must do so under ``if __name__ == "__main__":``.
    """

    def __init__(self, config: TrackerConfig, models_info: Mapping[int, object] | None = None, *,
                 max_pending: int = 8, start_timeout: float = 60.0, instances: Mapping[int, int] | None = None):
        self.config = config
        self._instances = None if instances is None else {int(k): int(v) for k, v in instances.items()}
        self._radius: dict[int, float] | None = None
        if models_info is not None:
            self._radius = {int(k): float(getattr(v, "bounding_sphere_radius", v)) for k, v in models_info.items()}
        self.max_pending = int(max_pending)
        cap = config.tracks.max_tracks
        if config.method == "passthrough":
            cap = max(cap, config.tracks.max_detections_per_frame)
        self.capacity = max(1, int(cap))
        self._stats: Counter = Counter()
        self._worker_stats: Counter = Counter()
        self._t_last: float | None = None
        self._sent = 0
        self._lat_read = 0
        self._token = 0
        self._send_lock = threading.Lock()
        self._sync_lock = threading.Lock()
        self._closed = False
        self._cache: tuple[int, SnapshotBatch] = (0, EMPTY_BATCH)

        ctx = mp.get_context("spawn")
        dtype = record_dtype(config)
        self._shm = shared_memory.SharedMemory(create=True, size=_Layout.size(self.capacity, dtype))
        lock = ctx.Lock()  # the hand-off's memory barriers (see the module docstring)
        self._lay: _Layout | None = _Layout(self._shm.buf, self.capacity, dtype, lock)
        self._lay.ctrl[:] = 0
        self._lay.ctrl[_C_MAGIC], self._lay.ctrl[_C_CAPACITY], self._lay.ctrl[_C_RING] = _MAGIC, self.capacity, RING
        for h in self._lay.hdr:
            h[:] = 0
        self._cmd = ctx.Queue()
        self._reply, reply_w = ctx.Pipe(duplex=False)
        self._proc = ctx.Process(target=_worker_main, name="tracker-worker", daemon=True,
                                 args=(self._shm.name, self.capacity, lock, config, self._radius, self._cmd, reply_w,
                                       logging.getLogger().getEffectiveLevel()))
        self._finalizer = weakref.finalize(self, _cleanup, self._proc, self._shm, self._cmd, self._reply)
        try:
            self._proc.start()
            reply_w.close()
            if not self._reply.poll(start_timeout):
                raise WorkerDied(f"tracker worker did not start within {start_timeout} s")
            try:
                msg = self._reply.recv()
            except EOFError:
                raise WorkerDied("tracker worker failed to start (see its traceback above; a script that makes a "
                                 "RealtimeTracker at import time needs the `if __name__ == '__main__':` guard "
                                 "of spawn-context multiprocessing)") from None
        except BaseException:
            self.close()
            raise
        self.worker_pid: int = msg[1]

    # ----------------------------------------------------------------- state
    @property
    def alive(self) -> bool:
        """Whether the worker process is running (a system call: not for the 1 kHz loop)."""
        return not self._closed and self._proc.is_alive()

    @property
    def processed(self) -> int:
        """Frames the worker has finished (including rejected ones)."""
        lay = self._lay
        return int(lay.ctrl[_C_PROCESSED]) if lay is not None else self._sent

    @property
    def pending(self) -> int:
        """Frames sent but not yet processed by the worker."""
        return self._sent - self.processed

    @property
    def last_update_time(self) -> float | None:
        """``t`` of the newest frame :meth:`update` sent to the worker (which may still skip it as bad data,
        e.g. for its camera pose; a retry at the same ``t`` is then taken there)."""
        return self._t_last

    @property
    def n_tracks(self) -> int:
        return len(self.snapshot())

    @property
    def stats(self) -> Counter:
        """The worker's ``Tracker.stats`` as of the last :meth:`sync`, plus this side's counters:
        ``updates_sent``, ``dropped_updates_worker_behind``, ``rejected_frame_unpicklable`` and
        ``worker_errors`` (frames whose update raised in the worker; live)."""
        out = Counter(self._worker_stats)
        out.update(self._stats)
        lay = self._lay
        if lay is not None and lay.ctrl[_C_ERRORS]:
            out["worker_errors"] = int(lay.ctrl[_C_ERRORS])
        return out

    def _check(self) -> None:
        if self._closed:
            raise WorkerDied("RealtimeTracker is closed")
        if not self._proc.is_alive():
            raise WorkerDied(f"tracker worker died (exit code {self._proc.exitcode})")

    # ----------------------------------------------------------------- update
    def update(self, t: float, T_wc: np.ndarray, detections: Sequence[Detection] | Detection | None,
               wait: bool = False) -> bool:
        """Send one frame to the worker (see ``Tracker.update`` for the arguments and what is rejected there:
        the same contract; the programmer errors of ``tracker.inputs`` raise ``TypeError`` here, in the
        caller, before anything is sent). Returns at once unless ``wait``, then after the worker has processed
        it (and every earlier one). Returns False when the frame was dropped here: the worker is
        ``max_pending`` frames behind, or the frame cannot be pickled. Raises :class:`WorkerDied` when the
        worker is gone."""
        t_f, T_wc, dets = update_args(t, T_wc, detections)  # may raise TypeError: nothing sent or counted
        with self._send_lock:
            self._check()
            if self._sent - self.processed >= self.max_pending:
                self._stats["dropped_updates_worker_behind"] += 1
                return False
            try:
                payload = pickle.dumps((t_f, T_wc, dets), protocol=pickle.HIGHEST_PROTOCOL)
            except Exception:  # noqa: BLE001 - anything unpicklable is a bad frame, not a crash
                self._stats["rejected_frame_unpicklable"] += 1
                return False
            self._cmd.put(("update", payload, time.perf_counter(), t_f))
            self._sent += 1
            self._stats["updates_sent"] += 1
            if math.isfinite(t_f) and (self._t_last is None or t_f > self._t_last):
                self._t_last = t_f
        if wait:
            self.sync()
        return True

    def sync(self, timeout: float = 30.0) -> None:
        """Wait until the worker has processed every frame sent so far and fetch its ``stats``. Raises
        :class:`WorkerDied` if it dies meanwhile, ``TimeoutError`` after ``timeout`` seconds."""
        with self._sync_lock:
            self._check()
            self._token += 1
            token = self._token
            self._cmd.put(("sync", token))
            deadline = time.monotonic() + timeout
            while True:
                if self._reply.poll(0.05):
                    try:
                        msg = self._reply.recv()
                    except EOFError as exc:
                        raise WorkerDied(f"tracker worker died (exit code {self._proc.exitcode})") from exc
                    if msg[0] == "sync" and msg[1] == token:
                        self._worker_stats = Counter(msg[2])
                        return
                    continue
                if not self._proc.is_alive():
                    raise WorkerDied(f"tracker worker died (exit code {self._proc.exitcode})")
                if time.monotonic() > deadline:
                    raise TimeoutError(f"tracker worker did not catch up within {timeout} s")

    def update_latencies(self) -> np.ndarray:
        """(n, 3) array for the frames processed since the previous call: the worker's time per frame (s), the
        time from ``update`` to the snapshot being visible to ``predict`` (s), and the frame's ``t``. At most
        the last 4096 frames are kept."""
        lay = self._lay
        if lay is None:
            return np.zeros((0, 3))
        self._lat_read, rows = lay.read_frames(self._lat_read)
        return rows

    # ----------------------------------------------------------------- predict
    def snapshot(self) -> SnapshotBatch:
        """The newest consistent snapshot published by the worker (cached per generation; never blocks).
        ``.snapshots()`` gives one record per track."""
        gen, batch = self._cache  # one (generation, batch) pair: threads may call this concurrently
        lay = self._lay
        if lay is None or int(lay.ctrl[_C_GEN]) == gen:
            return batch
        got = lay.read()
        if got is None:
            return batch
        g, recs = got
        new = _to_batch(recs, lay.motion_fields)
        if g > self._cache[0]:
            self._cache = (g, new)
        return new

    def predict(self, t: float) -> list[TrackState]:
        """As ``Tracker.predict``, from the newest snapshot the worker published. Wait-free with respect to the
        worker: it neither waits for an update in progress (the hand-off lock is only ever tried, see the
        module docstring) nor holds the GIL of the process running GTSAM. After the worker has died or
        ``close``, it extrapolates the last snapshot it saw."""
        return predict_tracks(self.snapshot(), t, self.config, self._radius, self._instances)

    # ----------------------------------------------------------------- shutdown
    def close(self) -> None:
        """Stop the worker and free the shared memory. Idempotent. ``predict`` keeps working on the last
        snapshot; ``update`` and ``sync`` raise :class:`WorkerDied`."""
        if self._closed:
            return
        if self._lay is not None:
            try:
                self.snapshot()
            finally:
                self._closed = True
                self._lay = None  # predict now only uses the cached snapshot
        self._closed = True
        self._finalizer()

    def __enter__(self) -> RealtimeTracker:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
