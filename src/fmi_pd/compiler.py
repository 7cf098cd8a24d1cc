"""Find a C compiler and compile C sources into shared libraries (the plants, the batch loop).

Everything fmi-pd compiles on demand goes to one cache folder (:func:`cache_dir`), named by a
hash of what it was built from, and is written to a temporary file renamed into place, so
that parallel processes never see a half-written library.
"""

from __future__ import annotations

import hashlib
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from fmi_pd.errors import BuildError, CompilerNotFoundError

__all__ = ["find_compiler", "compile_shared_library", "compiled_library", "cache_dir", "CFLAGS"]

#: Flags of every plant build: strict C99, warnings are errors, only the FMI API exported.
CFLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-fvisibility=hidden", "-O2", "-fPIC")

_CANDIDATES = ("cc", "gcc", "clang")
# a shared library with an unresolved symbol would only fail when an importer loads it
_LINK_FLAGS = ("-Wl,--no-undefined",) if sys.platform.startswith("linux") else ()


def find_compiler() -> list[str]:
    """The C compiler command: ``$CC`` if set, else the first of cc, gcc, clang on PATH.

    Raises
    ------
    CompilerNotFoundError
        With what to install, when there is none.
    """
    env = os.environ.get("CC")
    if env:
        command = shlex.split(env)
        if shutil.which(command[0]):
            return command
        raise CompilerNotFoundError(
            f"the C compiler named by $CC ({env!r}) was not found; fix CC or unset it")
    for name in _CANDIDATES:
        path = shutil.which(name)
        if path:
            return [path]
    raise CompilerNotFoundError(
        "no C compiler found (looked for $CC, cc, gcc, clang): building the plant FMUs needs "
        "one; install gcc (Debian/Ubuntu: 'apt-get install gcc', Fedora: 'dnf install gcc', "
        "macOS: 'xcode-select --install') or set CC")


def cache_dir() -> Path:
    """Where fmi-pd builds on demand: ``$FMI_PD_CACHE``, else the user cache folder."""
    env = os.environ.get("FMI_PD_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "fmi-pd" / "fmus"


def compiled_library(name: str, sources: list[Path], include_dirs: list[Path] = ()) -> Path:
    """The shared library `name` compiled from `sources`, built once into :func:`cache_dir`
    (named by the hash of the sources, the headers in `include_dirs` and the flags)."""
    digest = hashlib.sha256(repr((CFLAGS, _LINK_FLAGS)).encode())
    for path in [*sources, *(p for d in include_dirs for p in sorted(Path(d).glob("*.h")))]:
        digest.update(Path(path).name.encode() + b"\0" + Path(path).read_bytes())
    folder = cache_dir() / "lib"
    target = folder / f"{name}-{digest.hexdigest()[:16]}.so"
    if target.is_file():
        return target
    folder.mkdir(parents=True, exist_ok=True)
    fd, partial = tempfile.mkstemp(dir=folder, prefix=f".{name}-", suffix=".so")
    os.close(fd)
    try:
        compile_shared_library(list(map(Path, sources)), list(map(Path, include_dirs)),
                               Path(partial))
        os.replace(partial, target)
    finally:
        if os.path.exists(partial):
            os.remove(partial)
    return target


def compile_shared_library(sources: list[Path], include_dirs: list[Path], output: Path) -> None:
    """Compile `sources` into the shared library `output` with :data:`CFLAGS`.

    Raises
    ------
    BuildError
        With the compiler's own message when compilation fails.
    """
    command = [*find_compiler(), *CFLAGS, "-shared", *_LINK_FLAGS,
               *(f"-I{d}" for d in include_dirs), *map(str, sources), "-o", str(output), "-lm"]
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode != 0:
        raise BuildError(f"compiling {output.name} failed:\n{result.stderr.strip()}")
