"""shields._jit: a read-only install without a writable home still imports and runs the kernels.

Each case copies the packages to a temp dir where numba's own cache places are unusable, even
for root (who ignores permission bits): every package holds a *file* named ``__pycache__``, the
tree is read-only, ``HOME`` is a file and ``NUMBA_CACHE_DIR``/``XDG_CACHE_HOME`` are unset.
Before the fallback, ``import shields`` raised numba's "cannot cache function ...: no locator
available".
"""

from __future__ import annotations

import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from shields._jit import COMPILE_NOTICE
from shields.joint_limits import _upper_bound

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("rsis_gym", "shields", "planners", "agents")
EXPECTED = f"bound {_upper_bound(0.0, 0.0, 1.0, 2.0, 0.05)}"
RUN = ("import shields\n"
       "from shields.joint_limits import _upper_bound\n"
       "print('bound', _upper_bound(0.0, 0.0, 1.0, 2.0, 0.05))\n")


@pytest.fixture(scope="module")
def read_only_install(tmp_path_factory):
    site = tmp_path_factory.mktemp("site")
    for name in PACKAGES:
        shutil.copytree(ROOT / name, site / name, ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc"))
    for directory in [site, *(p for p in site.rglob("*") if p.is_dir())]:
        if (directory / "__init__.py").exists():
            (directory / "__pycache__").write_text("not a directory")
    for path in sorted(site.rglob("*"), reverse=True):  # files first, then their directories
        path.chmod(stat.S_IREAD | (stat.S_IEXEC if path.is_dir() else 0))
    yield site
    for path in [site, *site.rglob("*")]:
        path.chmod(stat.S_IRWXU)


def run(site: Path, tmpdir: Path, home: Path) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME", "PYTHONPATH")}
    env.update(PYTHONPATH=str(site), HOME=str(home), TMPDIR=str(tmpdir), PYTHONDONTWRITEBYTECODE="1",
               PYTHONWARNINGS="always")
    return subprocess.run([sys.executable, "-c", RUN], capture_output=True, text=True, env=env, cwd=tmpdir,
                          timeout=300)


def home_that_is_a_file(tmp_path: Path) -> Path:
    home = tmp_path / "home"
    home.write_text("HOME is a file: no ~/.cache can be made here")
    return home


def test_read_only_install_caches_in_a_private_temp_dir_and_says_so(read_only_install, tmp_path):
    home, tmpdir = home_that_is_a_file(tmp_path), tmp_path / "tmp"
    tmpdir.mkdir()
    first = run(read_only_install, tmpdir, home)
    assert first.returncode == 0, first.stderr
    assert EXPECTED in first.stdout
    cache = tmpdir / f"rsis-gym-numba-{os.getuid()}"
    assert first.stderr.count("KernelCacheWarning") == 1 and str(cache) in first.stderr
    assert first.stderr.count(COMPILE_NOTICE) == 1  # a cache miss: compiled, and said so once
    assert stat.S_IMODE(cache.stat().st_mode) == 0o700
    assert list(cache.rglob("*.nbi")), "nothing was cached in the fallback directory"
    second = run(read_only_install, tmpdir, home)
    assert second.returncode == 0, second.stderr
    assert COMPILE_NOTICE not in second.stderr  # loaded from the fallback cache: nothing to announce


def test_a_fallback_dir_others_can_write_is_not_used(read_only_install, tmp_path):
    home, tmpdir = home_that_is_a_file(tmp_path), tmp_path / "tmp"
    planted = tmpdir / f"rsis-gym-numba-{os.getuid()}"
    planted.mkdir(parents=True)
    planted.chmod(0o777)  # numba's cache files are pickles: a shared writable dir could run code
    proc = run(read_only_install, tmpdir, home)
    assert proc.returncode == 0, proc.stderr
    assert EXPECTED in proc.stdout
    assert "KernelCacheWarning" in proc.stderr and "caching nowhere" in proc.stderr
    assert not list(planted.rglob("*.nbi"))


def test_cached_kernels_are_dropped_when_any_source_they_may_inline_changes(tmp_path, monkeypatch):
    """Numba checks a cache against the kernel's own file only; an edited callee must not leave stale code."""
    from shields import _jit

    pkg = tmp_path / "pkg"
    (pkg / "__pycache__").mkdir(parents=True)
    (pkg / "kernels.py").write_text("x = 1\n")
    monkeypatch.setattr(_jit, "__file__", str(tmp_path / "shields" / "_jit.py"))  # "this package": a stand-in
    (tmp_path / "shields").mkdir()
    callee = tmp_path / "shields" / "callee.py"
    callee.write_text("y = 1\n")
    drop = _jit._drop_stale_caches.__wrapped__
    cached = pkg / "__pycache__" / "kernels.f-1.py311.nbi"
    cached.write_text("index")
    drop(pkg)  # no stamp yet: dropped, stamped
    assert not cached.exists() and (pkg / "__pycache__" / _jit.STAMP).exists()
    cached.write_text("index")
    drop(pkg)  # same sources: kept
    assert cached.exists()
    callee.write_text("y = 2\n")  # a callee in the shields package changed
    drop(pkg)
    assert not cached.exists()
