"""The command line: --help teaches every subcommand, bad input is one line + exit 2, runs write outputs."""

from __future__ import annotations

import json

import pytest

from tetheropt.cli import build_parser, main, parse_overrides


def test_every_subcommand_has_help(capsys):
    """`tetheropt COMMAND --help` exits 0 and describes the command."""
    parser = build_parser()
    commands = parser._subparsers._group_actions[0].choices  # noqa: SLF001 - argparse has no public API
    assert {"demo", "simulate", "show", "validate"} <= set(commands)
    for name in commands:
        with pytest.raises(SystemExit) as exc:
            main([name, "--help"])
        assert exc.value.code == 0
        assert len(capsys.readouterr().out) > 200


def test_overrides_parse_as_toml_values():
    """--set values are TOML: numbers, arrays, booleans; bare words stay strings."""
    got = parse_overrides(["a.b=1.5", "c=[1, 0.5, 0.2]", "d=true", "e=hertz", 'f="x"'])
    assert got == {"a.b": 1.5, "c": [1, 0.5, 0.2], "d": True, "e": "hertz", "f": "x"}


@pytest.mark.parametrize("argv, needle", [
    (["simulate", "paper_capture", "--set", "tether.colour=1"], "tether.colour: unknown key"),
    (["simulate", "paper_capture", "--set", "tether.diameter_m=-0.001"], "tether.diameter_m: must be > 0"),
    (["simulate", "paper_capture", "--set", "sim.dt_s=2e-5"], "sim.dt_s:"),
    (["simulate", "no_such_problem"], "problem file not found"),
    (["simulate", "paper_capture", "--set", "tether.material=unobtainium"], "tether.material"),
    (["show", "no_such_file.h5"], "not a readable HDF5 file"),
])
def test_bad_input_is_one_line_and_exit_2(argv, needle, capsys):
    """A TetheroptError is printed as one line on stderr with the key path, exit code 2."""
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and needle in err, err


@pytest.mark.parametrize("text, needle", [
    ("[initial]\nvelocity_m_s = [nan, 15.0, 0.0]\n", "initial.velocity_m_s[0]: must be finite (got nan)"),
    ("[target]\nangular_velocity_deg_s = [0.0, inf, 0.0]\n", "target.angular_velocity_deg_s[1]: must be finite (got inf)"),
])
def test_nan_or_inf_in_a_problem_file_is_refused_at_load_with_exit_2(tmp_path, text, needle, capsys):
    """A problem file with a NaN or an infinity: one line naming the key, exit 2, nothing simulated."""
    f = tmp_path / "bad.toml"
    f.write_text(text)
    out = tmp_path / "run"
    assert main(["simulate", str(f), "--quiet", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and needle in err, err
    assert not out.exists()


@pytest.mark.parametrize("override, needle", [
    ("initial.velocity_m_s=[nan, 15, 0]", "initial.velocity_m_s[0]: must be finite (got nan)"),
    ("tether.diameter_m=nan", "tether.diameter_m: must be finite (got nan)"),
    ("robots.max_thrust_n=inf", "robots.max_thrust_n: must be finite (got inf)"),
    ("target.mass_kg=-inf", "target.mass_kg: must be finite (got -inf)"),
])
def test_set_nan_or_inf_is_refused_with_exit_2(override, needle, capsys):
    """--set values are TOML, so nan and inf parse as floats: refused like a file's, exit 2."""
    assert parse_overrides([override])
    assert main(["simulate", "paper_capture", "--quiet", "--set", override]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and needle in err, err


def test_simulate_then_show(tmp_path, capsys):
    """simulate writes trajectory.h5, pictures and metrics; show reads them back with the same metrics."""
    out = tmp_path / "run"
    assert main(["simulate", "paper_capture", "--quiet", "--out", str(out), "--set", "sim.duration_s=0.02"]) == 0
    for name in ("trajectory.h5", "snapshots.png", "energy.png", "metrics.json"):
        assert (out / name).stat().st_size > 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["captured"] is False and metrics["duration_s"] == pytest.approx(0.02)
    capsys.readouterr()
    assert main(["show", str(out / "trajectory.h5")]) == 0
    assert "max_tension_n" in capsys.readouterr().out


def test_a_closed_pipe_stops_the_listing_quietly():
    """`tetheropt study X --check | head -1`: the reader closes the pipe before the command has
    written; the command stops with SIGPIPE's shell status (141) and no traceback."""
    import subprocess
    import sys

    code = "import sys; from tetheropt.cli import main; sys.exit(main(['study', 'capture_envelope', '--check']))"
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # the reader goes away before the listing is written
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 141
    assert "Traceback" not in err and "BrokenPipe" not in err, err


def test_long_runs_show_the_docking_and_the_hold_in_their_snapshots():
    """Snapshots of a short run are the impact's first seconds and the end; of a 25 s active
    capture, the impact, the docking, the start of the hold and the end (at most six panels)."""
    from tetheropt.cli import snapshot_times

    assert snapshot_times(1.0) == [0.0, 0.2, 0.35, 0.6, 1.0]
    assert snapshot_times(6.0) == [0.0, 0.2, 0.35, 0.6, 1.5, 3.0, 6.0]
    held = snapshot_times(25.0, 17.9)
    assert held == [0.0, 0.35, 1.5, 0.5 * (1.5 + 17.9), 17.9, 25.0]
    assert snapshot_times(25.0)[4] == 14.0 and len(snapshot_times(25.0, float("nan"))) == 6
