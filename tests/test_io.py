"""Atomic writes."""

import os
import stat

import pytest

from torchrl_hvac._io import atomic_write


def test_written_files_get_normal_permissions_not_mkstemps(tmp_path):
    path = atomic_write(tmp_path / "a.txt", lambda tmp: open(tmp, "w").write("x"))
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~umask


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    path = tmp_path / "a.txt"
    path.write_text("old")

    def boom(tmp):
        open(tmp, "w").write("half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        atomic_write(path, boom)
    assert path.read_text() == "old" and list(tmp_path.iterdir()) == [path]
