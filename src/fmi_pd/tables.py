"""Reading TOML input: one helper for every file fmi-pd reads, with one wording of errors.

Scenarios, ``[plant]`` mappings and the plants' ``model.toml`` declarations are all read
through :class:`Table`: typed reads of one table's keys whose errors are one line naming the
file, the table and the key, e.g. ::

    scenarios/app4_a5.toml [design] a: must be a finite number, got 'x'

>>> table = Table({"a": 5, "form": "identity"}, "s.toml", "design")
>>> table.float("a", positive=True), table.str("form", choices=("identity", "diagonal"))
(5.0, 'identity')
>>> table.float("g")
Traceback (most recent call last):
...
fmi_pd.errors.InputError: s.toml [design] g: missing
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any, Iterable, Mapping

from fmi_pd.errors import InputError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["Table", "load_toml", "REQUIRED"]


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


#: The default of a key that must be given.
REQUIRED: Any = _Required()


def load_toml(path: str | Path) -> dict[str, Any]:
    """The parsed TOML document at `path` (one-line errors: no such file, not TOML)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a UTF-8 text file") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: not valid TOML: {exc}") from None
    except RecursionError:
        raise InputError(f"{path}: not valid TOML: nested too deeply") from None


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


class Table:
    """One TOML table of a file, read key by key with checked types.

    Parameters
    ----------
    data : mapping
        The parsed table.
    file : str or Path
        The file it came from (named in errors).
    name : str
        How errors name the table: ``"design"`` is written ``[design]``; ``""`` is the
        file's top level.

    Raises
    ------
    InputError
        If `data` is not a table.
    """

    def __init__(self, data: Any, file: str | Path, name: str = "") -> None:
        self.file, self.name = str(file), name
        if not isinstance(data, Mapping):
            raise InputError(f"{self.where}: must be a table, got {_shown(data)}")
        self.data: Mapping[str, Any] = data

    @property
    def where(self) -> str:
        """``file [table]``, the start of every error about this table."""
        table = f"[{self.name}]" if self.name and not self.name.startswith("[") else self.name
        return " ".join(part for part in (self.file, table) if part)

    def error(self, key: str | None, message: str) -> InputError:
        """The :class:`InputError` ``file [table] key: message``, on one line: a key with a
        character that is not printable (a newline, say) is shown quoted and escaped."""
        if key and not key.isprintable():
            key = json.dumps(key)
        return InputError(f"{self.where} {key}: {message}" if key else f"{self.where}: {message}")

    def expected(self, key: str, what: str, value: Any) -> InputError:
        """The :class:`InputError` ``file [table] key: must be WHAT, got VALUE``."""
        return self.error(key, f"must be {what}, got {_shown(value)}")

    # -- structure --------------------------------------------------------------------
    def allow(self, keys: Iterable[str]) -> None:
        """Refuse any key not in `keys`, naming the first unknown one and the allowed ones."""
        allowed = set(keys)
        unknown = sorted(set(self.data) - allowed)
        if unknown:
            raise self.error(unknown[0], f"unknown key (allowed: {', '.join(sorted(allowed))})")

    def __contains__(self, key: str) -> bool:
        return key in self.data

    def keys(self) -> list[str]:
        return list(self.data)

    def get(self, key: str, default: Any = None) -> Any:
        """The raw value of `key` (no check)."""
        return self.data.get(key, default)

    def _value(self, key: str, default: Any) -> Any:
        if key not in self.data:
            if default is REQUIRED:
                raise self.error(key, "missing")
            return default
        return self.data[key]

    def table(self, key: str, required: bool = False) -> Table:
        """The sub-table `key` (empty if absent and not `required`)."""
        if key not in self.data:
            if required:
                raise InputError(f"{self.file}: missing table [{self._child(key)}]")
            return Table({}, self.file, self._child(key))
        return Table(self.data[key], self.file, self._child(key))

    def tables(self, key: str) -> list[Table]:
        """The array of tables ``[[key]]`` (empty if absent), each named ``[[key]] #i``."""
        value = self.data.get(key, [])
        if not isinstance(value, list):
            raise InputError(f"{self.file}: [[{key}]] must be an array of tables, got "
                             f"{_shown(value)}")
        return [Table(item, self.file, f"[[{self._child(key)}]] #{i + 1}")
                for i, item in enumerate(value)]

    def _child(self, key: str) -> str:
        return f"{self.name}.{key}" if self.name else key

    # -- scalars ----------------------------------------------------------------------
    def float(self, key: str, default: Any = REQUIRED, *, positive: bool = False,
              minimum: float | None = None, maximum: float | None = None) -> Any:
        """A finite number (an int is accepted) as a float."""
        value = self._value(key, default)
        if value is default and key not in self.data:
            return value
        return self.number(key, value, positive=positive, minimum=minimum, maximum=maximum)

    def number(self, key: str, value: Any, *, positive: bool = False,
               minimum: float | None = None, maximum: float | None = None) -> float:
        """`value` (of `key`) checked as a finite number."""
        if not _is_number(value) or not math.isfinite(value):
            raise self.error(key, f"must be a finite number, got {_shown(value)}")
        if positive and value <= 0:
            raise self.error(key, f"must be > 0, got {value!r}")
        if minimum is not None and value < minimum:
            raise self.error(key, f"must be >= {minimum:g}, got {value!r}")
        if maximum is not None and value > maximum:
            raise self.error(key, f"must be <= {maximum:g}, got {value!r}")
        return float(value)

    def int(self, key: str, default: Any = REQUIRED, *, minimum: int | None = None,
            maximum: int | None = None) -> Any:
        """An integer within ``[minimum, maximum]``."""
        value = self._value(key, default)
        if value is default and key not in self.data:
            return value
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, f"must be an integer, got {_shown(value)}")
        if minimum is not None and value < minimum:
            raise self.error(key, f"must be >= {minimum}, got {value}")
        if maximum is not None and value > maximum:
            raise self.error(key, f"must be <= {maximum}, got {value}")
        return value

    def bool(self, key: str, default: Any = REQUIRED) -> Any:
        """``true`` or ``false``."""
        value = self._value(key, default)
        if value is default and key not in self.data:
            return value
        if not isinstance(value, bool):
            raise self.error(key, f"must be true or false, got {_shown(value)}")
        return value

    def str(self, key: str, default: Any = REQUIRED,
            choices: Iterable[str] | None = None) -> Any:
        """A string, one of `choices` if given."""
        value = self._value(key, default)
        if value is default and key not in self.data:
            return value
        if not isinstance(value, str):
            raise self.error(key, f"must be a string, got {_shown(value)}")
        if choices is not None:
            choices = tuple(choices)
            if value not in choices:
                raise self.error(key, f"must be one of {', '.join(choices)}, got {value!r}")
        return value

    # -- lists ------------------------------------------------------------------------
    def floats(self, key: str, default: Any = (), length: int | None = None) -> Any:
        """A number or a list of numbers, as a tuple of floats (of `length` if given)."""
        value = self._value(key, default)
        if value is default and key not in self.data:
            return value
        if _is_number(value):
            value = [value]
        if not isinstance(value, list) or not all(_is_number(v) and math.isfinite(v)
                                                  for v in value):
            raise self.error(key, f"must be a list of finite numbers, got {_shown(value)}")
        if length is not None and len(value) != length:
            raise self.error(key, f"must have {length} numbers, got {len(value)}")
        return tuple(float(v) for v in value)

    def strings(self, key: str, default: Any = ()) -> Any:
        """A string or a list of strings, as a tuple."""
        value = self._value(key, default)
        if value is default and key not in self.data:
            return value
        if isinstance(value, str):
            value = [value]
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise self.error(key, f"must be a string or a list of strings, got {_shown(value)}")
        return tuple(value)

    def matrix(self, key: str, default: Any = REQUIRED) -> Any:
        """A non-empty list of equally long rows of finite numbers (a list of numbers is one
        column), as a tuple of tuples of floats."""
        value = self._value(key, default)
        if value is default and key not in self.data:
            return value
        if not isinstance(value, list) or not value:
            raise self.error(key, f"must be a non-empty list of rows of numbers, got "
                                  f"{_shown(value)}")
        rows = [row if isinstance(row, list) else [row] for row in value]
        for row in rows:
            if not row or not all(_is_number(v) and math.isfinite(v) for v in row):
                raise self.error(key, f"must hold finite numbers only, got {_shown(row)}")
        if len({len(row) for row in rows}) != 1:
            raise self.error(key, "rows of different lengths")
        return tuple(tuple(float(v) for v in row) for row in rows)

    def interval(self, key: str, value: Any = REQUIRED) -> tuple[float, float]:
        """``[low, high]`` with ``low <= high`` (the value of `key`, or `value` if given)."""
        value = self._value(key, REQUIRED) if value is REQUIRED else value
        if not isinstance(value, list) or len(value) != 2:
            raise self.error(key, f"must be [min, max], got {_shown(value)}")
        low, high = (self.number(key, v) for v in value)
        if low > high:
            raise self.error(key, f"min {low:g} is greater than max {high:g}")
        return low, high

    def numbers_by_name(self, key: str) -> dict[str, float]:
        """The sub-table `key` of ``name = number`` entries, as a dict."""
        table = self.table(key)
        return {name: table.float(name) for name in table.keys()}

    def intervals_by_name(self, key: str) -> dict[str, tuple[float, float]]:
        """The sub-table `key` of ``name = [min, max]`` entries, as a dict."""
        table = self.table(key)
        return {name: table.interval(name) for name in table.keys()}


def _shown(value: Any) -> str:
    """`value` for an error message, cut to a readable length."""
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."
