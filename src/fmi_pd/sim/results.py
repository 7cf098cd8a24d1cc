"""Results of a run: a numpy structured array on the master's grid, and its CSV form.

A result has one row per communication point ``t_n = t0 + n h`` and one float field per
signal: ``time`` first, then every block output as ``<block>.<port>`` (for an FMU block the
port is the variable's name in ``modelDescription.xml``, e.g. ``plant.y`` or ``robot.beta1``).
That is the layout of fmpy's results, so ``fmpy.util.plot_result`` and ``fmpy.util.write_csv``
work on it, and the CSV written here reads back with ``fmpy.util.read_csv``.

When a run fails (an FMU returns ``fmi2Error`` because a state became NaN, say), the master
raises :class:`SimulationError` with the rows computed so far in :attr:`SimulationError.result`.
"""

from __future__ import annotations

from os import PathLike
from typing import Sequence

import numpy as np

from fmi_pd.errors import FmiPdError

__all__ = ["Recorder", "SimulationError", "result_dtype", "write_csv", "read_csv"]


def result_dtype(names: Sequence[str]) -> np.dtype:
    """The structured dtype of a result: one float64 field per name (``time`` first)."""
    if not names or names[0] != "time":
        raise ValueError("a result's first column is 'time'")
    if len(set(names)) != len(names):
        raise ValueError("result column names repeat")
    return np.dtype([(name, np.float64) for name in names])


class Recorder:
    """A preallocated ``(rows, columns)`` float buffer that the master fills row by row.

    Parameters
    ----------
    names : sequence of str
        Column names, ``"time"`` first.
    n_rows : int
        Rows to hold (the grid points of a run).

    Attributes
    ----------
    data : numpy.ndarray
        ``(n_rows, len(names))``; row ``n`` holds the signals at ``t_n``.
    n : int
        Rows written so far (the master advances it).
    """

    def __init__(self, names: Sequence[str], n_rows: int) -> None:
        self.names = tuple(names)
        self.dtype = result_dtype(self.names)
        self.data = np.full((n_rows, len(self.names)), np.nan)
        self.n = 0

    def result(self) -> np.ndarray:
        """The first :attr:`n` rows as a structured array (a copy)."""
        return np.ascontiguousarray(self.data[: self.n]).view(self.dtype).reshape(self.n).copy()


class SimulationError(FmiPdError):
    """A run stopped before its stop time.

    Attributes
    ----------
    result : numpy.ndarray
        The rows computed before the failure (structured, as a complete run's result).
    time : float
        The communication point at which the failure happened.
    block : str
        The block that failed.
    """

    def __init__(self, message: str, result: np.ndarray, time: float, block: str) -> None:
        super().__init__(message)
        self.result, self.time, self.block = result, time, block


def write_csv(result: np.ndarray, path: str | PathLike) -> None:
    """Write `result` as CSV: a header of quoted names (``"time"`` first), then one row per point.

    Values are written with 17 significant digits (they read back bit for bit); the file
    follows the FMI cross-check layout that ``fmpy.util.read_csv`` reads.
    """
    names = result.dtype.names
    if not names or names[0] != "time":
        raise ValueError("write_csv: the result's first field must be 'time'")
    for name in names:
        if any(c in name for c in ',"\n'):
            raise ValueError(f"write_csv: column name {name!r} contains , \" or a newline")
    table = np.column_stack([result[name] for name in names]) if len(result) else \
        np.empty((0, len(names)))
    with open(path, "w", newline="\n") as stream:
        stream.write(",".join(f'"{name}"' for name in names) + "\n")
        np.savetxt(stream, table, fmt="%.17g", delimiter=",")


def read_csv(path: str | PathLike) -> np.ndarray:
    """Read a CSV result (as written by :func:`write_csv`) with ``fmpy.util.read_csv``."""
    from fmpy.util import read_csv as fmpy_read_csv

    return fmpy_read_csv(str(path))
