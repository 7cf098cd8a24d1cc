"""The probe cache: what a design probed from its plant FMU, kept on disk for the next design.

A design probes the plant FMU at the grid points of its regions (the box vertices times the
region's samples, Lemmas 2-4), at the points its refinements visit, and along the
reference for the majorant of eq. 51. A second ``fmi-pd design``, ``check`` or ``reproduce``
of an unchanged scenario asks the same points again; the cache answers them instead of the
FMU (``--no-cache`` probes anyway, and keeps the new results).

One entry per probed design, in ``cache_dir() / "probes"`` (the cache folder of the built
plants, :func:`fmi_pd.compiler.cache_dir`), named by a hash of what the probes depend on:
the FMU's content, the ``[plant]`` mapping, the start values, the regions and their grid
(samples, seed, structure), the disturbance box and the compensation, and the version of the
probing code (a hash of its sources). An entry holds:

* per plant the design made (at the outputs or at the states, with sampled variables), the
  rows of its :class:`~fmi_pd.plant.memo.ProbeMemo`: ``F`` and ``f``, and outputs (the
  Jacobian of a gain form), by point. A changed gain form or ``g`` keeps the entry: the grid
  is probed no more, only the new points the refinements visit;
* per majorant (keyed further by the gain, ``a``, the reference and the grid of ``rho``) its
  curve and the bounds of Theorem 2 computed from it. The majorant probes 10^5 to 10^6
  points of its own choosing (the eq. 51 maximisation), which would take tens of megabytes
  point by point; its curve is what those probes give.

Entries are written atomically (:func:`fmi_pd.files.atomic_write`); an entry that cannot be
read (truncated, corrupt, of another layout) is ignored, and written anew after the design.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import math
import zipfile
from functools import lru_cache
from pathlib import Path
from typing import Any, Mapping

import numpy as np

import fmi_pd
from fmi_pd.compiler import cache_dir
from fmi_pd.design import MajorantCurve, TrackingBounds
from fmi_pd.files import atomic_write
from fmi_pd.fmi import content_hash
from fmi_pd.plant.memo import ProbeMemo

__all__ = ["ProbeCache", "probe_code_version", "cache_folder"]

#: The sources whose code the probe results depend on (relative to the package).
_PROBE_SOURCES = ("plant/fmu_plant.py", "plant/memo.py", "fmi/probe.py", "fmi/probe.c",
                  "scenario/probe_cache.py")
#: The layout of an entry (a change makes older entries unreadable, hence ignored).
_LAYOUT = 1


@lru_cache(maxsize=1)
def probe_code_version() -> str:
    """A hash of the probing code's sources: results of other code are not reused."""
    root = Path(fmi_pd.__file__).parent
    digest = hashlib.sha256(fmi_pd.__version__.encode())
    for name in _PROBE_SOURCES:
        digest.update(name.encode() + b"\0" + (root / name).read_bytes())
    return digest.hexdigest()[:16]


def cache_folder() -> Path:
    """Where the entries are: ``probes`` in the cache folder of the built plants."""
    return cache_dir() / "probes"


def _plain(x: Any) -> Any:
    """`x` as JSON data (dataclasses, mappings, tuples and arrays as dicts and lists)."""
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {f.name: _plain(getattr(x, f.name)) for f in dataclasses.fields(x)}
    if isinstance(x, Mapping):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple, np.ndarray)):
        return [_plain(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return repr(x)
    return x


def _hash(data: Any) -> str:
    return hashlib.sha256(json.dumps(_plain(data), sort_keys=True).encode()).hexdigest()[:32]


class ProbeCache:
    """One entry of the probe cache (see the module docstring); :meth:`save` writes it.

    Parameters
    ----------
    key : mapping
        What the probes depend on (JSON data); the entry's file is named by its hash.
    folder : Path, optional
        The cache's folder (:func:`cache_folder` by default).
    read : bool
        Read what the entry holds; False starts it empty (``--no-cache``: everything is
        probed, and :meth:`save` replaces the entry).

    Attributes
    ----------
    path : Path
        The entry's file.
    found : bool
        Whether the entry was read (False: new, or unreadable and ignored).
    """

    def __init__(self, key: Mapping[str, Any], folder: Path | None = None,
                 read: bool = True) -> None:
        self.key = {"layout": _LAYOUT, "code": probe_code_version(), **key}
        self.path = (folder or cache_folder()) / f"{_hash(self.key)}.npz"
        self._memos: dict[str, ProbeMemo] = {}
        self._majorants: dict[str, dict[str, Any]] = {}
        self._changed = not read
        self.found = self._read() if read else False

    @classmethod
    def for_design(cls, fmu: str | Path, mapping: Any, start: Mapping[str, float],
                   probes: Mapping[str, Any], folder: Path | None = None,
                   read: bool = True) -> ProbeCache:
        """The entry of a design of the FMU `fmu` under `mapping` (a dataclass), with the
        start values `start` and the probe settings `probes` (regions, grid, ...)."""
        plant = {k: v for k, v in _plain(mapping).items() if k not in ("where", "fmu", "ssp")}
        return cls({"fmu": content_hash(fmu), "plant": plant, "start": dict(start),
                    "probes": probes}, folder, read)

    # -- reading and writing -----------------------------------------------------------
    def _read(self) -> bool:
        """Load the entry; an unreadable one is ignored (and rewritten by :meth:`save`)."""
        if not self.path.is_file():
            return False
        try:
            with np.load(self.path, allow_pickle=False) as data:
                arrays = {name: data[name] for name in data.files}
            meta = json.loads(str(arrays.pop("meta")))
            if meta.get("key") != json.loads(json.dumps(_plain(self.key))):
                raise ValueError("another key")
            tables: dict[str, dict[str, tuple[np.ndarray, np.ndarray]]] = {}
            for label, kinds in meta["memos"].items():
                tables[label] = {kind: (arrays[f"memo/{label}/{i}/keys"],
                                        arrays[f"memo/{label}/{i}/values"])
                                 for i, kind in enumerate(kinds)}
            majorants = {}
            for name, info in meta["majorants"].items():
                majorants[name] = {**info, **{k: arrays[f"majorant/{name}/{k}"]
                                              for k in ("rho", "chi", "psi")}}
            memos = {label: ProbeMemo.from_tables(t) for label, t in tables.items()}
        except (OSError, ValueError, KeyError, TypeError, EOFError, zipfile.BadZipFile):
            self._changed = True  # write it anew
            return False
        self._memos, self._majorants = memos, majorants
        return True

    def save(self) -> None:
        """Write the entry (atomically) if anything was added since it was read."""
        if not (self._changed or any(m.changed for m in self._memos.values())):
            return
        arrays: dict[str, np.ndarray] = {}
        memos: dict[str, list[str]] = {}
        for label, memo in self._memos.items():
            kinds = memos[label] = []
            for i, (kind, (keys, values)) in enumerate(memo.tables().items()):
                kinds.append(kind)
                arrays[f"memo/{label}/{i}/keys"] = keys
                arrays[f"memo/{label}/{i}/values"] = values
        majorants = {}
        for name, info in self._majorants.items():
            majorants[name] = {k: v for k, v in info.items() if k not in ("rho", "chi", "psi")}
            for k in ("rho", "chi", "psi"):
                arrays[f"majorant/{name}/{k}"] = np.asarray(info[k], dtype=float)
        meta = {"key": _plain(self.key), "memos": memos, "majorants": majorants}
        buffer = io.BytesIO()
        np.savez(buffer, meta=np.array(json.dumps(meta)), **arrays)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_write(self.path, "wb") as stream:
            stream.write(buffer.getvalue())
        self._changed = False
        for memo in self._memos.values():
            memo.changed = False

    # -- contents ----------------------------------------------------------------------
    def memo(self, label: str) -> ProbeMemo:
        """The memo of the plant `label` (made empty if the entry has none)."""
        if label not in self._memos:
            self._memos[label] = ProbeMemo()
        return self._memos[label]

    def majorant(self, settings: Any) -> tuple[MajorantCurve, TrackingBounds | None, str] | None:
        """The majorant kept for `settings` (JSON data: gain, ``a``, reference, grid):
        its curve, its bounds (None when there are none) and why there are none; None when
        the entry has no such majorant."""
        info = self._majorants.get(_hash(settings))
        if info is None:
            return None
        curve = MajorantCurve(float(info["a"]), info["rho"], info["chi"], info["psi"],
                              info["method"], int(info["n_samples"]))
        bounds = info["bounds"]
        if bounds is not None:
            values = {k: float(v) for k, v in bounds.items()}
            bounds = TrackingBounds(attraction=(values["rho1"], values["rho2"]),
                                    **{k: v for k, v in values.items()})
        return curve, bounds, info["why"]

    def keep_majorant(self, settings: Any, curve: MajorantCurve,
                      bounds: TrackingBounds | None, why: str) -> None:
        """Keep a majorant's curve and bounds (or why it has none) for `settings`."""
        fields = None if bounds is None else {
            f.name: float(getattr(bounds, f.name)) for f in dataclasses.fields(bounds)
            if f.name != "attraction"}
        self._majorants[_hash(settings)] = {
            "a": float(curve.a), "method": curve.method, "n_samples": int(curve.n_samples),
            "rho": curve.rho, "chi": curve.chi, "psi": curve.psi, "bounds": fields,
            "why": why}
        self._changed = True
