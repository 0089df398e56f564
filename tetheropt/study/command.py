"""``tetheropt study`` and ``tetheropt report``: run a study file, write its report."""

from __future__ import annotations

import argparse
from pathlib import Path

STUDY_DESCRIPTION = """\
Run a trade study: every case of STUDY (a studies/*.toml file: base problem, pipeline, grid and/or
Monte-Carlo draws) in parallel, each finished case saved at once in the study folder, so a study
stopped at any point (Ctrl-C, kill -9, a lost worker) resumes where it stopped when run again.
Writes results.csv, results.h5, the kept cases' trajectories and report.html / report.md.

Every case's problem is validated before anything runs; bad input is one line and exit code 2."""

STUDY_EPILOG = """\
examples:
  tetheropt study capture_envelope                      # shipped study, local processes
  tetheropt study capture_envelope --scale full         # the full version the file states
  tetheropt study studies/tether_trade.toml --dask local
  tetheropt study my_study.toml --dask tcp://10.0.0.5:8786 --out out/my_study
  tetheropt report out/studies/capture-envelope"""


def register(subparsers) -> None:
    p = subparsers.add_parser("study", help="run a trade study (parallel, resumable) and write its report",
                              description=STUDY_DESCRIPTION, epilog=STUDY_EPILOG,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("study", help="study file (a path, or the name of a file in studies/)")
    p.add_argument("--out", help="study folder (default: out/studies/<name>[-<scale>])")
    p.add_argument("--scale", metavar="NAME", help="merge the file's [scale.NAME] table (e.g. full)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a base-problem key for every case (repeatable)")
    p.add_argument("--workers", type=int, metavar="N", help="worker processes (default: one a core)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--dask", metavar="ADDRESS",
                   help="run on a Dask scheduler at ADDRESS (tcp://host:8786), or 'local' for a LocalCluster")
    g.add_argument("--serial", action="store_true", help="run the cases one after the other in this process")
    p.add_argument("--retry-failed", action="store_true", help="run failed cases again (default: keep their record)")
    p.add_argument("--max-cases", type=int, metavar="N", help="run at most N new cases, then stop")
    p.add_argument("--no-report", action="store_true", help="do not write the report")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--check", action="store_true",
                   help="validate the study and list its cases; run nothing")
    p.set_defaults(func=cmd_study)

    p = subparsers.add_parser("report", help="write the HTML and Markdown report of a study folder",
                              description="Write report.html (self-contained: plots embedded, opens offline) and"
                                          " report.md into STUDY_DIR from its case files; works on a partly"
                                          " finished study too.")
    p.add_argument("study_dir", help="a study folder written by `tetheropt study`")
    p.set_defaults(func=cmd_report)


def cmd_study(args) -> int:
    from ..cli import parse_overrides
    from .runner import run
    from .cases import format_value
    from .spec import load_study

    study = load_study(args.study, scale=args.scale, overrides=parse_overrides(args.set))
    if args.check:
        print(f"{study.name}: {len(study.cases)} cases ({len(study.unique_cases())} distinct),"
              f" pipeline {study.pipeline}; varied: {', '.join(study.parameters) or 'nothing'}")
        for c in study.cases[:50]:
            shown = ", ".join(f"{k} = {format_value(v)}" for k, v in c.params.items())
            print(f"  case {c.index:4d}  {c.key}  {shown}")
        if len(study.cases) > 50:
            print(f"  ... {len(study.cases) - 50} more")
        return 0
    executor = "serial" if args.serial else f"dask:{args.dask}" if args.dask else "processes"
    out = Path(args.out) if args.out else None
    from .runner import default_out

    folder = out or default_out(study)
    try:
        table = run(study, executor=executor, out=out, workers=args.workers, progress=not args.quiet,
                    report=not args.no_report, retry_failed=args.retry_failed, max_cases=args.max_cases)
    except KeyboardInterrupt:
        print(f"interrupted: finished cases are saved in {folder}/cases; run the same command to resume")
        return 130
    print(f"{table!r}\nwrote {folder}/results.csv, results.h5" + ("" if args.no_report else ", report.html, report.md"))
    failed = [r for r in table.rows if r["status"] == "failed"]
    for r in failed[:10]:
        print(f"  case {r['case']} failed: {r['error']}")
    if len(failed) > 10:
        print(f"  ... {len(failed) - 10} more failed (see results.csv)")
    return 0


def cmd_report(args) -> int:
    from ..errors import TetheroptError
    from .report import write_report

    d = Path(args.study_dir)
    if not (d / "study.json").is_file():
        raise TetheroptError(f"{d}: not a study folder (no study.json; run `tetheropt study` first)")
    html, md = write_report(d)
    print(f"wrote {html} and {md}")
    return 0
