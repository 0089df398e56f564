"""The results table of a study and its files: ``results.csv`` and ``results.h5``.

:class:`StudyTable` holds one row a case (a dict: column -> value), in case order. Columns:

- ``case`` (int, the case number), ``key`` (str, the storage key), ``draw``, ``repeat`` (int),
- one column a varied parameter, named by its study key (``initial.velocity_m_s[1]``),
- ``status`` (``"ok"`` / ``"failed"``), ``error`` (``"ExceptionType: message"``, empty if ok),
  ``wall_s`` (s, the pipeline's wall time in its worker),
- every metric the pipeline reported (see :mod:`tetheropt.study.pipelines`); a failed case has
  none (NaN / empty in the files).

``results.csv``: a header row with the column names, then one line a case; booleans ``true`` /
``false``, missing numbers empty, vectors as JSON.

``results.h5`` (open with h5py)::

    /                 attrs: format="tetheropt-study-results", version=1, study (name),
                             tetheropt_version, columns (JSON list of names, table order)
    /columns/<name>   (n_cases,)  one dataset a column, named by the column name; dtype float64
                      (numbers, NaN where missing; booleans with gaps as 1.0 / 0.0 / NaN),
                      int64 (integers, no gaps), bool (no gaps), or UTF-8 strings (text;
                      vectors as JSON); attrs: kind = "meta" | "parameter" | "metric",
                      logical = "bool" | "int" | "float" | "str" | "json" (the values' type
                      before storage), units (from the name's suffix: _s, _m, _n, _m_s, _deg_s, ...)
                      Metrics of cases that did not succeed are NaN / "" (None when read back).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np

from .pipelines import is_timing

META_COLUMNS = ("case", "key", "draw", "repeat")
STATUS_COLUMNS = ("status", "error", "wall_s")
FORMAT = "tetheropt-study-results"
VERSION = 1
_UNITS = (("_deg_s", "deg/s"), ("_m_s", "m/s"), ("_kg_m3", "kg/m^3"), ("_pa", "Pa"), ("_kg", "kg"),
          ("_deg", "deg"), ("_km", "km"), ("_s", "s"), ("_m", "m"), ("_n", "N"), ("_j", "J"))


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically: a temporary file in the same folder, fsync, ``os.replace``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            os.fchmod(f.fileno(), 0o644)
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def units_of(name: str) -> str:
    base = name.split("[")[0]
    for suffix, unit in _UNITS:
        if base.endswith(suffix):
            return unit
    return ""


def _is_num(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


class StudyTable:
    """Rows of a study (module docstring). ``rows``: list of dicts; ``columns``: names in order."""

    def __init__(self, rows: list[dict], parameters: list[str] | None = None, name: str = ""):
        self.rows = rows
        self.parameters = list(parameters or [])
        self.name = name
        seen = list(META_COLUMNS) + self.parameters + list(STATUS_COLUMNS)
        known = set(seen)
        for r in rows:
            for k in r:
                if k not in known:
                    known.add(k)
                    seen.append(k)
        self.columns = seen
        self.metrics = [c for c in seen if c not in META_COLUMNS and c not in STATUS_COLUMNS
                        and c not in self.parameters]
        for r in rows:  # every row has every column; a case that did not run has None for its metrics
            for c in seen:
                r.setdefault(c, None)

    def __len__(self) -> int:
        return len(self.rows)

    def __iter__(self):
        return iter(self.rows)

    def __getitem__(self, i: int) -> dict:
        return self.rows[i]

    def __repr__(self) -> str:
        st = [r.get("status") for r in self.rows]
        pending = f", {st.count('pending')} not run" if "pending" in st else ""
        return (f"StudyTable({self.name!r}: {len(self)} cases, {st.count('ok')} ok, {st.count('failed')} failed"
                f"{pending}, {len(self.columns)} columns)")

    def column(self, name: str) -> np.ndarray:
        """One column as an array (float with NaN for numbers/booleans-with-gaps, else object)."""
        vals = [r.get(name) for r in self.rows]
        if all(isinstance(v, (bool, np.bool_)) for v in vals):
            return np.array(vals, bool)
        if all(_is_num(v) or v is None or isinstance(v, (bool, np.bool_)) for v in vals):
            return np.array([np.nan if v is None else float(v) for v in vals], float)
        return np.array(vals, object)

    @property
    def ok(self) -> np.ndarray:
        return np.array([r.get("status") == "ok" for r in self.rows], bool)

    def comparable(self, timing: bool = False) -> list[dict]:
        """Rows without the timing columns (wall times differ between runs of the same case)."""
        return [{k: v for k, v in r.items() if timing or not is_timing(k)} for r in self.rows]

    def equals(self, other: "StudyTable") -> bool:
        """Same cases, parameters, statuses, errors and metrics (NaN equal to NaN); timings ignored."""
        a, b = self.comparable(), other.comparable()
        if len(a) != len(b):
            return False
        for ra, rb in zip(a, b):
            if ra.keys() != rb.keys():
                return False
            for k in ra:
                x, y = ra[k], rb[k]
                if isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y):
                    continue
                if x != y:
                    return False
        return True

    # --- files ---------------------------------------------------------------------------------
    def to_csv_text(self) -> str:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(self.columns)
        for r in self.rows:
            w.writerow([_csv_cell(r.get(c)) for c in self.columns])
        return buf.getvalue()

    def write_csv(self, path) -> Path:
        atomic_write_bytes(Path(path), self.to_csv_text().encode())
        return Path(path)

    def write_hdf5(self, path, attrs: dict | None = None) -> Path:
        import h5py

        from .. import __version__

        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        os.fchmod(fd, 0o644)
        os.close(fd)
        try:
            with h5py.File(tmp, "w") as f:
                f.attrs["format"] = FORMAT
                f.attrs["version"] = VERSION
                f.attrs["study"] = self.name
                f.attrs["tetheropt_version"] = __version__
                f.attrs["columns"] = json.dumps(self.columns)
                for k, v in (attrs or {}).items():
                    f.attrs[k] = v
                g = f.create_group("columns")
                for c in self.columns:
                    data, logical = _h5_column([r.get(c) for r in self.rows])
                    ds = g.create_dataset(c, data=data)
                    ds.attrs["logical"] = logical
                    ds.attrs["kind"] = ("meta" if c in META_COLUMNS or c in STATUS_COLUMNS
                                        else "parameter" if c in self.parameters else "metric")
                    ds.attrs["units"] = units_of(c)
            with open(tmp, "rb+") as fh:
                os.fsync(fh.fileno())
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
        return path

    @classmethod
    def read_hdf5(cls, path) -> "StudyTable":
        """Read ``results.h5`` back (numbers as float/int, booleans as bool, text as str)."""
        import h5py

        with h5py.File(path, "r") as f:
            if f.attrs.get("format") != FORMAT:
                raise ValueError(f"{path}: not a tetheropt study results file")
            columns = json.loads(f.attrs["columns"])
            g = f["columns"]
            data = {c: g[c][()] for c in columns}
            kinds = {c: g[c].attrs["kind"] for c in columns}
            logical = {c: g[c].attrs.get("logical", "") for c in columns}
            name = str(f.attrs.get("study", ""))
        n = len(next(iter(data.values()))) if data else 0
        rows = []
        for i in range(n):
            row = {}
            for c in columns:
                row[c] = _from_h5(data[c][i], logical[c])
            if row.get("status") != "ok":
                for c in columns:
                    if kinds[c] == "metric":
                        row[c] = None
            rows.append(row)
        return cls(rows, [c for c in columns if kinds[c] == "parameter"], name)


def _csv_cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, float):
        return "" if math.isnan(v) else repr(v)
    if isinstance(v, (list, tuple, dict)):
        return json.dumps(v)
    return str(v)


def _h5_column(vals: list) -> tuple[np.ndarray, str]:
    """-> (data, logical type: "bool" | "int" | "float" | "str" | "json")."""
    import h5py

    present = [v for v in vals if v is not None]
    full = len(present) == len(vals)
    is_bool = bool(present) and all(isinstance(v, (bool, np.bool_)) for v in present)
    is_int = bool(present) and all(isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))
                                   for v in present)
    if is_bool and full:
        return np.array(vals, bool), "bool"
    if is_int and full:
        return np.array(vals, np.int64), "int"
    if all(_is_num(v) or isinstance(v, (bool, np.bool_)) for v in present):
        logical = "bool" if is_bool else "int" if is_int else "float"
        return np.array([np.nan if v is None else float(v) for v in vals], float), logical
    if any(isinstance(v, (list, tuple, dict)) for v in present):
        text = ["" if v is None else json.dumps(v) for v in vals]
        return np.array(text, dtype=h5py.string_dtype("utf-8")), "json"
    text = ["" if v is None else str(v) for v in vals]
    return np.array(text, dtype=h5py.string_dtype("utf-8")), "str"


def _from_h5(v, logical: str):
    if isinstance(v, bytes):
        v = v.decode()
    if logical == "json":
        return json.loads(v) if v else None
    if isinstance(v, (np.floating, float)):
        if math.isnan(v) and logical in ("bool", "int"):
            return None
        return bool(v) if logical == "bool" else int(v) if logical == "int" else float(v)
    if isinstance(v, np.bool_):
        return bool(v)
    if isinstance(v, np.integer):
        return int(v)
    return v
