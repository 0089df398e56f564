"""Where a simulator step spends its time: `perf` samples of the numba kernels, mapped to functions
and to source lines.

numba's compiled code is anonymous to `perf`. This script compiles the kernels afresh with debug
information (``NUMBA_DEBUGINFO=1``, into a private ``NUMBA_CACHE_DIR``), so that each compiled
function's address and object code are known in this process. It samples the process with
`perf record` while the paper capture runs from a chosen state (its wrap at 0.55 s by default).
Each sample's address is mapped to its function, and through ``addr2line`` on that function's
object code to a source line.

Debug information keeps some functions from being inlined (``friction_solve`` is then a call of
its own), so the shares are indicative: compare them with ``benchmarks/sim_step.py``'s times, not
with each other across builds. Needs Linux `perf` and binutils' `addr2line` and `nm`.

    python benchmarks/profile_kernel.py [--at 0.55] [--steps 40000] [--lines 30]
    python benchmarks/profile_kernel.py --scenario "physical tumbling, active" --at 14
"""

from __future__ import annotations

import argparse
import bisect
import collections
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def compiled_functions():
    """(address, name, object code, symbol) of every compiled overload of tetheropt.sim's kernels."""
    found = []
    for mod_name in [m for m in list(sys.modules) if m.startswith("tetheropt.sim.")]:
        mod = sys.modules[mod_name]
        for name in dir(mod):
            disp = getattr(mod, name)
            if not hasattr(disp, "overloads") or getattr(getattr(disp, "py_func", None), "__module__", None) != mod_name:
                continue
            for cres in disp.overloads.values():
                symbol = cres.fndesc.llvm_func_name
                try:
                    address = cres.library.get_pointer_to_function(symbol)
                    obj = cres.library._get_compiled_object()  # kept for the cache: compiled here
                except Exception:
                    continue
                if address:
                    found.append((address, f"{mod_name.split('.')[-1]}.{name}", obj, symbol))
    return sorted(found, key=lambda f: f[0])


def source_lines(obj: bytes, symbol: str, offsets: collections.Counter, workdir: Path) -> collections.Counter:
    """Samples per source line of one function: its sample offsets through addr2line on its object."""
    path = workdir / f"{abs(hash(symbol))}.o"
    path.write_bytes(obj)
    nm = subprocess.run(["nm", str(path)], capture_output=True, text=True).stdout.splitlines()
    start = next((int(line.split()[0], 16) for line in nm if line.endswith(" " + symbol)), 0)
    offs = sorted(offsets)
    out = subprocess.run(["addr2line", "-e", str(path), "-j", ".ltext"] + [hex(start + o) for o in offs],
                         capture_output=True, text=True).stdout.splitlines()
    lines = collections.Counter()
    for o, where in zip(offs, out):
        lines[where.replace(str(ROOT) + "/", "")] += offsets[o]
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--problem", default=str(ROOT / "problems" / "paper_capture.toml"))
    ap.add_argument("--scenario", help="a column of the demo (tetheropt.cli.DEMO_SCENARIOS, e.g. 'physical tumbling,"
                    " active'): its problem and overrides, flown to --at under its capture controller")
    ap.add_argument("--at", type=float, default=0.55, help="simulated s run untimed before sampling")
    ap.add_argument("--steps", type=int, default=40000, help="steps sampled")
    ap.add_argument("--frequency", type=int, default=4000, help="perf samples per second")
    ap.add_argument("--lines", type=int, default=30, help="source lines listed")
    args = ap.parse_args()
    for tool in ("perf", "addr2line", "nm"):
        if shutil.which(tool) is None:
            sys.exit(f"profile_kernel: needs '{tool}' on PATH (Linux perf, binutils)")
    workdir = Path(tempfile.mkdtemp(prefix="tetheropt-profile-"))
    os.environ["NUMBA_DEBUGINFO"] = "1"
    os.environ["NUMBA_CACHE_DIR"] = str(workdir / "numba")  # a fresh compile: the object code is kept
    sys.path.insert(0, str(ROOT))
    import numpy as np

    import tetheropt
    from tetheropt.sim import Simulator

    if args.scenario:
        from tetheropt.capture import controller_for
        from tetheropt.cli import DEMO_SCENARIOS

        found = [d for d in DEMO_SCENARIOS if d[0] == args.scenario]
        if not found:
            sys.exit(f"profile_kernel: --scenario: no demo column {args.scenario!r}; the columns are "
                     + ", ".join(repr(d[0]) for d in DEMO_SCENARIOS))
        _, file, overrides = found[0]
        problem = tetheropt.load_problem(ROOT / "problems" / file, overrides)
    else:
        problem = tetheropt.load_problem(args.problem)
    sim = Simulator(problem)
    t0 = time.perf_counter()
    if args.scenario:  # the commands of its controller, then held while sampled
        sim.run(controller_for(problem), duration_s=args.at, progress=False)
    else:
        sim.advance(max(1, int(round(args.at / problem.sim.dt_s))))
    print(f"compiled and ran to {sim.state.t:.3f} s in {time.perf_counter() - t0:.1f} s; contacts"
          f" {np.count_nonzero(sim.state.node_depth)} nodes + {np.count_nonzero(sim.state.seg_depth)} segments")
    data = workdir / "perf.data"
    perf = subprocess.Popen(["perf", "record", "-q", "-F", str(args.frequency), "-p", str(os.getpid()), "-o",
                             str(data)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(1.0)  # perf attaches
    t0 = time.perf_counter()
    sim.advance(args.steps)
    wall = time.perf_counter() - t0
    perf.send_signal(signal.SIGINT)
    perf.wait()
    functions = compiled_functions()
    starts = [f[0] for f in functions]
    ips = [int(x, 16) for x in subprocess.run(["perf", "script", "-i", str(data), "-F", "ip"], capture_output=True,
                                              text=True).stdout.split()]
    per_function = collections.Counter()
    offsets = collections.defaultdict(collections.Counter)
    for ip in ips:
        k = bisect.bisect_right(starts, ip) - 1
        if k >= 0 and ip - starts[k] < 0x100000:
            per_function[k] += 1
            offsets[k][ip - starts[k]] += 1
        else:
            per_function[-1] += 1
    total = max(1, len(ips))
    print(f"{args.steps} steps in {wall:.2f} s ({wall / args.steps * 1e6:.2f} µs a step with debug information);"
          f" {len(ips)} samples\n\nfunction (share of samples)")
    for k, n in per_function.most_common(15):
        print(f"  {100 * n / total:5.1f} %  {'other (Python, libraries)' if k < 0 else functions[k][1]}")
    lines = collections.Counter()
    for k in offsets:
        lines.update(source_lines(functions[k][2], functions[k][3], offsets[k], workdir))
    print("\nsource line (share of samples; ? = no line information)")
    for where, n in lines.most_common(args.lines):
        print(f"  {100 * n / total:5.1f} %  {where}")
    shutil.rmtree(workdir, ignore_errors=True)


if __name__ == "__main__":
    main()
