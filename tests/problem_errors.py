"""The check every bad-input test makes: loading fails with a ProblemError naming the key path."""

import pytest

from tetheropt import load_problem
from tetheropt.errors import ProblemError


def load_error(source, overrides=None) -> ProblemError:
    """The ProblemError that loading ``source`` (with ``overrides``) raises."""
    with pytest.raises(ProblemError) as info:
        load_problem(source, overrides)
    return info.value


def assert_error(err: ProblemError, path: str, *words: str):
    """``err`` names ``path`` first (``path: reason``) and its reason contains every one of ``words``."""
    assert err.path == path, str(err)
    assert str(err).startswith(f"{path}: "), str(err)
    for w in words:
        assert w in err.reason, str(err)
