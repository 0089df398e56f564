"""A cached numba kernel is never loaded against sources other than those it was compiled from:
the kernels freeze constants of other modules (sim/model.py's P_* indices), so a change to any
simulator source drops every cached kernel of the package."""

from __future__ import annotations

import os
import time

from tetheropt.sim._kernel_cache import STAMP_NAME, drop_stale_kernels


def _package(tmp_path):
    pkg = tmp_path / "sim"
    (pkg / "__pycache__").mkdir(parents=True)
    (pkg / "model.py").write_text("P_N = 0\n")
    (pkg / "kernels.py").write_text("from .model import P_N\n")
    return pkg


def _caches(pkg, names=("kernels.advance-10.py311.nbi", "kernels.advance-10.py311.1.nbc")):
    for n in names:
        (pkg / "__pycache__" / n).write_bytes(b"compiled")
    return [pkg / "__pycache__" / n for n in names]


def test_caches_survive_while_no_source_changes(tmp_path):
    pkg = _package(tmp_path)
    drop_stale_kernels(pkg)  # first sight: stamps the sources
    files = _caches(pkg)
    assert drop_stale_kernels(pkg) is False
    assert all(f.exists() for f in files)
    assert (pkg / "__pycache__" / STAMP_NAME).exists()


def test_editing_another_module_drops_every_cached_kernel(tmp_path):
    pkg = _package(tmp_path)
    drop_stale_kernels(pkg)
    files = _caches(pkg)
    keep = pkg / "__pycache__" / "kernels.cpython-311.pyc"
    keep.write_bytes(b"bytecode")
    model = pkg / "model.py"
    model.write_text("P_X = 0\nP_N = 1\n")  # kernels.py itself is untouched
    st = model.stat()
    os.utime(model, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000))
    assert drop_stale_kernels(pkg) is True
    assert not any(f.exists() for f in files)
    assert keep.exists()  # Python's own bytecode is not numba's to drop
    assert drop_stale_kernels(pkg) is False  # stamped again


def test_the_shipped_simulator_is_stamped_on_import():
    import tetheropt.sim as sim

    pkg = os.path.dirname(sim.__file__)
    stamp = os.path.join(pkg, "__pycache__", STAMP_NAME)
    if os.access(pkg, os.W_OK):
        assert os.path.exists(stamp)
        t0 = time.perf_counter()
        assert drop_stale_kernels() is False
        assert time.perf_counter() - t0 < 0.05  # a stat of each source, on every import


def test_numba_cache_dir_is_cleaned_too(tmp_path, monkeypatch):
    from numba.core import config

    pkg = _package(tmp_path)
    monkeypatch.setattr(config, "CACHE_DIR", str(tmp_path / "numba_cache"))
    drop_stale_kernels(pkg)
    from tetheropt.sim._kernel_cache import cache_dirs

    user = cache_dirs(pkg)[1]
    (user / "kernels.advance-10.py311.nbi").write_bytes(b"compiled")
    (pkg / "model.py").write_text("P_N = 2\n# longer\n")
    assert drop_stale_kernels(pkg) is True
    assert not (user / "kernels.advance-10.py311.nbi").exists()
