"""Packaging beyond pyproject.toml: the folders problems/, solvers/ and studies/ of the source tree
ship inside the package as tetheropt.problems, tetheropt.solvers and tetheropt.studies (their TOML
files as package data), for the wheel and for an editable install alike."""

from setuptools import find_packages, setup

SHIPPED = ("problems", "solvers", "studies")

setup(
    packages=find_packages(include=["tetheropt", "tetheropt.*"]) + [f"tetheropt.{d}" for d in SHIPPED],
    package_dir={f"tetheropt.{d}": d for d in SHIPPED},
    package_data={f"tetheropt.{d}": ["*.toml"] for d in SHIPPED},
)
