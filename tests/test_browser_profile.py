"""The browser's profile is removed even while Chromium's helpers still write into it."""

from __future__ import annotations

import errno
import shutil

from wmra.viz.browser import remove_profile


def test_profile_removed_after_a_late_writer(tmp_path, monkeypatch):
    profile = tmp_path / "profile"
    (profile / "Default").mkdir(parents=True)
    (profile / "Default" / "Cookies").write_text("x")
    real = shutil.rmtree
    calls = {"n": 0}

    def racing(path, *args, **kwargs):  # a helper process adds a file twice, then ends
        calls["n"] += 1
        if calls["n"] <= 2:
            raise OSError(errno.ENOTEMPTY, "Directory not empty", "Default")
        return real(path, *args, **kwargs)

    monkeypatch.setattr(shutil, "rmtree", racing)
    assert remove_profile(str(profile), wait=0.0) is True
    assert not profile.exists() and calls["n"] == 3


def test_a_profile_that_cannot_go_is_left_not_raised(tmp_path, monkeypatch, caplog):
    def stuck(path, *args, **kwargs):
        raise OSError(errno.ENOTEMPTY, "Directory not empty", "Default")

    monkeypatch.setattr(shutil, "rmtree", stuck)
    assert remove_profile(str(tmp_path), attempts=3, wait=0.0) is False
    assert "left behind" in caplog.text
    monkeypatch.undo()
    assert remove_profile(str(tmp_path / "gone")) is True  # already gone: nothing to do
