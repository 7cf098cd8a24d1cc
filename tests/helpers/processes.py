"""``fmi-pd`` in a process of its own, and the processes it leaves (read from ``/proc``)."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Iterator

__all__ = ["fmi_pd", "session_processes", "no_process_left", "run_processes", "with_thread_named",
           "peak_rss"]


def _default_sigint() -> None:
    """SIGINT as a terminal gives it, whatever this process inherited: a test runner started
    in the background by a shell without job control ignores SIGINT, and an ignored signal
    stays ignored across exec (Python then installs no handler for it)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@contextlib.contextmanager
def fmi_pd(args: list[str], folder: Path) -> Iterator[subprocess.Popen]:
    """``fmi-pd ARGS`` started in `folder`, in a new session (its id is the process's pid),
    with an empty TMPDIR of its own, ``folder / "tmp"``, so that its temporary folders show,
    and SIGINT's default disposition (:func:`_default_sigint`).
    On leaving, whatever the test's outcome, every process left in the session is killed:
    a failing test leaves nothing running."""
    (folder / "tmp").mkdir(exist_ok=True)
    env = {**os.environ, "TMPDIR": str(folder / "tmp")}
    process = subprocess.Popen([sys.executable, "-m", "fmi_pd.cli", *args], cwd=folder,
                               env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True, start_new_session=True, preexec_fn=_default_sigint)
    try:
        yield process
    finally:
        for pid, _, _ in session_processes(process.pid):
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:  # it ended meanwhile
                pass
        process.communicate()


def session_processes(sid: int) -> list[tuple[int, int, str]]:
    """The live (not zombie) processes of session `sid`: (pid, parent pid, command line)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            command = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:  # it ended meanwhile
            continue
        if int(fields[3]) == sid and fields[0] != "Z":
            found.append((int(entry.name), int(fields[1]), command))
    return found


def no_process_left(sid: int, within: float) -> list[tuple[int, int, str]]:
    """Wait up to `within` seconds for session `sid` to have no live process; those left."""
    deadline = time.monotonic() + within
    while (left := session_processes(sid)) and time.monotonic() < deadline:
        time.sleep(0.05)
    return left


def run_processes(sid: int) -> list[int]:
    """The processes of session `sid` that are runs: the children of its fork server."""
    processes = session_processes(sid)
    servers = {pid for pid, _, command in processes if "forkserver" in command}
    return [pid for pid, parent, _ in processes if parent in servers]


def with_thread_named(pids: set[int], name: str) -> set[int]:
    """Those of `pids` that have a thread named `name` (``/proc/PID/task/TID/comm``)."""
    found = set()
    for pid in pids:
        try:
            if any((task / "comm").read_text().strip() == name
                   for task in Path(f"/proc/{pid}/task").iterdir()):
                found.add(pid)
        except OSError:  # it ended meanwhile
            continue
    return found


def peak_rss(pid: int) -> int:
    """The peak resident set size of a live process, in bytes (``VmHWM``)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) * 1024
    raise LookupError(f"/proc/{pid}/status has no VmHWM")
