"""Installable anywhere: the wheel built from the source tree, installed into a fresh environment,
finds its shipped problems, solvers and studies by name from an empty folder, and flies
``tetheropt simulate paper_capture`` there; an editable install of the same tree finds them too.

The fresh environment gets tetheropt's dependencies through a ``.pth`` line naming the site-packages
folder of the interpreter running the tests (a plain path line: that folder's own ``.pth`` files,
among them the development checkout's editable finder, are not executed), so nothing is downloaded
and the tetheropt that imports is the installed one — each test checks that.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import venv
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SOURCES = ("pyproject.toml", "setup.py", "README.md", "tetheropt", "problems", "solvers", "studies")
SHIPPED = {kind: sorted(p.stem for p in (ROOT / kind).glob("*.toml")) for kind in ("problems", "solvers", "studies")}


def _copy_sources(dest: Path) -> Path:
    """The source tree as it is on disk (not a git revision), without caches and build output."""
    dest.mkdir(parents=True)
    for name in SOURCES:
        src = ROOT / name
        if src.is_dir():
            shutil.copytree(src, dest / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc", "*.nbi", "*.nbc"))
        else:
            shutil.copy2(src, dest / name)
    return dest


def _env(tmp: Path) -> tuple[Path, dict]:
    """A fresh virtual environment (no pip of its own) whose only tetheropt is what gets installed in it."""
    env_dir = tmp / "env"
    venv.EnvBuilder(with_pip=False, clear=True).create(env_dir)
    python = env_dir / "bin" / "python"
    site = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          check=True, capture_output=True, text=True).stdout.strip()
    deps = dict.fromkeys([sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]])
    (Path(site) / "_tetheropt_test_dependencies.pth").write_text("".join(f"{d}\n" for d in deps))
    environ = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    environ.update(PATH=f"{env_dir / 'bin'}{os.pathsep}{environ.get('PATH', '')}", MPLBACKEND="Agg",
                   NUMBA_CACHE_DIR=str(tmp / "numba_cache"), PYTHONNOUSERSITE="1")
    return env_dir, environ


def _pip(env_dir: Path, environ: dict, *args: str, cwd: Path) -> None:
    """pip of the interpreter running the tests, acting on the fresh environment (offline: --no-deps)."""
    res = subprocess.run([sys.executable, "-m", "pip", "--python", str(env_dir / "bin" / "python"), "--quiet",
                          "--disable-pip-version-check", *args], cwd=cwd, env=environ, capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr


class Installed:
    def __init__(self, env_dir: Path, environ: dict, work: Path):
        self.env_dir, self.environ, self.work = env_dir, environ, work

    def run(self, *args: str, timeout: float = 600) -> subprocess.CompletedProcess:
        """Run a program of the environment (``python``, ``tetheropt``) from the empty working folder."""
        exe = self.env_dir / "bin" / args[0]
        return subprocess.run([str(exe), *args[1:]], cwd=self.work, env=self.environ, capture_output=True, text=True,
                              timeout=timeout)

    def python(self, code: str):
        """Run ``code`` (which sets ``out``) in the environment's interpreter; returns ``out``."""
        res = self.run("python", "-c", f"import json\n{code}\nprint(json.dumps(out))")
        assert res.returncode == 0, res.stderr
        return json.loads(res.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("wheel")
    src = _copy_sources(tmp / "src")
    res = subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--no-build-isolation",
                          "--disable-pip-version-check", "-w", str(tmp / "dist"), str(src)],
                         cwd=tmp, capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr
    (found,) = (tmp / "dist").glob("tetheropt-*.whl")
    return found


@pytest.fixture(scope="module")
def installed(wheel, tmp_path_factory) -> Installed:
    tmp = tmp_path_factory.mktemp("installed")
    env_dir, environ = _env(tmp)
    _pip(env_dir, environ, "install", "--no-deps", str(wheel), cwd=tmp)
    work = tmp / "empty"
    work.mkdir()
    return Installed(env_dir, environ, work)


def test_wheel_holds_every_package_and_shipped_file(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for kind, stems in SHIPPED.items():
        assert stems, f"no {kind} in the source tree"
        for stem in stems:
            assert f"tetheropt/{kind}/{stem}.toml" in names
    packages = [p.parent.relative_to(ROOT).as_posix() for p in (ROOT / "tetheropt").rglob("__init__.py")
                if "__pycache__" not in p.parts]
    missing = [p for p in packages if f"{p}/__init__.py" not in names]
    assert missing == [], f"packages left out of the wheel: {missing}"


def test_installed_wheel_is_what_imports_and_finds_its_files_by_name(installed):
    out = installed.python(
        "import tetheropt\n"
        "from tetheropt.resources import shipped_dir, shipped_names\n"
        "from tetheropt import load_problem\n"
        "from tetheropt.mpc import load_settings\n"
        "from tetheropt.plan import load_solver\n"
        "from tetheropt.study import load_study\n"
        "from tetheropt.cli import DEMO_SCENARIOS, resolve_problem_path\n"
        "from tetheropt.resources import shipped\n"
        "from tetheropt.validation.problems import shipped_problem\n"
        "out = {'file': tetheropt.__file__,\n"
        "       'dirs': {k: str(shipped_dir(k)) for k in ('problems', 'solvers', 'studies')},\n"
        "       'names': {k: shipped_names(k) for k in ('problems', 'solvers', 'studies')},\n"
        "       'problems': [load_problem(n).name for n in shipped_names('problems')],\n"
        "       'studies': [load_study(n).name for n in shipped_names('studies')],\n"
        "       'cli': str(resolve_problem_path('paper_capture')),\n"
        "       'demo': [shipped('problems', f) is not None for _, f, _ in DEMO_SCENARIOS],\n"
        "       'validation': shipped_problem('paper_capture_physical', {}).name,\n"
        "       'mpc': type(load_settings()).__name__,\n"
        "       'solver': type(load_solver('ipopt_fast')).__name__}")
    env = str(installed.env_dir.resolve())
    assert out["file"].startswith(env), f"imported {out['file']}, not the installed wheel"
    for kind, folder in out["dirs"].items():
        assert folder.startswith(env) and folder.endswith(f"tetheropt/{kind}")
    assert out["names"] == SHIPPED
    assert len(out["problems"]) == len(SHIPPED["problems"]) and len(out["studies"]) == len(SHIPPED["studies"])
    assert out["cli"].startswith(env) and out["cli"].endswith("paper_capture.toml")
    assert out["demo"] and all(out["demo"])
    assert out["mpc"] == "MPCSettings" and out["solver"] == "SolverSettings"


def test_installed_commands_run_and_find_shipped_files_from_an_empty_folder(installed):
    res = installed.run("tetheropt", "--help")
    assert res.returncode == 0 and "simulate" in res.stdout, res.stderr
    commands = [line.split()[0] for line in res.stdout.split("positional arguments:")[1].split("options:")[0]
                .splitlines()[2:] if line.startswith("    ") and not line.startswith("     ")]
    assert {"demo", "simulate", "validate", "plan", "track", "study"} <= set(commands)
    codes = installed.python(  # every command's --help, in one interpreter
        "import contextlib, io\nfrom tetheropt.cli import main\nout = {}\n"
        f"for cmd in {commands!r}:\n"
        "    with contextlib.redirect_stdout(io.StringIO()):\n"
        "        try:\n            out[cmd] = main([cmd, '--help'])\n"
        "        except SystemExit as exc:\n            out[cmd] = exc.code")
    assert codes == {cmd: 0 for cmd in commands}
    res = installed.run("tetheropt", "study", "capture_envelope", "--check")
    assert res.returncode == 0, res.stdout + res.stderr
    res = installed.run("tetheropt", "simulate", "no_such_problem")
    assert res.returncode == 2
    assert f"problem file not found: no_such_problem (shipped: {', '.join(SHIPPED['problems'])})" in res.stderr
    assert list(installed.work.iterdir()) == [], "a command wrote into the working folder"


def test_a_file_given_by_the_user_wins_over_the_shipped_name(installed):
    (installed.work / "paper_capture.toml").write_text('name = "mine"\n')
    try:
        out = installed.python("from tetheropt import load_problem\nout = load_problem('paper_capture.toml').name")
    finally:
        (installed.work / "paper_capture.toml").unlink()
    assert out == "mine"


@pytest.mark.slow
def test_installed_wheel_simulates_paper_capture_from_an_empty_folder(installed, tmp_path):
    """The whole path a new user takes: the shipped problem by name, the numba kernels compiled in
    the fresh environment (minutes: nothing is cached there), the capture flown and its files
    written; then a verification case on the same kernels."""
    out = tmp_path / "capture"
    res = installed.run("tetheropt", "simulate", "paper_capture", "--set", "sim.duration_s=0.01", "--out", str(out),
                        "--quiet", timeout=1200)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "captured" in res.stdout
    assert {"trajectory.h5", "metrics.json"} <= {p.name for p in out.iterdir()}
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["captured"] is False and metrics["max_tension_n"] >= 0  # 10 ms: the net is still flying
    res = installed.run("tetheropt", "validate", "--only", "hcw_drift", timeout=1200)
    assert res.returncode == 0 and "1 passed, 0 failed" in res.stdout, res.stdout + res.stderr
    assert list(installed.work.iterdir()) == []


def test_editable_install_finds_the_source_tree_files(tmp_path):
    """`pip install -e` of a source tree: the names resolve to that tree's problems/, solvers/ and studies/."""
    src = _copy_sources(tmp_path / "src")
    env_dir, environ = _env(tmp_path)
    _pip(env_dir, environ, "install", "--no-deps", "--no-build-isolation", "-e", str(src), cwd=tmp_path)
    work = tmp_path / "empty"
    work.mkdir()
    out = Installed(env_dir, environ, work).python(
        "import tetheropt\nfrom tetheropt.resources import shipped, shipped_dir, shipped_names\n"
        "out = [tetheropt.__file__, str(shipped_dir('studies')), str(shipped('problems', 'paper_capture')),"
        " shipped_names('solvers')]")
    assert out[0] == str(src / "tetheropt" / "__init__.py")
    assert out[1] == str(src / "studies")
    assert out[2] == str(src / "problems" / "paper_capture.toml")
    assert out[3] == SHIPPED["solvers"]
