"""One import, every entry point: ``import tetheropt`` is light, and every public name of the top
level (subpackages, classes, errors) resolves on first access in a fresh interpreter, whatever was
imported before it."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

import tetheropt

SUBPACKAGES = ["aero", "capture", "geometry", "materials", "metrics", "mpc", "nav", "orbit", "plan", "problem", "resources",
               "sim", "study", "symbolic", "topology", "validation", "viz"]
CLASSES = {"Problem": "tetheropt.problem", "Plan": "tetheropt.plan.result", "Trajectory": "tetheropt.sim.trajectory"}
ERRORS = ["TetheroptError", "ProblemError", "GeometryError", "SimulationDiverged", "PlanFailed", "StudyError",
          "SettingsError", "PlanMismatch"]
# The entry points the README and the docs call after a plain `import tetheropt`.
ENTRY_POINTS = {"plan": ["approach", "verify", "reel_in", "load_solver", "Plan"], "mpc": ["fly", "Tracker", "load_settings"],
                "study": ["run", "load_study"], "sim": ["simulate", "Simulator", "Trajectory", "restart"],
                "nav": ["GaussianNav"], "viz": ["plot_snapshots"], "validation": ["CHECKS", "run_checks"],
                "symbolic": ["FormationModel"]}
HEAVY = ("numpy", "scipy", "pydantic", "numba", "casadi", "osqp", "h5py", "matplotlib", "control")


def _fresh(code: str) -> dict:
    """Run ``code`` (which sets ``out``) in a new interpreter and return ``out``."""
    script = f"import json, sys\nimport tetheropt\n{code}\nprint(json.dumps(out))"
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout.strip().splitlines()[-1])


def test_import_tetheropt_loads_no_numerical_library():
    """`import tetheropt` imports none of the heavy libraries: they load with the first name that needs them."""
    out = _fresh(f"out = sorted(m for m in {HEAVY!r} if m in sys.modules)")
    assert out == []


@pytest.mark.parametrize("name", SUBPACKAGES)
def test_subpackage_resolves_in_a_fresh_interpreter(name):
    attrs = ENTRY_POINTS.get(name, [])
    out = _fresh(f"m = tetheropt.{name}\n"
                 f"out = {{'name': m.__name__, 'attrs': [a for a in {attrs!r} if hasattr(m, a)]}}")
    assert out == {"name": f"tetheropt.{name}", "attrs": attrs}


@pytest.mark.parametrize("name", sorted(CLASSES) + ERRORS)
def test_top_level_class_resolves_in_a_fresh_interpreter(name):
    out = _fresh(f"c = tetheropt.{name}\nout = [c.__name__, c.__module__, issubclass(c, tetheropt.TetheroptError)]")
    assert out[0] == name
    if name in CLASSES:
        assert out[1] == CLASSES[name]
    else:
        assert out[2], f"{name} is not a TetheroptError"


def test_dir_lists_every_lazy_name_and_all_resolves():
    names = dir(tetheropt)
    for n in SUBPACKAGES + list(CLASSES) + ERRORS + ["load_problem", "simulate", "assess", "__version__"]:
        assert n in names
    missing = [n for n in tetheropt.__all__ if not hasattr(tetheropt, n)]
    assert missing == []


def test_unknown_attribute_is_an_attribute_error():
    with pytest.raises(AttributeError, match="has no attribute 'nope'"):
        tetheropt.nope  # noqa: B018
