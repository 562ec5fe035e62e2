"""Result files of runs and analyses: atomic writes, figures, JSON summaries, and the lock of
an output directory.

Every file is written to a fresh temporary name in its own directory (`.tmp-XXXXXXXX` plus
the file's suffix, unique per write), given the permissions the user's umask gives a new
file (`0o666 & ~umask`), and renamed into place; on any error or interrupt the temporary
file is removed. `output_directory(DIR)` creates DIR and holds an exclusive lock on
`DIR/.lock` (flock) while a run writes there: a second run into the same directory is
refused at once with a ConfigError instead of mixing its files with the first one's. The
lock file is removed when the lock is released, and DIR too if the block created it and
left it empty (a run that failed before writing).

A directory holds the results of one kind of writer (`KINDS`: a run, a campaign or an
analysis), recorded in `DIR/.cvdrake-kind` when it is first written; a writer of another
kind is refused in one line (a directory from before the record is recognised by its files:
`runs.csv` a campaign's, `result.json` an analysis', `summary.json` a run's). Holding the
lock, the writer also removes the temporary files a killed writer left (`.tmp-*`).
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import tempfile
from contextlib import contextmanager

from cvdrake.diagrams.config import ConfigError, brief

__all__ = ["atomic_write", "write_text", "write_json", "save_figure", "output_directory",
           "remove_listed_files", "LOCK_NAME", "KIND_NAME", "KINDS", "ENVIRONMENT_ERRNOS"]

LOCK_NAME = ".lock"
KIND_NAME = ".cvdrake-kind"
KINDS = {"run": "a run's", "campaign": "a campaign's", "analysis": "an analysis'"}
_TMP_PREFIX = ".tmp-"
ENVIRONMENT_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EIO, errno.EROFS})
"""Errors of the machine, not of the input: a full disk, a quota, an I/O error, a
read-only file system. Writing a result never swallows them."""


def _umask() -> int:
    """The process umask, read without changing it where Linux tells it (other threads may
    be creating files meanwhile); else set and restored at once."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _new_file_mode() -> int:
    return 0o666 & ~_umask()


def atomic_write(path: str, write):
    """Call `write(tmp_path)` for a fresh temporary file beside `path`, then rename it to
    `path` (readable as the umask allows); the temporary file never survives a failure."""
    directory = os.path.dirname(os.path.abspath(path))
    suffix = os.path.splitext(path)[1]
    fd, tmp = tempfile.mkstemp(prefix=_TMP_PREFIX, suffix=suffix, dir=directory)
    try:
        os.close(fd)
        write(tmp)
        os.chmod(tmp, _new_file_mode())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.remove(tmp)
        except FileNotFoundError:
            pass
        raise


def write_text(path: str, text: str):
    """Write `text` (ending in one newline) atomically."""
    def write(tmp):
        with open(tmp, "w") as fh:
            fh.write(text.rstrip("\n") + "\n")

    atomic_write(path, write)


def write_json(path: str, data):
    """Write `data` as indented JSON atomically; ValueError (nothing written) if it holds
    NaN or an infinity."""
    text = json.dumps(data, indent=2, allow_nan=False)
    write_text(path, text)


def save_figure(fig, path: str):
    """Write a matplotlib figure as PNG atomically, then close it."""
    import matplotlib.pyplot as plt

    try:
        atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    finally:
        plt.close(fig)


def remove_listed_files(directory: str, listing: str):
    """Remove the files an earlier result in `directory` listed under "files" in its JSON
    file `listing` (plain names only), then `listing` itself: what a new run writes there is
    then never taken for part of the old result."""
    path = os.path.join(directory, listing)
    try:
        with open(path) as fh:
            names = json.load(fh).get("files", [])
    except (OSError, ValueError, AttributeError):
        names = []
    for name in names if isinstance(names, list) else []:
        if isinstance(name, str) and name == os.path.basename(name) and \
                name not in ("", ".", "..", LOCK_NAME):
            try:
                os.remove(os.path.join(directory, name))
            except (FileNotFoundError, IsADirectoryError, PermissionError):
                pass
    try:
        os.remove(path)
    except FileNotFoundError:
        pass


def _kind_of(path: str) -> str | None:
    """The kind of writer whose results `path` holds (module doc), None for none."""
    try:
        with open(os.path.join(path, KIND_NAME)) as fh:
            kind = fh.read().strip()
        if kind in KINDS:
            return kind
    except OSError:
        pass
    for name, kind in (("runs.csv", "campaign"), ("result.json", "analysis"),
                       ("summary.json", "run")):
        if os.path.isfile(os.path.join(path, name)):
            return kind
    return None


def _claim(path: str, kind: str, shown: str):
    """Record `kind` as the writer of `path`, or ConfigError if it holds another kind's
    results; remove the temporary files a killed writer left."""
    found = _kind_of(path)
    if found is not None and found != kind:
        raise ConfigError(f"output directory '{shown}' holds {KINDS[found]} results, not "
                          f"{KINDS[kind]}; choose another --out")
    if found is None:
        write_text(os.path.join(path, KIND_NAME), kind)
    for name in os.listdir(path):
        if name.startswith(_TMP_PREFIX):
            try:
                os.remove(os.path.join(path, name))
            except OSError:
                pass


@contextmanager
def output_directory(path: str, kind: str = "run"):
    """Create directory `path` if needed and hold its lock for the block, as the writer
    of `kind` (a key of `KINDS`; see the module doc); ConfigError if `path` is not a usable
    directory, holds another kind's results, or another writer holds the lock."""
    if kind not in KINDS:
        raise ValueError(f"output_directory: kind must be one of {', '.join(KINDS)}")
    shown = brief(str(path))
    if os.path.exists(path) and not os.path.isdir(path):
        raise ConfigError(f"output directory '{shown}' exists and is not a directory")
    created = not os.path.exists(path)
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as err:
        raise ConfigError(f"cannot create output directory '{shown}': "
                          f"{err.strerror or err}") from None
    lock = os.path.join(path, LOCK_NAME)
    try:
        fd = _acquire(lock, shown)
    except BaseException:
        _remove_if_empty(path, created)
        raise
    try:
        _claim(path, kind, shown)
        yield path
    finally:
        try:
            os.remove(lock)
        except FileNotFoundError:
            pass
        os.close(fd)
        _remove_if_empty(path, created)


def _remove_if_empty(path: str, created: bool):
    """A directory this run created and left empty (it failed before writing: nothing but
    the record of its kind) goes."""
    if created:
        try:
            if os.listdir(path) == [KIND_NAME]:
                os.remove(os.path.join(path, KIND_NAME))
            os.rmdir(path)
        except OSError:
            pass


def _acquire(lock: str, shown: str) -> int:
    """An open, flock'ed descriptor of `lock`, which is still the file at that path (a
    holder that releases removes it; a file removed between open and flock is retried)."""
    while True:
        try:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT, _new_file_mode())
        except OSError as err:
            raise ConfigError(f"cannot write into output directory '{shown}': "
                              f"{err.strerror or err}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as err:
            os.close(fd)
            if err.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise ConfigError(f"output directory '{shown}' is in use by another run "
                                  f"(it holds {LOCK_NAME} there); choose another --out") from None
            raise
        try:
            same = os.stat(lock).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            return fd
        os.close(fd)
