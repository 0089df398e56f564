"""Shipped files by name (:mod:`tetheropt.resources`): the one lookup every loader uses."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from tetheropt import ProblemError, load_problem
from tetheropt.mpc import SettingsError, load_settings
from tetheropt.plan import load_solver
from tetheropt.resources import locate, resolve, shipped, shipped_dir, shipped_names
from tetheropt.study import StudyError, load_study

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("kind", ["problems", "solvers", "studies"])
def test_shipped_names_are_the_source_folders_files(kind):
    assert shipped_names(kind) == sorted(p.stem for p in (ROOT / kind).glob("*.toml"))
    assert shipped_dir(kind).samefile(ROOT / kind)  # the checkout's folder under an editable install


@pytest.mark.parametrize("name", ["paper_capture", "paper_capture.toml", "problems/paper_capture.toml"])
def test_a_shipped_name_with_or_without_suffix_and_folder(name, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert shipped("problems", name).samefile(ROOT / "problems" / "paper_capture.toml")
    assert locate("problems", name) == shipped("problems", name)


@pytest.mark.parametrize("name", ["no_such", "solvers/paper_capture.toml", "../problems/paper_capture", "/paper_capture",
                                  "problems/x/paper_capture", ""])
def test_not_a_shipped_name(name):
    assert shipped("problems", name) is None


def test_a_file_of_the_user_wins_and_the_base_folder_first(tmp_path, monkeypatch):
    base, work = tmp_path / "study", tmp_path / "work"
    base.mkdir()
    work.mkdir()
    (work / "paper_capture.toml").write_text('name = "working folder"\n')
    (base / "paper_capture.toml").write_text('name = "beside the study"\n')
    monkeypatch.chdir(work)
    assert load_problem("paper_capture.toml").name == "working folder"
    assert locate("problems", "paper_capture.toml", base) == base / "paper_capture.toml"
    assert load_problem("paper_capture").name != "working folder"  # no such file: the shipped name


def test_not_found_names_the_key_and_lists_the_shipped_files(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    problems = ", ".join(shipped_names("problems"))
    with pytest.raises(ProblemError, match=rf"^problem file not found: nope \(shipped: {problems}\)$"):
        load_problem("nope")
    with pytest.raises(StudyError, match=r"^study file not found: nope \(shipped: capture_envelope, "):
        load_study("nope")
    with pytest.raises(SettingsError, match=r"^MPC settings file not found: nope.toml \(shipped: ipopt, ipopt_fast, osqp_mpc\)$"):
        load_settings("nope.toml")
    with pytest.raises(ProblemError, match=r"^solver file not found: nope \(shipped: ipopt, ipopt_fast, osqp_mpc\)$"):
        load_solver("nope")
    with pytest.raises(StudyError, match=r"^solver: solver file not found: nope \(shipped: "):
        resolve("solvers", "nope", error=StudyError, key="solver")
    with pytest.raises(ValueError, match="unknown kind of shipped file 'problem'"):
        shipped_names("problem")


def test_loaders_take_shipped_names_from_any_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert load_problem("approach_leo").name == load_problem(ROOT / "problems" / "approach_leo.toml").name
    assert load_settings() == load_settings(ROOT / "solvers" / "osqp_mpc.toml")
    by_name, by_path = load_solver("ipopt_fast"), load_solver(ROOT / "solvers" / "ipopt_fast.toml")
    assert dataclasses.replace(by_name, source=by_path.source) == by_path
    assert load_study("robot_count").name == load_study(ROOT / "studies" / "robot_count.toml").name
