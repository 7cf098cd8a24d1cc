"""The errors fmi-pd reports to a user, each with the exit code of its class.

The command line prints an error on one line and exits with its :attr:`FmiPdError.exit_code`:

* 2, bad input: a file, table, key or variable the user gave (:class:`InputError`), or a
  machine without a C compiler (:class:`CompilerNotFoundError`);
* 1, a failure of the work itself: an FMU call that failed (:class:`FMUError`), a run that
  stopped (:class:`~fmi_pd.sim.results.SimulationError`), a build that did not compile
  (:class:`BuildError`).

A failed check or a design in which no gain meets eq. 2 is not an error: the command prints
its verdict or report and exits 1.
"""

__all__ = ["FmiPdError", "InputError", "FMUError", "CompilerNotFoundError", "BuildError",
           "EXIT_OK", "EXIT_FAILED", "EXIT_BAD_INPUT", "EXIT_INTERRUPTED"]

#: Exit codes of the command line.
EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


class FmiPdError(Exception):
    """Base of every error fmi-pd reports to a user (the CLI prints it on one line)."""

    #: The command line's exit code for this class of error.
    exit_code: int = EXIT_FAILED


class InputError(FmiPdError, ValueError):
    """A bad file, table, key or value given by the user; the message names it."""

    exit_code = EXIT_BAD_INPUT


class FMUError(FmiPdError):
    """An FMU failed: a call returned an error status, or it did what it must not."""


class CompilerNotFoundError(FmiPdError):
    """No C compiler is available to build the plant FMUs (install one: exit 2)."""

    exit_code = EXIT_BAD_INPUT


class BuildError(FmiPdError):
    """Compiling or packaging an FMU failed."""
