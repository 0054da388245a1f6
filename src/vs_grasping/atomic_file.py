"""Files written whole or not at all (ROS-free).

Every output a user or a resumed run reads back (results.json, episode logs and plots,
demo_result.json, saved maps) goes through here: the data is written to a temporary file in the
target's own directory (same file system, so the rename is atomic), flushed and fsynced, then
`os.replace`d over the target. A kill, a crash or a full disk mid-write leaves the previous
file (or none), never a half one; on an error the temporary file is removed. A hard kill
(SIGKILL) can leave the hidden temporary (`.<name>.<random>.tmp`) behind, never a partial
`<name>`.

    with atomic_write(path) as f:        # text; atomic_write(path, "wb") for bytes
        json.dump(doc, f)
    with atomic_path(path) as tmp:       # for writers that want a file name (OctoMap, cv2)
        tree.writeBinary(tmp)
"""
import contextlib
import json
import os
import shutil
import tempfile

__all__ = ["atomic_write", "atomic_path", "write_text", "write_json", "copy_file"]


def _file_mode():
    """0666 less the process umask (what open() would give), read without changing the umask
    (os.umask() is process-wide and racy in threaded nodes); 0644 if /proc says nothing."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return 0o666 & ~int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    return 0o644


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path in `path`'s directory; when the block ends without an exception
    the file written there (it must exist) replaces `path` atomically; otherwise it is removed
    and `path` is left as it was. The directory must exist."""
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", suffix=".tmp",
                               dir=directory)
    os.close(fd)
    try:
        yield tmp
        with open(tmp, "rb+") as f:        # the writer may not have synced: data before rename
            os.fsync(f.fileno())
        os.chmod(tmp, _file_mode())        # mkstemp makes 0600; give the usual mode
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def atomic_write(path, mode="w", **open_kwargs):
    """Yield a file object ("w" text or "wb" binary, open()'s keyword arguments) that replaces
    `path` atomically when the block ends without an exception (see the module docstring)."""
    if mode not in ("w", "wb"):
        raise ValueError("atomic_write: mode must be 'w' or 'wb', got %r" % (mode,))
    with atomic_path(path) as tmp:
        with open(tmp, mode, **open_kwargs) as f:
            yield f
            f.flush()


def write_text(path, text, encoding="utf-8"):
    """Write `text` to `path` atomically; returns path."""
    with atomic_write(path, encoding=encoding) as f:
        f.write(text)
    return path


def write_json(path, obj, **dump_kwargs):
    """json.dump `obj` to `path` atomically; returns path."""
    with atomic_write(path, encoding="utf-8") as f:
        json.dump(obj, f, **dump_kwargs)
    return path


def copy_file(src, dst):
    """Copy `src`'s bytes to `dst` atomically (shutil.copyfile, then rename); returns dst."""
    with atomic_path(dst) as tmp:
        shutil.copyfile(src, tmp)
    return dst
