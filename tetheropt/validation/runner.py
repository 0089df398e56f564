"""Running the verification cases and the table ``tetheropt validate`` prints."""

from __future__ import annotations

import math
from typing import Iterable

from ..errors import TetheroptError
from .cases import CHECKS, clear_caches
from .check import Check

__all__ = ["run_checks", "format_checks", "validate"]


def run_checks(names: Iterable[str] | None = None) -> list[Check]:
    """Run the named checks (all by default), in table order. A case that raises becomes a failed
    Check carrying the error, so ``tetheropt validate`` always prints the whole table."""
    names = list(CHECKS) if names is None else list(names)
    unknown = [n for n in names if n not in CHECKS]
    if unknown:
        raise TetheroptError(f"unknown check {unknown[0]!r} (known: {', '.join(CHECKS)})")
    out = []
    for name in names:
        try:
            out.append(CHECKS[name]())
        except (TetheroptError, AssertionError, FloatingPointError) as exc:
            out.append(Check(name, CHECKS[name].__doc__ or name, math.nan, math.nan, math.nan, "", False,
                             f"{type(exc).__name__}: {exc}"))
    clear_caches()
    return out


def _num(x: float) -> str:
    if not math.isfinite(x):
        return "—"
    if x == 0.0:
        return "0"
    return f"{x:.4g}" if 1e-3 <= abs(x) < 1e5 else f"{x:.3e}"


def format_checks(checks: list[Check], notes: bool = True) -> str:
    """A plain-text table: name, measured, expected, tolerance, unit, pass/fail, then each law."""
    head = ("check", "measured", "expected", "± tolerance", "unit", "result")
    rows = [(c.name, _num(c.measured), _num(c.expected), _num(c.tolerance), c.unit, "pass" if c.passed else "FAIL")
            for c in checks]
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(head)]
    line = "  ".join(h.ljust(w) for h, w in zip(head, widths))
    out = [line, "  ".join("-" * w for w in widths)]
    for r in rows:
        out.append("  ".join((v.ljust(w) if i in (0, 4, 5) else v.rjust(w)) for i, (v, w) in enumerate(zip(r, widths))))
    n_fail = sum(not c.passed for c in checks)
    out.append("")
    out.append(f"{len(checks) - n_fail} of {len(checks)} checks passed" + (f", {n_fail} FAILED" if n_fail else ""))
    out.append("")
    for c in checks:
        out.append(f"{c.name}: {c.law}")
        if notes and c.note:
            out.append(f"    {c.note}")
    return "\n".join(out)


def validate(names: Iterable[str] | None = None) -> int:
    """``tetheropt validate``: run the named checks (all by default), print the table and the count;
    the exit status is 1 if any check failed."""
    checks = run_checks(names or None)
    print(format_checks(checks))
    failed = [c for c in checks if not c.passed]
    print(f"\n{len(checks) - len(failed)} passed, {len(failed)} failed")
    return 1 if failed else 0
