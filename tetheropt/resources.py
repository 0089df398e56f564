"""The files tetheropt ships, found by name: problems, solver settings and studies.

The folders ``problems/``, ``solvers/`` and ``studies/`` of the source tree are installed inside
the package as ``tetheropt.problems``, ``tetheropt.solvers`` and ``tetheropt.studies`` (package
data), so the same names work from a source checkout, an editable install and an installed wheel,
from any working folder::

    from tetheropt.resources import locate, shipped, shipped_names
    shipped_names("problems")                 # ['approach_geo', 'approach_leo', 'paper_capture', ...]
    shipped("solvers", "osqp_mpc")            # Path of the shipped file, or None
    locate("problems", "my_case.toml")        # a file given by the user wins over a shipped name

Every lookup of a shipped file by name goes through :func:`locate` (or :func:`resolve`, which
raises the caller's error listing the shipped names).
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

from .errors import ProblemError

KINDS = {"problems": "problem file", "solvers": "solver file", "studies": "study file"}

__all__ = ["KINDS", "locate", "not_found", "resolve", "shipped", "shipped_dir", "shipped_names"]


def _kind(kind: str) -> str:
    if kind not in KINDS:
        raise ValueError(f"unknown kind of shipped file {kind!r} (one of: {', '.join(KINDS)})")
    return kind


def shipped_dir(kind: str) -> Path:
    """The folder of the shipped files of ``kind`` (``"problems"``, ``"solvers"`` or ``"studies"``)."""
    try:
        return Path(str(files(f"tetheropt.{_kind(kind)}")))
    except ModuleNotFoundError:  # an editable install made before these folders were packages
        raise ProblemError("", f"tetheropt.{kind} is not installed: reinstall tetheropt "
                               "(pip install -e . in the source tree)") from None


def shipped_names(kind: str) -> list[str]:
    """The names (file stems) of the shipped files of ``kind``, sorted."""
    return sorted(p.stem for p in shipped_dir(kind).glob("*.toml"))


def shipped(kind: str, name: str | Path) -> Path | None:
    """The shipped file of ``kind`` called ``name`` — ``paper_capture``, ``paper_capture.toml`` or
    ``problems/paper_capture.toml`` (the path inside the source tree) — or None."""
    p = Path(name)
    parts = p.parts
    if p.is_absolute() or not parts:
        return None
    if len(parts) == 2 and parts[0] == _kind(kind):
        parts = parts[1:]
    if len(parts) != 1 or parts[0] in (".", ".."):
        return None
    folder = shipped_dir(kind)
    stem = parts[0][:-5] if parts[0].endswith(".toml") else parts[0]
    candidate = folder / f"{stem}.toml"
    return candidate if candidate.is_file() else None


def locate(kind: str, name: str | Path, base_dir: Path | None = None) -> Path | None:
    """``name`` as a path to an existing file (relative to ``base_dir`` first, when given, then to
    the working folder), else the shipped file of ``kind`` by that name; None when there is none."""
    p = Path(name)
    candidates = ([Path(base_dir) / p] if base_dir is not None and not p.is_absolute() else []) + [p]
    found = next((c for c in candidates if c.is_file()), None)
    return found if found is not None else shipped(kind, name)


def not_found(kind: str, name: str | Path, what: str | None = None) -> str:
    """The reason given when ``name`` is neither a file nor a shipped name."""
    return (f"{what or KINDS[_kind(kind)]} not found: {name} "
            f"(shipped: {', '.join(shipped_names(kind)) or 'none'})")


def resolve(kind: str, name: str | Path, base_dir: Path | None = None, *, error: type[ProblemError] = ProblemError,
            key: str = "", what: str | None = None) -> Path:
    """:func:`locate`, raising ``error(key, reason)`` that lists the shipped names when nothing is found."""
    found = locate(kind, name, base_dir)
    if found is None:
        raise error(key, not_found(kind, name, what))
    return found
