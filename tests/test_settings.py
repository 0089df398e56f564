"""Solver and MPC settings files: validated as problem files are (pydantic, one error format),
every error naming the key path and the reason."""

import dataclasses

import pytest

from tetheropt import ProblemError
from tetheropt.mpc import MPCSettings, SettingsError, load_settings
from tetheropt.plan import SolverSettings, load_solver
from tetheropt.problem import format_validation_error


@pytest.mark.parametrize("name", ["ipopt", "ipopt_fast"])
def test_shipped_solver_files_load(name):
    st = load_solver(name)
    assert isinstance(st, SolverSettings) and st.tether_model == "quasi-static"
    assert isinstance(st.ipopt["tol"], float) and st.ipopt["linear_solver"] == "mumps"


def test_shipped_mpc_settings_load():
    s = load_settings()
    assert isinstance(s, MPCSettings) and s.horizon == 30 and s.osqp["check_termination"] == 10


@pytest.mark.parametrize("text, message", [
    ("[solver]\n", r"^solver: unknown key \(allowed here: ipopt, transcription, warm_start\)$"),
    ("[transcription]\nsubstep = 2\n", r"^transcription\.substep: unknown key \(allowed here: cold_predictor,"),
    ("[ipopt]\ntolerance = 1e-6\n", r"^ipopt\.tolerance: unknown key \(allowed here: acceptable_constr_viol_tol,"),
    ("[warm_start]\nmu_initt = 1e-6\n", r"^warm_start\.mu_initt: unknown key"),
    ("[transcription]\nradau_stages = 4\n", r"^transcription\.radau_stages: must be one of 1, 2 or 3 \(got 4\)$"),
    ("[transcription]\nradau_stages = true\n", r"^transcription\.radau_stages: must be one of 1, 2 or 3 \(got True\)$"),
    ("[transcription]\nintervals = 1\n", r"^transcription\.intervals: must be >= 2 \(got 1\)$"),
    ("[transcription]\nsubsteps = 0\n", r"^transcription\.substeps: must be 'auto' or an integer >= 1 \(got 0\)$"),
    ("[transcription]\ntether_model = 'elastic'\n",
     r"^transcription\.tether_model: must be one of 'quasi-static' or 'dynamic' \(got 'elastic'\)$"),
    ("[transcription]\nsmoothing_m = nan\n", r"^transcription\.smoothing_m: must be finite \(got nan\)$"),
    ("[transcription]\nexpand = 'yes'\n", r"^transcription\.expand: must be true, false, 'auto' or 'structured'"),
    ("[ipopt]\nmax_iter = 2.5\n", r"^ipopt\.max_iter: input should be a valid integer \(got 2\.5\)$"),
    ("[ipopt]\ntol = 'small'\n", r"^ipopt\.tol: input should be a valid number \(got 'small'\)$"),
])
def test_bad_solver_file_names_the_key_and_the_reason(tmp_path, text, message):
    f = tmp_path / "solver.toml"
    f.write_text(text)
    with pytest.raises(ProblemError, match=message):
        load_solver(f)


def test_solver_file_values_keep_their_types():
    """Integers where IPOPT takes a number become floats (as IPOPT is given them), over the
    defaults; replacing a field validates it."""
    st = load_solver({"ipopt": {"max_iter": 5, "tol": 1}, "transcription": {"smoothing_m": 1}})
    assert st.ipopt["tol"] == 1.0 and isinstance(st.ipopt["tol"], float) and isinstance(st.smoothing_m, float)
    assert st.ipopt["max_iter"] == 5 and st.ipopt["linear_solver"] == "mumps"
    assert dataclasses.replace(st, integrator="radau").integrator == "radau"
    with pytest.raises(ValueError):
        dataclasses.replace(st, integrator="euler")


@pytest.mark.parametrize("text, message", [
    ("[osqp_options]\n", r"^osqp_options: unknown key \(allowed here: mpc, osqp, reel_in\)$"),
    ("[mpc]\nhorizn = 30\n", r"^mpc\.horizn: unknown key \(allowed here: accept_inaccurate,"),
    ("[osqp]\neps_abss = 1e-3\n", r"^osqp\.eps_abss: unknown OSQP setting$"),
    ("[mpc]\nrate_hz = -50.0\n", r"^mpc\.rate_hz: must be > 0\.0 \(got -50\.0\)$"),
    ("[mpc]\naccept_inaccurate = 'no'\n", r"^mpc\.accept_inaccurate: input should be a valid boolean \(got 'no'\)$"),
    ("[mpc]\nwarm_start = 'guess'\n", r"^mpc\.warm_start: must be one of 'predict', 'shift', 'previous' or 'none'"),
])
def test_bad_mpc_settings_file_names_the_key_and_the_reason(tmp_path, text, message):
    f = tmp_path / "mpc.toml"
    f.write_text(text)
    with pytest.raises(SettingsError, match=message):
        load_settings(f)


def test_one_formatter_for_every_file():
    """The formatter of problem files is the public one the settings use; it takes the error
    class and the key path of the validated section."""
    err = {"type": "greater_than", "loc": ("horizon",), "ctx": {"gt": 0}, "input": -1, "msg": ""}
    e = format_validation_error(err, SettingsError, "mpc.")
    assert isinstance(e, SettingsError) and str(e) == "mpc.horizon: must be > 0 (got -1)"
