"""Work in child processes that may crash, hang or be interrupted, and never outlive us.

An FMU is untrusted code: it may segfault, call ``_exit`` or never return. fmi-pd therefore
runs each FMU run in a child process (:func:`run_in_children`): a crash ends only that child,
a hang ends at its time limit, and the parent gets an :class:`Exit` for every job, whatever
became of it. Children come from a fork server (``multiprocessing``'s ``forkserver``, with
fmi-pd imported once), so starting one costs milliseconds and is safe from a threaded parent.

Every child is ended on every exit path of the parent: when a job is done, when its time is
up (killed), and when the parent is interrupted (SIGINT or SIGTERM: every child is killed and
waited for, then :class:`Interrupted` carries the exits so far). Children ignore SIGINT, so
Ctrl-C reaches the parent only.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import time
from dataclasses import dataclass
from multiprocessing.connection import wait
from typing import Any, Callable, Sequence

from fmi_pd.errors import FmiPdError

__all__ = ["Exit", "Interrupted", "run_in_children", "prepare", "signal_name",
           "terminate_on_sigterm", "kill_tree"]

#: Modules the fork server imports once, so that children start with them loaded.
PRELOAD = ["fmi_pd.scenario.runs"]

_context: Any = None

#: Seconds between two looks at a `stop` event of :func:`run_in_children`.
_STOP_POLL = 0.1


def prepare() -> None:
    """Start the fork server now (once), e.g. before threads call :func:`run_in_children`."""
    if _fork_context().get_start_method() == "forkserver":
        from multiprocessing import forkserver
        forkserver.ensure_running()


def _fork_context() -> Any:
    global _context
    if _context is None:
        method = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() \
            else "spawn"
        _context = multiprocessing.get_context(method)
        if method == "forkserver":
            _context.set_forkserver_preload(PRELOAD)
    return _context


def signal_name(number: int) -> str:
    """``SIGSEGV`` for 11, and so on (the number if it has no name)."""
    try:
        return signal.Signals(number).name
    except ValueError:
        return f"signal {number}"


@dataclass(frozen=True)
class Exit:
    """How one job ended.

    Attributes
    ----------
    kind : {"returned", "raised", "died", "timed out", "interrupted"}
        The job's function returned (:attr:`value`), raised (:attr:`value` is the
        exception's one-line text), its process died (by a signal or an exit code), its
        time limit expired (killed), or the parent was interrupted before it finished.
    value : object
        What the function returned, or the error's text.
    status : str
        ``"SIGSEGV"``, ``"exit code 3"``, ... for a process that died.
    seconds : float
        Wall time of the job.
    exit_code : int
        For ``"raised"``: the command line's exit code of the error's class (2 for bad
        input, 1 otherwise).
    """

    kind: str
    value: Any = None
    status: str = ""
    seconds: float = 0.0
    exit_code: int = 0

    def error(self, what: str) -> FmiPdError:
        """This exit, not ``"returned"``, as an error of its class about `what`."""
        if self.kind == "raised":
            error = FmiPdError(self.value)
            error.exit_code = self.exit_code
            return error
        if self.kind == "died":
            return FmiPdError(f"{what}: its process died ({self.status})")
        return FmiPdError(f"{what}: {self.kind} {self.status}".rstrip())

    @property
    def ok(self) -> bool:
        return self.kind == "returned"


class Interrupted(KeyboardInterrupt):
    """The parent was interrupted; :attr:`exits` holds every job's exit (unfinished ones are
    ``"interrupted"``)."""

    def __init__(self, exits: list[Exit]) -> None:
        super().__init__("interrupted")
        self.exits = exits


def _child(function: Callable, args: tuple, connection: Any, environment: dict,
           folder: str) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _die_with_parent()
    try:  # the parent's environment and folder now, not the fork server's from its start
        os.environ.clear()
        os.environ.update(environment)
        os.chdir(folder)
        outcome = ("returned", function(*args))
    except BaseException as exc:  # noqa: BLE001 - everything goes back as a verdict
        text = str(exc) if isinstance(exc, FmiPdError) else f"{type(exc).__name__}: {exc}"
        code = exc.exit_code if isinstance(exc, FmiPdError) else 1
        outcome = ("raised", " ".join(text.split()), code)
    try:
        try:
            connection.send(outcome)
        except Exception as exc:  # noqa: BLE001 - a result that does not pickle
            connection.send(("raised", f"the child's result could not be sent back: {exc}", 1))
    finally:
        connection.close()


def _die_with_parent() -> None:
    """Kill this child as soon as the process that started it is gone, even while it is
    stuck in an FMU's C code (the watching thread runs while ctypes has released the GIL).

    A child's parent is the fork server, not the process that asked for it, so
    ``PR_SET_PDEATHSIG`` cannot do this; :func:`multiprocessing.parent_process`'s sentinel
    is the pipe from the asking process and ends when that process does. Without this, a
    run of a Dask worker that is itself killed would go on, orphaned, until its FMU returns.
    """
    parent = multiprocessing.parent_process()
    if parent is None or parent.sentinel is None:
        return

    def watch() -> None:
        wait([parent.sentinel])
        os.kill(os.getpid(), signal.SIGKILL)

    threading.Thread(target=watch, name="fmi-pd parent watch", daemon=True).start()


def kill_tree(pid: int, from_level: int = 0) -> None:
    """SIGKILL the processes of the tree below `pid` from `from_level` down: 0 is `pid`
    itself, 1 its children, 2 their children, ... (Linux: read from ``/proc``; elsewhere
    `pid` alone, at level 0). A fork server outlives the process that started it while its
    children run (each holds its liveness pipe), so ending a process whose children may be
    busy in an FMU means ending them too."""
    parents: dict[int, list[int]] = {}
    try:
        for entry in os.listdir("/proc"):
            if entry.isdigit():
                try:
                    with open(f"/proc/{entry}/stat") as stream:
                        parent = int(stream.read().rsplit(")", 1)[1].split()[1])
                except (OSError, IndexError, ValueError):
                    continue
                parents.setdefault(parent, []).append(int(entry))
    except OSError:
        pass
    tree, todo = [], [(pid, 0)]
    while todo:
        current, level = todo.pop()
        tree.append((current, level))
        todo += [(child, level + 1) for child in parents.get(current, [])]
    for member, level in reversed(tree):  # the leaves first: none is left to be re-parented
        if level >= from_level:
            try:
                os.kill(member, signal.SIGKILL)
            except OSError:
                pass


def _end(process: Any) -> None:
    """Wait for `process` to exit (it is about to), killing it if it does not."""
    process.join(2.0)
    if process.is_alive():
        process.kill()
        process.join()


def run_in_children(function: Callable, jobs: Sequence[tuple], *, workers: int = 1,
                    timeout: float | None = None,
                    done: Callable[[int, Exit], None] | None = None,
                    stop: threading.Event | None = None) -> list[Exit]:
    """Run ``function(*args)`` for every `args` in `jobs`, each in a child process of its
    own, at most `workers` at a time.

    Parameters
    ----------
    function : callable
        Picklable (a module-level function); its arguments and result too.
    jobs : sequence of tuple
        The arguments of each call.
    workers : int
        Children at a time.
    timeout : float, optional
        Wall-clock limit of each job in seconds; an expired child is killed.
    done : callable, optional
        ``done(index, exit)`` as each job ends (in the order they end).
    stop : threading.Event, optional
        Set by another thread to stop as SIGINT does (a caller that runs this in worker
        threads: only the main thread receives the signal).

    Returns
    -------
    list of Exit
        One per job, in the order of `jobs`.

    Raises
    ------
    Interrupted
        On SIGINT (or SIGTERM with :func:`terminate_on_sigterm`), or when `stop` is set:
        every child has been killed and waited for; the exception holds the exits.
    """
    context = _fork_context()
    exits: list[Exit | None] = [None] * len(jobs)
    pending = list(range(len(jobs)))[::-1]
    running: dict[Any, _Job] = {}  # by the process's sentinel

    def finish(sentinel: Any, outcome: Exit) -> None:
        job = running.pop(sentinel)
        if job.process.is_alive():
            job.process.kill()
        job.process.join()
        job.connection.close()
        exits[job.index] = outcome
        if done is not None:
            done(job.index, outcome)

    try:
        while pending or running:
            if stop is not None and stop.is_set():
                raise KeyboardInterrupt
            while pending and len(running) < max(1, workers):
                index = pending.pop()
                receive, send = context.Pipe(duplex=False)
                process = context.Process(
                    target=_child, args=(function, jobs[index], send, dict(os.environ),
                                         os.getcwd()), daemon=True)
                process.start()
                send.close()
                running[process.sentinel] = _Job(index, process, receive, time.monotonic())
            listening = {job.connection: s for s, job in running.items() if job.listening}
            limit = None
            if timeout is not None:  # at most a day per wait: the OS's limit is below a float's
                limit = min(86400.0, max(0.0, min(j.start + timeout for j in running.values())
                                         - time.monotonic()))
            if stop is not None:  # look at it a few times a second
                limit = _STOP_POLL if limit is None else min(limit, _STOP_POLL)
            for item in wait([*running, *listening], timeout=limit):
                if item in listening:  # a result, or the end of the pipe
                    if listening[item] not in running:  # its process ended just before
                        continue
                    job = running[listening[item]]
                    try:
                        job.message = item.recv()
                    except (EOFError, OSError):
                        pass
                    job.listening = False
                elif item in running:  # the process ended
                    job = running[item]
                    if job.listening and job.connection.poll():
                        try:
                            job.message = job.connection.recv()
                        except (EOFError, OSError):
                            pass
                    job.process.join()
                    seconds = time.monotonic() - job.start
                    if job.message is not None:
                        kind, value, *code = job.message
                        finish(item, Exit(kind, value, seconds=seconds,
                                          exit_code=code[0] if code else 0))
                    else:
                        code = job.process.exitcode
                        status = signal_name(-code) if code is not None and code < 0 else \
                            f"exit code {code}"
                        finish(item, Exit("died", None, status, seconds))
            if timeout is not None:
                now = time.monotonic()
                for sentinel, job in list(running.items()):
                    if now - job.start >= timeout:
                        finish(sentinel, Exit("timed out", None, f"after {timeout:g} s",
                                              now - job.start))
    except KeyboardInterrupt:
        for sentinel, job in list(running.items()):
            finish(sentinel, Exit("interrupted", None, "", time.monotonic() - job.start))
        raise Interrupted([e if e is not None else Exit("interrupted") for e in exits]) \
            from None
    return [e for e in exits if e is not None]


@dataclass
class _Job:
    index: int
    process: Any
    connection: Any
    start: float
    message: Any = None
    listening: bool = True


def terminate_on_sigterm() -> None:
    """Make SIGTERM interrupt this process as SIGINT does (a ``KeyboardInterrupt``)."""
    def handler(number: int, frame: Any) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, handler)
