"""``tetheropt nav``: what the ground stations (and the onboard relative sensor) tell the robots."""

from __future__ import annotations

import argparse
from pathlib import Path

DESCRIPTION = """\
Track PROBLEM's target (and its robots, where a station tracks them) with the stations of its
[[stations]] for --hours before the approach starts (t = 0, the robots' release), then along the
planned approach of its [approach] to the capture time, with the filter of tetheropt.nav
(a joint EKF in LVLH: HCW, the robots' accelerometers, late measurements at their own time).
The approach is tracked twice from the same hours of tracking: by the stations alone ("ground")
and with the robots' onboard relative sensor ("ground+relative": range and bearing to the target
within navigation.relative_max_range_m).

Prints, for both, the filter's σ and its actual error at the planned capture time, for the
target's state and for each robot's state relative to the target, and each station's passes.
Writes into --out: nav.png (passes per station; σ and error over time, the approach on its own
panel), nav.json, passes.csv and timeline.csv.
"""

EPILOG = """\
examples:
  tetheropt nav approach_leo --hours 24
  tetheropt nav approach_leo --set navigation.relative_max_range_m=100 --out out/nav/leo-100m
  tetheropt nav approach_geo --hours 6 --set navigation.prior_arc_s=3600
"""


def register(subparsers) -> None:
    p = subparsers.add_parser("nav", help="ground-station passes and the navigation accuracy at the planned capture",
                              description=DESCRIPTION, epilog=EPILOG,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("problem", help="problem file with [[stations]] (and [approach]); a path or a name in problems/")
    p.add_argument("--hours", type=float, default=24.0, help="tracking before the release, hours (default: 24)")
    p.add_argument("--record-s", type=float, default=60.0, metavar="S",
                   help="interval of the timeline (default: 60 s)")
    p.add_argument("--seed", type=int, default=0, help="seed of the measurement noise and the priors (default: 0)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a problem key (repeatable)")
    p.add_argument("--out", help="output folder (default: out/nav/<problem name>)")
    p.set_defaults(func=run)


def run(args) -> int:
    from .. import load_problem
    from ..cli import parse_overrides, resolve_problem_path
    from ..errors import ProblemError
    from .analysis import analyse

    if not args.hours > 0:
        raise ProblemError("--hours", f"must be > 0 (got {args.hours})")
    if not args.record_s > 0:
        raise ProblemError("--record-s", f"must be > 0 (got {args.record_s})")
    problem = load_problem(resolve_problem_path(args.problem), parse_overrides(args.set))
    if not problem.stations:
        raise ProblemError("stations", f"{problem.name} has no [[stations]]: nothing tracks the target")
    result = analyse(problem, args.hours, record_s=args.record_s, seed=args.seed)
    print(result.table())
    out = Path(args.out) if args.out else Path("out") / "nav" / problem.name
    paths = result.write(out)
    print(f"\n{result.wall_s:.1f} s; wrote " + ", ".join(str(p) for p in paths.values()))
    return 0
