"""numba's cache of a kernel file is dropped when a file it compiles in changed after it."""

from __future__ import annotations

import os

from wmra._jit import cache_dirs, drop_stale_cache


def test_a_stale_kernel_cache_is_dropped_and_a_fresh_one_kept(tmp_path, monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    kernels, core = tmp_path / "_kernels.py", tmp_path / "core.py"
    kernels.write_text("# kernels\n")
    core.write_text("# core\n")
    cache = tmp_path / "__pycache__"
    cache.mkdir()
    files = [
        cache / "_kernels.run_kernel-100.py311.nbi",
        cache / "_kernels.run_kernel-100.py311.1.nbc",
    ]
    other = cache / "core.mv-10.py311.nbi"
    for f in [*files, other]:
        f.write_text("")
    t = core.stat().st_mtime
    for f in files:
        os.utime(f, (t + 10, t + 10))  # compiled after the last change of core.py
    assert drop_stale_cache(kernels, [core, kernels]) == 0
    assert all(f.exists() for f in files)
    os.utime(core, (t + 20, t + 20))  # core.py edited since
    assert drop_stale_cache(kernels, [core, kernels]) == 2
    assert not any(f.exists() for f in files) and other.exists()


def test_cache_dirs_follow_numba_cache_dir(tmp_path, monkeypatch):
    source = tmp_path / "pkg" / "_kernels.py"
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "nc"))
    beside, user = cache_dirs(source)
    assert beside == source.parent.resolve() / "__pycache__"
    assert user == tmp_path / "nc" / source.parent.resolve().relative_to("/")
