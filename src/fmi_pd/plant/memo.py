"""Probe results kept by point, to be asked again without probing the FMU.

A :class:`ProbeMemo` holds, for each kind of result (``F`` and ``f``; the values of some
outputs; start states), the rows of values computed at points, each point a row of floats
(``t, y, dy, d, p``). A design that asks the same points again (a second ``fmi-pd design``
of an unchanged scenario) gets the same rows back. Results can be kept this way because a
batched probe's result depends on its point alone (:mod:`fmi_pd.plant.fmu_plant`).

The memo lives in memory; :mod:`fmi_pd.scenario.probe_cache` saves it to the cache folder
and reads it back (:meth:`ProbeMemo.tables`, :meth:`ProbeMemo.from_tables`).

Example
-------
>>> memo = ProbeMemo()
>>> memo.store("F f", np.array([[0.0, 1.0]]), np.array([[2.0, 3.0]]))
>>> known, values = memo.lookup("F f", np.array([[0.0, 1.0], [0.0, 2.0]]), 2)
>>> known.tolist(), values[0].tolist()
([True, False], [2.0, 3.0])
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

__all__ = ["ProbeMemo"]


class _Table:
    """The points and values of one kind: rows appended, looked up by their bytes."""

    def __init__(self, keys: np.ndarray, values: np.ndarray) -> None:
        self.keys = [np.ascontiguousarray(keys, dtype=float)]
        self.values = [np.ascontiguousarray(values, dtype=float)]
        self.index = {row.tobytes(): i for i, row in enumerate(self.keys[0])}
        self.size = len(self.keys[0])

    def rows(self) -> tuple[np.ndarray, np.ndarray]:
        if len(self.keys) > 1:
            self.keys, self.values = [np.concatenate(self.keys)], [np.concatenate(self.values)]
        return self.keys[0], self.values[0]


class ProbeMemo:
    """Rows of probe results by point, per kind.

    Attributes
    ----------
    hits, misses : int
        Points :meth:`lookup` found and did not find.
    changed : bool
        Whether rows were stored since it was made (or read).
    """

    def __init__(self) -> None:
        self._tables: dict[str, _Table] = {}
        self.hits = self.misses = 0
        self.changed = False

    def lookup(self, kind: str, keys: np.ndarray, width: int) -> tuple[np.ndarray, np.ndarray]:
        """Which of the points `keys` (``(n, k)``) are known, and their values ``(n, width)``
        (rows of unknown points are NaN)."""
        keys = np.ascontiguousarray(keys, dtype=float)
        known = np.zeros(len(keys), dtype=bool)
        values = np.full((len(keys), width), np.nan)
        table = self._tables.get(kind)
        if table is not None and table.size:
            found = [table.index.get(row.tobytes(), -1) for row in keys]
            at = np.array(found, dtype=int)
            known = at >= 0
            if known.any():
                stored = table.rows()[1]
                if stored.shape[1] == width:
                    values[known] = stored[at[known]]
                else:  # rows of another width: not these results
                    known[:] = False
        self.hits += int(known.sum())
        self.misses += int(len(keys) - known.sum())
        return known, values

    def store(self, kind: str, keys: np.ndarray, values: np.ndarray) -> None:
        """Keep the rows `values` of the points `keys`."""
        keys = np.ascontiguousarray(keys, dtype=float)
        values = np.ascontiguousarray(values, dtype=float)
        if not len(keys):
            return
        table = self._tables.get(kind)
        if table is None:
            self._tables[kind] = _Table(keys, values)
        else:
            for row in keys:
                table.index.setdefault(row.tobytes(), table.size)
                table.size += 1
            table.keys.append(keys)
            table.values.append(values)
        self.changed = True

    def tables(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Every kind's points and values (to save them)."""
        return {kind: table.rows() for kind, table in self._tables.items()}

    @classmethod
    def from_tables(cls, tables: Mapping[str, tuple[np.ndarray, np.ndarray]]) -> ProbeMemo:
        """A memo holding the points and values of :meth:`tables`."""
        memo = cls()
        for kind, (keys, values) in tables.items():
            if len(keys) != len(values):
                raise ValueError(f"{kind}: {len(keys)} points, {len(values)} rows of values")
            memo._tables[kind] = _Table(keys, values)
        return memo
