"""Worker processes for sweeps and studies: spawned Pythons that import the harness, not an FMU's copy.

A process that has loaded one of our FMUs in-process has that FMU's ``resources/`` folder at the front of
``sys.path`` (pythonfmu puts it there on every instantiation, docs/pythonfmu-quirks.md Q10). ``spawn`` hands the
parent's ``sys.path`` to each worker, so ``import fmus`` there would find the FMU's bundled copy of the
package (slaves and runtime only: no ``fmus.catalog``) before the installed one, and every run would end
in ``ModuleNotFoundError``. :func:`process_pool` starts workers that drop such folders first.

:class:`WorkerPool` (what sweeps use) is a supervised pool of such workers: one that dies fails only its
own task, a stop cancels the queue at once, and workers end when their parent does.
"""
from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import sys
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing.connection import wait

__all__ = ["process_pool", "drop_fmu_resource_paths", "WorkerPool"]


def _is_fmu_resources(entry: str) -> bool:
    """An extracted FMU's resources/ folder: named resources, beside a modelDescription.xml."""
    path = os.path.abspath(entry or os.curdir)
    return (os.path.basename(path) == "resources"
            and os.path.isfile(os.path.join(os.path.dirname(path), "modelDescription.xml")))


def drop_fmu_resource_paths() -> list[str]:
    """Remove FMU resources/ folders from ``sys.path`` and forget modules imported from them; returns the
    removed entries."""
    removed = [p for p in sys.path if _is_fmu_resources(p)]
    if not removed:
        return []
    sys.path[:] = [p for p in sys.path if p not in removed]
    roots = [os.path.abspath(p) + os.sep for p in removed]
    for name, module in list(sys.modules.items()):
        where = getattr(module, "__file__", None) or ""
        if any(os.path.abspath(where).startswith(r) for r in roots):
            del sys.modules[name]
    return removed


def process_pool(jobs: int) -> ProcessPoolExecutor:
    """``jobs`` spawned worker processes (fresh Pythons: FMU instances never share a process's state) whose
    imports resolve to the installed packages."""
    return ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn"),
                               initializer=drop_fmu_resource_paths)


# ------------------------------------------------------------------------------------------------
# supervised workers: a dead worker is one failed task, a stop cancels the queue, no orphans
# ------------------------------------------------------------------------------------------------
PR_SET_PDEATHSIG = 1  # linux/prctl.h


def _die_with_parent(parent_pid: int) -> None:
    """Make this worker get SIGTERM (once) when its parent dies: prctl(PR_SET_PDEATHSIG) on Linux, else a
    thread that watches the parent pid. A parent that died before the prctl is caught by a check after it."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            if libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0) == 0:
                if os.getppid() != parent_pid:
                    os.kill(os.getpid(), signal.SIGTERM)
                return
        except (OSError, AttributeError):
            pass

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(0.5)
        os.kill(os.getpid(), signal.SIGTERM)

    threading.Thread(target=watch, name="flexarm-parent-watch", daemon=True).start()


_BUSY = False  # a task is running in this worker


def _on_signal(signum, frame):
    """A worker's handler of SIGINT, SIGTERM, SIGHUP outside its runs: an idle worker ends; a busy one goes
    on (its run took the first signal as a stop request and is writing its files; the parent repeats its
    SIGTERM until the run ends, and kills a worker that does not end after the grace period)."""
    from harness.engine.signals import Terminated

    if not _BUSY:
        raise Terminated(signum)


def _worker_main(conn, parent_pid: int) -> None:
    """A worker: tasks ``(index, function, argument)`` in, ``(index, kind, value)`` out; None ends it."""
    global _BUSY
    drop_fmu_resource_paths()
    _die_with_parent(parent_pid)
    for s in (signal.SIGINT, signal.SIGTERM, getattr(signal, "SIGHUP", None)):
        if s is not None:
            signal.signal(s, _on_signal)
    try:
        while True:
            task = conn.recv()
            if task is None:
                return
            index, fn, arg = task
            _BUSY = True
            try:
                result = (index, "ok", fn(arg))
            except KeyboardInterrupt as exc:
                result = (index, "interrupted", f"{type(exc).__name__}: {exc}")
            except BaseException as exc:  # noqa: BLE001  (the parent reports it as the task's failure)
                result = (index, "raised", f"{type(exc).__name__}: {exc}")
            finally:
                _BUSY = False
            conn.send(result)
    except (KeyboardInterrupt, EOFError, OSError):  # told to stop while idle, or the parent is gone
        return


def _exit_text(code: int | None) -> str:
    if code is not None and code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"


class _Worker:
    def __init__(self, ctx) -> None:
        self.conn, child = ctx.Pipe()
        self.process = ctx.Process(target=_worker_main, args=(child, os.getpid()), daemon=True,
                                   name="flexarm-worker")
        self.process.start()
        child.close()
        self.task: int | None = None
        self.stopping = False


class WorkerPool:
    """``jobs`` spawned worker processes, supervised (a stand-in for ProcessPoolExecutor that survives its
    workers):

    - a worker that dies (SIGKILL, the OOM killer, a segfault in an FMU) fails its task only: the task is
      reported as ``("died", "worker process died (killed by SIGKILL) ...")``, a new worker takes its place
      and the other tasks go on;
    - ``stop`` (a :class:`~harness.engine.signals.StopRequest`, set by a signal handler) cancels every task
      not started at once and sends SIGTERM to the workers running one (again every 2 s: a worker takes
      only the first, as a stop request of its run), so each stops at its next communication step and
      reports its run interrupted (SIGKILL after ``grace`` seconds);
    - workers get SIGTERM when the parent dies (``prctl(PR_SET_PDEATHSIG)`` on Linux, and a thread watching
      the parent's pid), so none is left orphaned.

    Results come back as they finish: :meth:`run` yields ``(index, kind, value)`` with kind ``ok`` (value:
    what ``fn`` returned), ``raised`` / ``interrupted`` (the exception's text) or ``died``.
    """

    def __init__(self, jobs: int, grace: float = 60.0):
        self.ctx = multiprocessing.get_context("spawn")
        self.jobs, self.grace = int(jobs), float(grace)
        self.workers: list[_Worker] = []

    def run(self, fn, tasks: list, stop=None):
        queue = list(range(len(tasks)))
        pending: set[int] = set()
        deadline, resend = None, 0.0
        try:
            while queue or pending:
                stopping = stop is not None and stop.is_set()
                if stopping:
                    queue.clear()
                    now = time.monotonic()
                    if deadline is None:
                        deadline = now + self.grace
                    if now > deadline:
                        for w in self.workers:
                            if w.task is not None:
                                self._signal(w, signal.SIGKILL)
                    elif now >= resend:  # a worker between tasks' setup and its run ignores it: say it again
                        resend = now + 2.0
                        for w in self.workers:
                            if w.task is not None:
                                self._signal(w, signal.SIGTERM)
                while queue and not stopping:
                    w = self._idle()
                    if w is None:
                        break
                    i = queue.pop(0)
                    w.task = i
                    pending.add(i)
                    try:
                        w.conn.send((i, fn, tasks[i]))
                    except OSError:  # died before it took the task: its sentinel reports it below
                        pass
                busy = [w for w in self.workers if w.task is not None]
                if not busy:
                    continue
                ready = wait([w.conn for w in busy] + [w.process.sentinel for w in busy], timeout=0.2)
                for w in busy:
                    result = None
                    if w.conn in ready or w.conn.poll():
                        try:
                            result = w.conn.recv()
                        except (EOFError, OSError):
                            result = None
                    if result is not None:
                        pending.discard(w.task)
                        w.task = None
                        yield result
                    elif w.process.sentinel in ready or not w.process.is_alive():
                        w.process.join(1)
                        i, w.task = w.task, None
                        pending.discard(i)
                        self.workers.remove(w)
                        kind = "interrupted" if stopping else "died"
                        yield i, kind, (f"worker process {w.process.pid} died ({_exit_text(w.process.exitcode)}) "
                                        "while running this task")
        finally:
            self.close()

    def _idle(self) -> _Worker | None:
        for w in self.workers:
            if w.task is None and w.process.is_alive():
                return w
        self.workers = [w for w in self.workers if w.task is not None or w.process.is_alive()]
        if len(self.workers) < self.jobs:
            w = _Worker(self.ctx)
            self.workers.append(w)
            return w
        return None

    @staticmethod
    def _signal(w: _Worker, signum: int) -> None:
        try:
            os.kill(w.process.pid, signum)  # our own child, by its pid
        except (ProcessLookupError, TypeError):
            pass

    def close(self) -> None:
        """End every worker: idle ones are told to exit, then any still alive after a moment is terminated."""
        for w in self.workers:
            with contextlib.suppress(OSError):
                w.conn.send(None)
        for w in self.workers:
            w.process.join(5)
            if w.process.is_alive():
                w.process.terminate()
                w.process.join(5)
            if w.process.is_alive():
                w.process.kill()
                w.process.join(5)
            with contextlib.suppress(OSError):
                w.conn.close()
        self.workers = []
