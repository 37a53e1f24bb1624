"""Per-frame records kept in columns: what a flight of hours remembers about every frame
(its statistics row, its pose) without a Python dict and a 4×4 array object a frame.

A dict of 20 floats costs ~2 KB in CPython; the same row in typed columns ~200 bytes. At
20 Hz that is the difference between 140 MB and 15 MB an hour of flight."""

from collections.abc import Iterator, Mapping

import numpy as np


class _Column:
    """One growing column: float64 while every value is a number (None as NaN, bools
    kept as such), object otherwise (strings, lists)."""

    def __init__(self, start: int) -> None:
        self.data = np.full(max(start, 64), np.nan)
        self.kind = "float"  # float | bool | int | object
        self.missing = np.ones(len(self.data), bool)

    def _room(self, n: int) -> None:
        if n <= len(self.data):
            return
        size = max(n, 2 * len(self.data))
        data = np.full(size, np.nan) if self.data.dtype != object else np.empty(size, object)
        data[: len(self.data)] = self.data
        missing = np.ones(size, bool)
        missing[: len(self.missing)] = self.missing
        self.data, self.missing = data, missing

    def set(self, i: int, value: object) -> None:
        self._room(i + 1)
        if value is None:
            return
        numeric = isinstance(value, int | float | np.integer | np.floating)
        if self.data.dtype != object and numeric:
            kind = (
                "bool" if isinstance(value, bool | np.bool_)
                else "int" if isinstance(value, int | np.integer) else "float"
            )  # fmt: skip
            if self.kind != kind and not self.missing[:i].all():
                kind = "float" if {self.kind, kind} <= {"int", "float"} else "object"
            if kind != "object":
                self.kind = kind
                self.data[i] = float(value)
                self.missing[i] = False
                return
        if self.data.dtype != object:  # a value no float holds: the column becomes objects
            objects = np.empty(len(self.data), object)
            for j in np.flatnonzero(~self.missing):
                objects[j] = self.get(j)
            self.data, self.kind = objects, "object"
        self.data[i] = value
        self.missing[i] = False

    def get(self, i: int) -> object:
        if i >= len(self.missing) or self.missing[i]:
            return None
        value = self.data[i]
        if self.kind == "float":
            return float(value)
        if self.kind == "int":
            return int(value)
        if self.kind == "bool":
            return bool(value)
        return value


class RowLog:
    """Rows (mappings of names to numbers, strings or None) appended one at a time and
    read back as dicts, in order, with the keys each row had (a key a row lacked reads as
    absent from it, not as None)."""

    def __init__(self) -> None:
        self._columns: dict[str, _Column] = {}
        self._keys: list[tuple[str, ...]] = []  # per row, its keys (few distinct tuples)
        self._interned: dict[tuple[str, ...], tuple[str, ...]] = {}

    def __len__(self) -> int:
        return len(self._keys)

    def append(self, row: Mapping[str, object]) -> None:
        i = len(self._keys)
        keys = tuple(row)
        self._keys.append(self._interned.setdefault(keys, keys))
        for key, value in row.items():
            column = self._columns.get(key)
            if column is None:
                column = self._columns[key] = _Column(i + 1)
            column.set(i, value)

    def __getitem__(self, i: int) -> dict[str, object]:
        if i < 0:
            i += len(self)
        if not 0 <= i < len(self):
            raise IndexError(i)
        return {key: self._columns[key].get(i) for key in self._keys[i]}

    def __iter__(self) -> Iterator[dict[str, object]]:
        for i in range(len(self)):
            yield self[i]

    def column(self, key: str) -> np.ndarray:
        """A column as floats (NaN where a row lacks it); a ``KeyError`` for a column of
        text."""
        column = self._columns[key]
        if column.data.dtype == object:
            raise KeyError(f"{key!r} is not a numeric column")
        out = column.data[: len(self)].copy()
        out[column.missing[: len(self)]] = np.nan
        return out


class PoseTrack:
    """Poses by frame index (indices count up from the source; gaps are frames with no
    pose): the capture time and the 4×4 pose in doubling arrays."""

    def __init__(self) -> None:
        self._t = np.full(256, np.nan)
        self._T = np.full((256, 4, 4), np.nan)
        self._set = np.zeros(256, bool)

    def _room(self, index: int) -> None:
        if index < 0:
            raise ValueError(f"frame indices count up from 0, got {index}")
        if index < len(self._set):
            return
        size = max(index + 1, 2 * len(self._set))
        t, T, s = np.full(size, np.nan), np.full((size, 4, 4), np.nan), np.zeros(size, bool)
        n = len(self._set)
        t[:n], T[:n], s[:n] = self._t, self._T, self._set
        self._t, self._T, self._set = t, T, s

    def set(self, index: int, t: float, T: np.ndarray) -> None:
        self._room(index)
        self._t[index], self._T[index], self._set[index] = t, T, True

    def setdefault(self, index: int, t: float, T: np.ndarray) -> None:
        """Set the pose of a frame that has none yet."""
        if index >= len(self._set) or not self._set[index]:
            self.set(index, t, T)

    def __getitem__(self, index: int) -> tuple[float, np.ndarray]:
        """The (time, pose) of a frame; a ``KeyError`` for one without a pose."""
        if index not in self:
            raise KeyError(index)
        return float(self._t[index]), self._T[index].copy()

    def __contains__(self, index: int) -> bool:
        return index < len(self._set) and bool(self._set[index])

    def timed(self) -> tuple[np.ndarray, np.ndarray]:
        """Times and poses of the frames with a pose and a finite time, in frame order."""
        keep = self._set & np.isfinite(self._t)
        return self._t[keep].copy(), self._T[keep].copy()
