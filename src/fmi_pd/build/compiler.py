"""Find a C compiler and compile a plant into a shared library."""

from __future__ import annotations

import os
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

from fmi_pd.errors import BuildError, CompilerNotFoundError

__all__ = ["find_compiler", "compile_shared_library", "CFLAGS"]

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
