"""vs_grasping.atomic_file: a file is replaced whole or not at all; a kill or an error mid-write
leaves the previous file intact and no partial file under the target's name."""
import json
import os
import signal
import stat
import subprocess
import sys

import pytest

from vs_grasping.atomic_file import atomic_path, atomic_write, copy_file, write_json, write_text


def names(directory):
    return sorted(os.listdir(directory))


def test_write_replaces_the_file_with_the_usual_mode(tmp_path):
    p = tmp_path / "results.json"
    p.write_text("old")
    write_json(p, {"a": 1})
    assert json.loads(p.read_text()) == {"a": 1}
    assert names(tmp_path) == ["results.json"]               # no temporary left
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~umask   # not mkstemp's 0600
    write_text(tmp_path / "new.md", "x\n")
    assert (tmp_path / "new.md").read_text() == "x\n"


def test_an_error_mid_write_keeps_the_old_file(tmp_path):
    p = tmp_path / "episode.csv"
    p.write_text("old,content\n")
    with pytest.raises(ZeroDivisionError):
        with atomic_write(p) as f:
            f.write("new,half")
            f.flush()
            1 / 0
    assert p.read_text() == "old,content\n"
    assert names(tmp_path) == ["episode.csv"]
    with pytest.raises(IOError):
        with atomic_path(tmp_path / "map.bt") as tmp:     # a writer that reports failure
            open(tmp, "wb").write(b"\x00" * 10)
            raise IOError("could not write")
    assert names(tmp_path) == ["episode.csv"]


KILLED_WRITER = r"""
import os, signal, sys
from vs_grasping.atomic_file import atomic_write
with atomic_write(sys.argv[1]) as f:
    f.write("new " * 100000)
    f.flush()
    os.fsync(f.fileno())
    os.kill(os.getpid(), signal.SIGKILL)      # killed after half of the new content is on disk
"""


def test_a_kill_mid_write_leaves_the_old_file_and_no_partial_one(tmp_path):
    p = tmp_path / "results.json"
    p.write_text('{"old": true}')
    out = subprocess.run([sys.executable, "-c", KILLED_WRITER, str(p)], timeout=60)
    assert out.returncode == -signal.SIGKILL
    assert json.loads(p.read_text()) == {"old": True}
    # only the hidden temporary may survive a SIGKILL; nothing that looks like the target
    others = [n for n in names(tmp_path) if n != "results.json"]
    assert all(n.startswith(".results.json.") and n.endswith(".tmp") for n in others), others
    # and with no old file, a kill leaves no target at all
    q = tmp_path / "fresh.json"
    subprocess.run([sys.executable, "-c", KILLED_WRITER, str(q)], timeout=60)
    assert not q.exists()


def test_copy_and_binary_writes(tmp_path):
    src = tmp_path / "a.png"
    src.write_bytes(b"\x89PNG" + bytes(range(256)))
    dst = copy_file(src, tmp_path / "b.png")
    assert open(dst, "rb").read() == src.read_bytes()
    with atomic_write(tmp_path / "c.bin", "wb") as f:
        f.write(b"\x00\x01")
    assert (tmp_path / "c.bin").read_bytes() == b"\x00\x01"
    with pytest.raises(ValueError):
        with atomic_write(tmp_path / "d", "a"):
            pass


def test_an_unwritable_or_missing_directory_raises_oserror(tmp_path):
    blocker = tmp_path / "not_a_dir"
    blocker.write_text("")
    with pytest.raises(OSError):
        write_text(blocker / "x.csv", "x")
    with pytest.raises(OSError):
        write_text(tmp_path / "missing" / "x.csv", "x")
