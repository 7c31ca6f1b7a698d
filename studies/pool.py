"""A pool of local worker processes that survives the death of any one of them.

``concurrent.futures.ProcessPoolExecutor`` marks the whole pool broken when one worker
dies: every case still queued then fails, including cases that never started.  And its
workers outlive a parent killed with SIGKILL, finish their case and block forever on a
pipe nobody reads.  This pool differs on both counts:

* each worker has its own pipe and is given one task at a time, so a worker that dies
  takes only the task it held (reported as :class:`WorkerLost`, with the signal or exit
  code); a fresh worker replaces it for the remaining tasks;
* each worker dies with its parent: ``prctl(PR_SET_PDEATHSIG, SIGKILL)`` on Linux (the
  kernel kills it the moment the parent goes, whatever the worker is doing), and a thread
  that polls the parent's pid elsewhere; a worker that finds itself orphaned at start-up
  exits at once;
* workers ignore SIGINT: a Ctrl-C reaches the whole process group, and it is the parent
  that decides what happens (:meth:`LocalPool.shutdown` stops them with SIGTERM, then
  SIGKILL after a grace period).

Processes are started with ``spawn``, not ``fork``: the parent may hold threads (tqdm's
monitor, a Dask client, Numba's threading layer), and a fork of a threaded process can
deadlock.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import multiprocessing.connection
import os
import pickle
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from typing import Any

__all__ = ["LocalPool", "TaskFuture", "WorkerLost"]

# Seconds a worker is given to stop after SIGTERM before it is killed (SIGKILL): a run
# that handles SIGTERM marks its file in well under a second.
STOP_GRACE = 10.0


class WorkerLost(RuntimeError):
    """The worker process running a task died before it returned (killed, crashed)."""


def _describe_exit(code: int | None) -> str:
    if code is None:
        return "still running"
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exited with code {code}"


# --------------------------------------------------------------------------- the worker


def _die_with_parent(parent: int) -> None:
    """Make this process die when ``parent`` does (see the module docstring)."""
    armed = False
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            PR_SET_PDEATHSIG = 1
            armed = libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0
        except (OSError, AttributeError):
            armed = False
    if os.getppid() != parent:  # the parent died before the death signal was armed
        os._exit(1)
    if not armed:

        def watch() -> None:
            while os.getppid() == parent:
                time.sleep(1.0)
            os._exit(1)

        threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def _portable(exc: BaseException) -> BaseException:
    """The exception itself if it pickles, else a RuntimeError with its text."""
    try:
        pickle.loads(pickle.dumps(exc))
        return exc
    except Exception:
        return RuntimeError(f"{type(exc).__name__}: {exc}")


def _worker(conn: multiprocessing.connection.Connection, parent: int) -> None:
    """Worker loop: receive ``(fn, args, kwargs)``, send back ``(ok, value or error)``;
    ``None`` ends it."""
    _die_with_parent(parent)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):
            return
        if task is None:
            return
        fn, args, kwargs = task
        stop = False
        try:
            reply = (True, fn(*args, **kwargs))
        except BaseException as exc:  # noqa: BLE001 - any error goes back to the parent
            reply = (False, _portable(exc))
            # a signal (a run's own SIGTERM handling raises a KeyboardInterrupt) ends the
            # worker: the parent is stopping the pool
            stop = isinstance(exc, KeyboardInterrupt | SystemExit)
        try:
            conn.send(reply)
        except (OSError, pickle.PicklingError, TypeError) as exc:
            conn.send((False, RuntimeError(f"result could not be sent back: {exc}")))
        if stop:
            return


# --------------------------------------------------------------------------- the parent


class TaskFuture:
    """The result of one task: ``result()`` returns it or raises the task's error."""

    def __init__(self, fn: Callable[..., Any], args: tuple, kwargs: dict) -> None:
        self.task = (fn, args, kwargs)
        self._done = False
        self._ok = False
        self._value: Any = None
        self.pid: int | None = None  # of the worker that ran (or runs) it

    def done(self) -> bool:
        return self._done

    def running(self) -> bool:
        return self.pid is not None and not self._done

    def _finish(self, ok: bool, value: Any) -> None:
        self._done, self._ok, self._value = True, ok, value

    def result(self) -> Any:
        if not self._done:
            raise RuntimeError("the task has not finished")
        if not self._ok:
            raise self._value
        return self._value


class _Slot:
    def __init__(self, ctx: Any) -> None:
        parent_end, child_end = ctx.Pipe(duplex=True)
        self.conn = parent_end
        self.proc = ctx.Process(target=_worker, args=(child_end, os.getpid()), daemon=True)
        self.proc.start()
        child_end.close()
        self.task: TaskFuture | None = None


class LocalPool:
    """``workers`` processes, one task each at a time; see the module docstring.

    ``submit`` queues a task; ``as_completed`` runs the queue and yields each future
    when it is done (in completion order); ``shutdown`` stops every worker.
    """

    def __init__(self, workers: int) -> None:
        if workers < 1:
            raise ValueError(f"workers = {workers!r}: must be >= 1")
        self.workers = workers
        self._ctx = multiprocessing.get_context("spawn")
        self._queue: deque[TaskFuture] = deque()
        self._slots: list[_Slot] = []

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> TaskFuture:
        fut = TaskFuture(fn, args, kwargs)
        self._queue.append(fut)
        return fut

    def _give(self, slot: _Slot, fut: TaskFuture) -> bool:
        try:
            slot.conn.send(fut.task)
        except (OSError, EOFError):  # the worker died while idle
            return False
        slot.task, fut.pid = fut, slot.proc.pid
        return True

    def _fill(self) -> None:
        """Give queued tasks to idle workers, starting workers up to ``workers``."""
        for slot in self._slots:
            if slot.task is None and self._queue and slot.proc.is_alive():
                fut = self._queue.popleft()
                if not self._give(slot, fut):
                    self._queue.appendleft(fut)
        self._slots = [s for s in self._slots if s.proc.is_alive() or s.task is not None]
        while self._queue and len(self._slots) < self.workers:
            slot = _Slot(self._ctx)
            self._slots.append(slot)
            fut = self._queue.popleft()
            if not self._give(slot, fut):
                self._queue.appendleft(fut)

    def _reap(self, slot: _Slot) -> TaskFuture | None:
        """Collect the reply of ``slot`` or notice that its worker died."""
        fut = slot.task
        try:
            if slot.conn.poll():
                ok, value = slot.conn.recv()
                slot.task = None
                if fut is not None:
                    fut._finish(ok, value)
                return fut
        except (EOFError, OSError):
            pass
        if slot.proc.is_alive():
            return None
        slot.proc.join()
        slot.task = None
        with contextlib.suppress(OSError):
            slot.conn.close()
        self._slots.remove(slot)
        if fut is not None:
            fut._finish(
                False,
                WorkerLost(
                    f"worker process {slot.proc.pid} {_describe_exit(slot.proc.exitcode)}"
                    " while running this case"
                ),
            )
        return fut

    def as_completed(self, futures: Iterable[TaskFuture]) -> Iterator[TaskFuture]:
        wanted = set(futures)
        for f in [f for f in wanted if f.done()]:
            wanted.discard(f)
            yield f
        while wanted:
            self._fill()
            busy = [s for s in self._slots if s.task is not None]
            if not busy:
                raise RuntimeError("tasks left but no worker holds one (not submitted here?)")
            ready = multiprocessing.connection.wait(
                [s.conn for s in busy] + [s.proc.sentinel for s in busy], timeout=1.0
            )
            for slot in [s for s in busy if s.conn in ready or s.proc.sentinel in ready]:
                fut = self._reap(slot)
                if fut is not None and fut in wanted:
                    wanted.discard(fut)
                    yield fut

    def running(self) -> list[TaskFuture]:
        """Tasks a worker holds now."""
        return [s.task for s in self._slots if s.task is not None]

    def shutdown(self, cancel: bool = False, grace: float = STOP_GRACE) -> None:
        """Stop the workers.  ``cancel``: drop queued tasks and stop running ones
        (SIGTERM, then SIGKILL after ``grace`` seconds); else wait for them."""
        if cancel:
            self._queue.clear()
        else:
            for _ in self.as_completed(self.running()):
                pass
        for slot in self._slots:
            if slot.task is None:
                with contextlib.suppress(OSError, EOFError):
                    slot.conn.send(None)
            elif slot.proc.is_alive():
                with contextlib.suppress(OSError):
                    slot.proc.terminate()
        deadline = time.monotonic() + grace
        for slot in self._slots:
            slot.proc.join(max(0.0, deadline - time.monotonic()))
            if slot.proc.is_alive():
                slot.proc.kill()
                slot.proc.join()
            with contextlib.suppress(OSError):
                slot.conn.close()
        self._slots = []

    def __enter__(self) -> LocalPool:
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        self.shutdown(cancel=exc is not None)
