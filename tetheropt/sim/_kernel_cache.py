"""Compiled kernels that are never older than the simulator's sources.

numba keeps a cached kernel until the kernel's own source file changes, but a kernel also freezes
the constants and inlined functions it takes from other modules (the ``P_*`` parameter indices of
``model.py``, the inline helpers of ``kernels.py``). A cache compiled against an older
``model.py`` would read the wrong slots. So a stamp of every simulator source (name, size,
modification time) is kept beside the caches, and when it differs every cached kernel of the
package is dropped and compiled afresh.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

STAMP_NAME = "kernels.sources"


def sources_stamp(package_dir: Path) -> str:
    """A digest of every ``*.py`` in ``package_dir``: its name, size and modification time (ns)."""
    h = hashlib.sha256()
    for path in sorted(package_dir.glob("*.py")):
        st = path.stat()
        h.update(f"{path.name}:{st.st_size}:{st.st_mtime_ns};".encode())
    return h.hexdigest()


def cache_dirs(package_dir: Path) -> list[Path]:
    """Where numba keeps the package's kernels: ``__pycache__`` beside the sources and, when
    ``NUMBA_CACHE_DIR`` is set, numba's folder for this package under it."""
    dirs = [package_dir / "__pycache__"]
    from numba.core import config
    from numba.core.caching import UserProvidedCacheLocator

    if config.CACHE_DIR:
        sub = UserProvidedCacheLocator.get_suitable_cache_subpath(str(package_dir / "model.py"))
        dirs.append(Path(config.CACHE_DIR) / sub)
    return dirs


def drop_stale_kernels(package_dir: Path | None = None) -> bool:
    """Delete the package's cached kernels (``*.nbi``, ``*.nbc``) if any source changed since
    they were stamped; True if it deleted any. A read-only install is left alone: its sources
    do not change."""
    package_dir = Path(package_dir or Path(__file__).parent)
    if not os.access(package_dir, os.W_OK):
        return False
    stamp = sources_stamp(package_dir)
    dropped = False
    for cache in cache_dirs(package_dir):
        stamp_file = cache / STAMP_NAME
        try:
            if stamp_file.read_text() == stamp:
                continue
        except OSError:
            pass
        try:
            cache.mkdir(parents=True, exist_ok=True)
            for f in list(cache.glob("*.nbi")) + list(cache.glob("*.nbc")):
                try:
                    f.unlink()
                    dropped = True
                except FileNotFoundError:  # another process dropped it first
                    pass
            tmp = cache / f"{STAMP_NAME}.{os.getpid()}"
            tmp.write_text(stamp)
            os.replace(tmp, stamp_file)
        except OSError:
            continue
    return dropped
