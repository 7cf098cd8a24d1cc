"""Writing output files so that a reader never sees a half-written or interleaved file.

Every file fmi-pd writes (CSV, figures, JUnit, REPORT.md) goes through :func:`atomic_write`:
the content goes to a temporary file in the target's folder, which is renamed onto the target
only when complete. Two runs writing the same file leave one complete version of it.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import IO, Iterator

from fmi_pd.errors import InputError

__all__ = ["atomic_write", "output_folder", "output_file"]


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike, mode: str = "w", **open_kwargs) -> Iterator[IO]:
    """Open a temporary file beside `path`; on a clean exit, rename it onto `path`.

    Parameters
    ----------
    path : path-like
        The file to write (its folder must exist).
    mode : {"w", "wb"}
        Text or binary.
    **open_kwargs
        Passed to :func:`open` (``newline``, ``encoding``).

    Examples
    --------
    >>> import tempfile
    >>> folder = Path(tempfile.mkdtemp())
    >>> with atomic_write(folder / "a.txt") as stream:
    ...     _ = stream.write("complete")
    >>> (folder / "a.txt").read_text(), sorted(p.name for p in folder.iterdir())
    ('complete', ['a.txt'])
    """
    path = Path(path)
    fd, partial = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".part")
    try:
        with os.fdopen(fd, mode, **open_kwargs) as stream:
            yield stream
        os.chmod(partial, 0o644)
        os.replace(partial, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(partial)
        raise


def _writable(folder: Path, what: str) -> None:
    try:
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".fmi-pd-probe-")
    except OSError as exc:
        raise InputError(f"{what} {folder}: cannot write there ({exc.strerror})") from None
    os.close(fd)
    os.unlink(probe)


def output_folder(path: str | os.PathLike, what: str = "--out") -> Path:
    """`path` as a folder to write into, made if missing; checked before any work starts.

    Raises
    ------
    InputError
        If it is an existing file, cannot be made, or cannot be written to.
    """
    folder = Path(path)
    if folder.exists() and not folder.is_dir():
        raise InputError(f"{what} {folder}: is a file, not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{what} {folder}: cannot make the folder ({exc.strerror})") from None
    _writable(folder, what)
    return folder


def output_file(path: str | os.PathLike, what: str) -> Path:
    """`path` as a file to write (its folder made if missing); checked before any work.

    Raises
    ------
    InputError
        If it is a folder, or its folder cannot be made or written to.
    """
    file = Path(path)
    if file.is_dir():
        raise InputError(f"{what} {file}: is a folder, not a file")
    output_folder(file.parent if str(file.parent) else ".", what)
    return file
