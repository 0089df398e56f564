"""Problem files: loading, dotted overrides, and one ProblemError per bad input naming its key path."""

from pathlib import Path

import numpy as np
import pytest

from tetheropt import Problem, ProblemError, load_problem
from tetheropt.errors import GeometryError

from problem_errors import assert_error, load_error
from tetheropt.sim.model import compile_model

PROBLEMS = Path(__file__).resolve().parent.parent / "problems"
PAPER = PROBLEMS / "paper_capture.toml"
TUMBLING = PROBLEMS / "paper_capture_tumbling.toml"





# ------------------------------------------------------------------- loading


def test_load_paper_capture():
    p = load_problem(PAPER)
    assert isinstance(p, Problem) and p.name == "paper-capture"
    assert p.tether.topology == "x" and p.tether.nodes == 121 and p.robots.count == 4
    assert p.tether.E_pa == 25e9 and p.tether.rho_kg_m3 == 1390.0 and p.tether.xi == 0.3
    assert p.initial.velocity_m_s == (0.0, 15.0, 0.0)
    assert np.allclose(p.target.angular_velocity_rad_s, 0.0)
    assert p.topology.node_count == 121 and p.topology.edge_count == 120
    assert p.orbit.altitude_m == 500e3 and p.orbit.mean_motion_rad_s > 0
    assert p.air_density_kg_m3 > 0  # "auto": exponential atmosphere at 500 km
    assert compile_model(p).stable_dt_s > p.sim.dt_s  # the file's step is stable


def test_load_paper_capture_tumbling():
    p = load_problem(TUMBLING)
    assert p.name == "paper-capture-tumbling"
    assert p.target.angular_velocity_deg_s == (1.0, 0.5, 0.2)
    np.testing.assert_allclose(p.target.angular_velocity_rad_s, np.deg2rad([1.0, 0.5, 0.2]))
    assert p.target.polyhedron.face_normals.shape == (6, 3)


def test_mapping_and_round_trip():
    p = load_problem(PAPER)
    q = load_problem(p.to_dict())
    # compare as data: ``p == q`` raises, the cached ``topology`` (numpy arrays) sits in __dict__
    assert q.to_dict() == p.to_dict()
    assert load_problem({}).tether.topology == "x"  # defaults alone are a valid problem


def test_free_dynamics_and_no_drag():
    p = load_problem(PAPER, {"orbit.dynamics": "free", "aero.density_kg_m3": 0})
    assert p.orbit.mean_motion_rad_s == 0.0 and p.air_density_kg_m3 == 0.0


# ------------------------------------------------------------------- overrides


def test_overrides_dotted_keys():
    p = load_problem(PAPER, {"target.mass_kg": 300, "target.angular_velocity_deg_s": [1, 0.5, 0.2],
                             "tether.nodes": 21, "sim.duration_s": 0.5})
    assert p.target.mass_kg == 300.0 and p.tether.nodes == 21 and p.sim.duration_s == 0.5
    assert p.target.angular_velocity_deg_s == (1.0, 0.5, 0.2)
    assert p.topology.node_count == 21
    base = load_problem(PAPER)
    assert base.target.mass_kg == 200.0  # the file's problem is untouched
    q = base.with_overrides({"robots.mass_kg": 2.5})
    assert q.robots.mass_kg == 2.5 and base.robots.mass_kg == 3.0


def test_override_creates_optional_section():
    p = load_problem(PAPER, {"approach.standoff_m": 4.0})
    assert p.approach is not None and p.approach.standoff_m == 4.0


def test_override_errors_are_validated_too():
    assert_error(load_error(PAPER, {"target.mass_kg": -1}), "target.mass_kg", "> 0", "-1")
    assert_error(load_error(PAPER, {"tether.colour": "red"}), "tether.colour", "unknown key")


def test_override_into_a_value_is_refused():
    assert_error(load_error(PAPER, {"target.mass_kg.value": 3}), "target.mass_kg", "is a value, not a section")


# ------------------------------------------------------------------- bad input, one key path each


def test_unknown_key_top_level():
    err = load_error({"tethers": {"nodes": 5}})
    assert_error(err, "tethers", "unknown key", "tether")  # lists the allowed keys


def test_unknown_key_nested():
    assert_error(load_error({"tether": {"node": 5}}), "tether.node", "unknown key", "nodes")
    assert_error(load_error({"sim": {"dt": 1e-6}}), "sim.dt", "unknown key", "dt_s")


@pytest.mark.parametrize("key, value", [
    ("tether.nodes", "many"),
    ("robots.mass_kg", "heavy"),
    ("robots.grip", "sometimes"),
    ("target.angular_velocity_deg_s", [1.0, 2.0]),
    ("initial.velocity_m_s", "fast"),
])
def test_wrong_type(key, value):
    section, field = key.split(".")
    err = load_error({section: {field: value}})
    assert err.path.startswith(key), str(err)
    assert str(value) in str(err) or "tuple" in err.reason or "input" in err.reason, str(err)


@pytest.mark.parametrize("key, value", [
    ("robots.mass_kg", -3.0), ("robots.mass_kg", 0.0), ("target.mass_kg", 0.0), ("target.mass_kg", -200.0),
    ("tether.arm_length_m", -2.0), ("tether.arm_length_m", 0.0), ("tether.diameter_m", -0.001),
    ("tether.diameter_m", 0.0), ("robots.radius_m", -0.1), ("sim.dt_s", 0.0), ("sim.duration_s", -1.0),
])
def test_non_positive_quantities(key, value):
    section, field = key.split(".")
    assert_error(load_error({section: {field: value}}), key, "must be > 0", repr(value))


def test_nan_and_infinity_in_a_file_are_refused_at_load_naming_the_key(tmp_path):
    """TOML's nan and inf parse as floats; anywhere in a problem (vectors, bounded and unbounded
    numbers, unions, nested lists) they are refused at load with the key path and the value,
    not accepted to show up later as a diverged run."""
    f = tmp_path / "nan.toml"
    f.write_text("[initial]\nvelocity_m_s = [nan, 15.0, 0.0]\n")
    assert_error(load_error(f), "initial.velocity_m_s[0]", "must be finite", "nan")
    f.write_text("[tether]\ndiameter_m = inf\n")  # (> 0, yet not a diameter)
    assert_error(load_error(f), "tether.diameter_m", "must be finite", "inf")
    f.write_text('[target]\nshape = "polyhedron"\nvertices_m = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, -inf]]\n')
    assert_error(load_error(f), "target.vertices_m[3][2]", "must be finite", "-inf")
    for key, value, path in [("initial.yaw_deg", float("-inf"), "initial.yaw_deg"),
                             ("target.size_m", [1.0, float("nan"), 1.0], "target.size_m[1]"),
                             ("target.size_m", float("inf"), "target.size_m"),
                             ("approach.duration_s", [60.0, float("inf")], "approach.duration_s[1]"),
                             ("approach.direction", [0.0, float("nan"), 1.0], "approach.direction[1]"),
                             ("contact.stiffness", float("inf"), "contact.stiffness"),
                             ("robots.count", float("nan"), "robots.count"),
                             ("sim.energy_growth_limit", float("inf"), "sim.energy_growth_limit")]:
        assert_error(load_error(PAPER, {key: value}), path, "must be finite")


def test_negative_size_and_ratio():
    assert_error(load_error({"target": {"size_m": [1.0, -1.0, 1.0]}}), "target.size_m[1]", "> 0")
    assert_error(load_error({"tether": {"damping_ratio": -0.1}}), "tether.damping_ratio", ">= 0")
    assert_error(load_error({"friction": {"static": 0.3, "dynamic": 0.5}}), "friction.dynamic", "must not exceed")


def test_non_convex_polyhedron():
    cube = [[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)]
    err = load_error({"target": {"shape": "polyhedron", "vertices_m": cube + [[0.0, 0.0, 0.0]]}})
    assert isinstance(err, GeometryError)
    assert_error(err, "target.vertices_m", "point 8")


@pytest.mark.parametrize("verts, word", [
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], "coplanar"),  # flat: no volume
    ([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]], "coplanar"),  # collinear
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 0, 0]], "coincide"),
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], "at least 4"),
])
def test_degenerate_polyhedron(verts, word):
    err = load_error({"target": {"shape": "polyhedron", "vertices_m": verts}})
    assert_error(err, "target.vertices_m", word)


def test_polyhedron_keys_must_match_shape():
    assert_error(load_error({"target": {"shape": "polyhedron"}}), "target.vertices_m", "required")
    assert_error(load_error({"target": {"vertices_m": [[0, 0, 0]] * 4}}), "target.vertices_m", "only used")


def test_valid_polyhedron_loads():
    tet = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]
    p = load_problem({"target": {"shape": "polyhedron", "vertices_m": tet}})
    assert len(p.target.polyhedron.faces) == 4


@pytest.mark.parametrize("over, path, word", [
    ({"tether.topology": "line", "robots.count": 2, "tether.nodes": 1}, "tether.nodes", "at least 2"),
    ({"tether.nodes": 3}, "tether.nodes", "1 + 4"),
    ({"tether.nodes": 122}, "tether.nodes", "1 + 4"),
    ({"tether.topology": "star", "robots.count": 3, "tether.nodes": 8}, "tether.nodes", "1 + 3"),
    ({"tether.topology": "line", "robots.count": 3, "tether.nodes": 5}, "robots.count", "exactly 2"),
    ({"robots.count": 3, "tether.nodes": 10}, "robots.count", "'x' has 4 robots"),
    ({"tether.topology": "none", "robots.count": 2, "tether.nodes": 5}, "tether.nodes", "must be 2"),
])
def test_too_few_nodes_for_topology(over, path, word):
    assert_error(load_error({}, over), path, word)


def test_unknown_topology():
    assert_error(load_error({}, {"tether.topology": "mesh"}), "tether.topology", "must be one of", "mesh")


def test_dt_too_large_refused_by_compile_model():
    p = load_problem(PAPER, {"sim.dt_s": 1e-4})
    with pytest.raises(ProblemError) as info:
        compile_model(p)
    err = info.value
    assert err.path == "sim.dt_s" and str(err).startswith("sim.dt_s: ")
    bound = compile_model(p, check_dt=False).stable_dt_s
    assert "largest stable step" in err.reason and f"{bound:.3g}" in err.reason
    compile_model(p.with_overrides({"sim.dt_s": 0.95 * bound}))  # just below: accepted


def test_output_rate_against_dt():
    assert_error(load_error({"sim": {"dt_s": 0.1, "output_rate_hz": 200.0}}), "sim.output_rate_hz", "shorter than dt_s")


def test_unknown_material():
    assert_error(load_error({"tether": {"material": "unobtainium"}}), "tether.material", "must be one of", "unobtainium")
    assert_error(load_error({"robots": {"material": "wood"}}), "robots.material", "must be one of")
    assert_error(load_error({"target": {"material": "cheese"}}), "target.material", "must be one of")


def test_custom_material_needs_values():
    assert_error(load_error({"tether": {"material": "custom", "youngs_modulus_pa": 1e9}}),
                  "tether.density_kg_m3", "required with material 'custom'")


def test_bad_quaternion_and_normal():
    assert_error(load_error({"target": {"attitude_quat": [1, 1, 0, 0]}}), "target.attitude_quat", "unit quaternion")
    assert_error(load_error({"initial": {"normal": [0, 0, 0]}}), "initial.normal", "non-zero")


def test_missing_and_invalid_files(tmp_path):
    err = load_error(tmp_path / "nope.toml")
    assert "not found" in str(err)
    bad = tmp_path / "bad.toml"
    bad.write_text("[tether\nnodes = 3")
    assert "not valid TOML" in str(load_error(bad))


# ------------------------------------------------------------------- immutability


def test_problem_is_frozen():
    p = load_problem(PAPER)
    with pytest.raises((TypeError, ValueError)):
        p.name = "other"
    with pytest.raises((TypeError, ValueError)):
        p.robots.mass_kg = 5.0
    with pytest.raises((TypeError, ValueError)):
        p.tether.nodes = 5
    with pytest.raises(TypeError):
        p.initial.velocity_m_s[1] = 0.0  # tuples, not lists
    assert p.robots.mass_kg == 3.0


def test_problem_equality_by_value_after_caching():
    """Two loads of one file are equal and hash alike, also after their topology and target geometry
    (cached arrays) were built; a changed key makes them differ."""
    p, q = load_problem(PAPER), load_problem(PAPER)
    _ = p.topology, q.topology
    assert p == q and hash(p) == hash(q) and len({p, q}) == 1
    assert p != p.with_overrides({"sim.duration_s": 1.0})
    assert p.tether == q.tether and p.tether != p.with_overrides({"tether.damping_ratio": 0.1}).tether
