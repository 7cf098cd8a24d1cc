"""Results of a run: a numpy structured array on the master's grid, and its CSV form.

A result has one row per communication point ``t_n = t0 + n h`` and one float field per
signal: ``time`` first, then every block output as ``<block>.<port>`` (for an FMU block the
port is the variable's name in ``modelDescription.xml``, e.g. ``plant.y`` or ``robot.beta1``).
That is the layout of fmpy's results, so ``fmpy.util.plot_result`` and ``fmpy.util.write_csv``
work on it, and the CSV written here reads back with ``fmpy.util.read_csv``.

When a run fails (an FMU returns ``fmi2Error`` because a state became NaN, say), the master
raises :class:`SimulationError` with the rows computed so far in :attr:`SimulationError.result`.
A run in another process records into a file (:class:`Recorder` with a path) that survives the
process: :func:`read_rows` gets the completed rows back, whatever became of it.
"""

from __future__ import annotations

import ctypes
import json
import mmap
import struct
from dataclasses import dataclass
from os import PathLike
from typing import Callable, Sequence

import numpy as np

from fmi_pd.errors import FmiPdError
from fmi_pd.files import atomic_write

__all__ = ["Recorder", "RunEnd", "SimulationError", "result_dtype", "read_rows", "write_csv",
           "read_csv"]

# The header of a file of rows: magic, rows written, active block, length of the JSON names.
_HEADER = struct.Struct("<qqqq")
_MAGIC = 0x4650445253575221  # "!RWSRDPF"


def result_dtype(names: Sequence[str]) -> np.dtype:
    """The structured dtype of a result: one float64 field per name (``time`` first)."""
    if not names or names[0] != "time":
        raise ValueError("a result's first column is 'time'")
    if len(set(names)) != len(names):
        raise ValueError("result column names repeat")
    return np.dtype([(name, np.float64) for name in names])


class Recorder:
    """The rows of a run, stored in chunks as they come: in memory, in a file that another
    process reads while the run goes on or after it died (the rows completed so far), or
    handed chunk by chunk to a consumer (a batch of many points keeps only what it reduces).

    Nothing is allocated for the whole run up front: a chunk of :attr:`chunk_rows` rows is
    made when the first of its rows comes.

    Parameters
    ----------
    names : sequence of str
        Column names, ``"time"`` first.
    n_rows : int
        Rows the run will have (the grid points), for the size of the chunks.
    path : path-like, optional
        Store the rows in this file (made or emptied), readable with :func:`read_rows`
        (a single point only).
    blocks : sequence of str
        The names of the loop's blocks (written to the file, so that a reader can name the
        block :attr:`active` points at).
    points : int
        The batch size ``N``: with more than one point, a row holds every point's values of
        the recorded columns, shape ``(k, N)``.
    columns : sequence of int, optional
        Record only these columns (indices into `names`; all by default).
    consumer : callable, optional
        ``consumer(rows, first)`` with each full chunk (``(r, k, N)``, or ``(r, k)`` for one
        point; `first` the index of its first row) and, at :meth:`finish`, the last partial
        one; the chunk's memory is then reused.

    Attributes
    ----------
    counter : ctypes.c_int64
        Rows written so far (the stepper advances it after each row).
    active : ctypes.c_int64
        Index into `blocks` of the FMU block being called (set by the FMU runners), -1 if none.
    """

    #: Rows per chunk (at most).
    CHUNK_ROWS = 8192

    def __init__(self, names: Sequence[str], n_rows: int, path: str | PathLike | None = None,
                 blocks: Sequence[str] = (), points: int = 1,
                 columns: Sequence[int] | None = None,
                 consumer: Callable[[np.ndarray, int], None] | None = None) -> None:
        self.names = tuple(names)
        self.dtype = result_dtype(self.names)
        self.columns = None if columns is None else list(columns)
        self.n_columns = len(self.names) if columns is None else len(self.columns)
        self.points, self.consumer = int(points), consumer
        self.row_shape = (self.n_columns,) if self.points == 1 else (self.n_columns, self.points)
        self.chunk_rows = max(1, min(self.CHUNK_ROWS, int(n_rows)))
        self._chunks: list[np.ndarray] = []
        self._handed = 0  # rows given to the consumer
        self._file = None
        if path is None:
            self.counter, self.active = ctypes.c_int64(0), ctypes.c_int64(-1)
            return
        if self.points != 1 or columns is not None or consumer is not None:
            raise ValueError("a recorder file holds every column of a single point")
        header = json.dumps({"columns": list(self.names), "blocks": list(blocks)}).encode()
        self._offset = _HEADER.size + ((len(header) + 7) // 8) * 8
        self._file = open(path, "w+b")
        self._file.write(_HEADER.pack(_MAGIC, 0, -1, len(header)) + header)
        self._file.truncate(self._offset)
        self._file.flush()
        self._map = mmap.mmap(self._file.fileno(), _HEADER.size)
        self.counter = ctypes.c_int64.from_buffer(self._map, 8)
        self.active = ctypes.c_int64.from_buffer(self._map, 16)

    @property
    def n(self) -> int:
        """Rows written so far."""
        return self.counter.value

    def chunk(self, index: int) -> np.ndarray:
        """Chunk `index` (rows ``index * chunk_rows`` on), made on first use (with a
        consumer: the previous chunk is handed over and its memory reused)."""
        shape = (self.chunk_rows, *self.row_shape)
        if self.consumer is not None:
            if not self._chunks:
                self._chunks.append(np.full(shape, np.nan))
            elif index * self.chunk_rows > self._handed:
                self.consumer(self._chunks[0], self._handed)
                self._handed += self.chunk_rows
            return self._chunks[0]
        while len(self._chunks) <= index:
            if self._file is None:
                self._chunks.append(np.full(shape, np.nan))
            else:
                offset = self._offset + len(self._chunks) * self.chunk_rows * self.n_columns * 8
                self._file.truncate(offset + self.chunk_rows * self.n_columns * 8)
                self._chunks.append(np.memmap(self._file, np.float64, "r+", offset, shape))
        return self._chunks[index]

    def finish(self) -> None:
        """Hand the consumer the rows it has not had yet."""
        if self.consumer is not None and self._chunks and self.n > self._handed:
            self.consumer(self._chunks[0][: self.n - self._handed], self._handed)
            self._handed = self.n

    def result(self, point: int = 0, rows: int | None = None) -> np.ndarray:
        """The first `rows` (default: all written) of `point` as a structured array (a copy)."""
        if self.consumer is not None:
            raise ValueError("a recorder with a consumer keeps no rows")
        n = self.n if rows is None else min(rows, self.n)
        data = np.concatenate(self._chunks)[:n] if self._chunks else \
            np.empty((0, *self.row_shape))
        if self.points > 1:
            data = data[:, :, point]
        return np.ascontiguousarray(data).view(self.dtype).reshape(n).copy()

    def close(self) -> None:
        """Release the file (the rows stay in it; the maps go with the last reference)."""
        if self._file is not None:
            self._chunks.clear()
            self._file.close()
            self._file = None

def read_rows(path: str | PathLike) -> tuple[np.ndarray, str | None]:
    """The completed rows a :class:`Recorder` wrote to `path` (even if its process died),
    and the block it was calling last (None if none).

    Returns
    -------
    (numpy.ndarray, str or None)
        The structured result, and the name of the active block.
    """
    with open(path, "rb") as stream:
        raw = stream.read(_HEADER.size)
        magic, n, active, length = _HEADER.unpack(raw)
        if magic != _MAGIC:
            raise ValueError(f"{path}: not a file of run results")
        header = json.loads(stream.read(length))
        offset = _HEADER.size + ((length + 7) // 8) * 8
        columns = len(header["columns"])
        stream.seek(offset)
        data = np.frombuffer(stream.read(n * columns * 8), dtype=np.float64)
    dtype = result_dtype(header["columns"])
    rows = data[: (len(data) // columns) * columns] if columns else data
    result = np.ascontiguousarray(rows).view(dtype).reshape(len(rows) // max(columns, 1)).copy()
    blocks = header["blocks"]
    return result, (blocks[active] if 0 <= active < len(blocks) else None)


@dataclass(frozen=True)
class RunEnd:
    """An FMU ended the run itself before its stop time (``fmi2Discard`` with
    ``fmi2Terminated``, or ``terminateSimulation``): a clean end, not a failure; the result
    holds every row up to it.

    Attributes
    ----------
    block : str
        The FMU's block.
    time : float
        Where it ended.
    stop_time : float
        Where the run would have ended.
    """

    block: str
    time: float
    stop_time: float

    def __str__(self) -> str:
        return (f"the FMU ended the simulation at t = {self.time:.6g} (block '{self.block}'; "
                f"the stop time is {self.stop_time:.6g})")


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
    with atomic_write(path, "w", newline="\n") as stream:
        stream.write(",".join(f'"{name}"' for name in names) + "\n")
        np.savetxt(stream, table, fmt="%.17g", delimiter=",")


def read_csv(path: str | PathLike) -> np.ndarray:
    """Read a CSV result (as written by :func:`write_csv`) with ``fmpy.util.read_csv``."""
    from fmpy.util import read_csv as fmpy_read_csv

    return fmpy_read_csv(str(path))
