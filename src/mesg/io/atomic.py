"""Atomic output: whole files and whole folders, or nothing.

Files (:func:`write_atomic`, or :func:`atomic_stream` for a file written in pieces, in
bounded memory): the content goes to a temporary file beside the target,
is synced, then renamed over the target, so a reader sees the old file or the new one,
never a part. A symlink is written *through* (its target is replaced, the link kept);
an existing target that is not a regular file (a device node, a FIFO, a socket, a
folder) is refused rather than replaced. Temporaries are named
``.NAME.PID.XXXX.tmp``: an interrupted run (SIGINT, SIGTERM) removes its own, and the
next write of the same target removes those whose process is gone (SIGKILL).

Folders (:class:`OutputFolder`): a report is built in a sibling staging folder and
swapped in whole when complete, under an exclusive lock of the target held from the
start of the run, so a concurrent writer of the same folder fails at once with one
clear error instead of mixing its files in. The swap is two renames (old aside, new
in); a run killed between them leaves the old folder aside, which the next run of the
same target restores or removes.

A folder is only ever replaced if mesg wrote it: every output folder holds a marker
file, :data:`MARKER`, and an existing folder that is not empty and has no marker (a
home folder, a project, anything else given to ``--out`` by mistake) is refused and left
untouched — replacing it whole would delete what is in it.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO

from mesg.errors import MesgError, OutputError

#: The file that marks a folder as written by mesg (so that it may be replaced whole).
MARKER = ".mesg-output"
_MARKER_TEXT = ("This folder was written by mesg; mesg replaces it whole when it writes "
                "it again.\n")


def _read_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _read_umask()  # once, at import: changing it later would race other threads


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
                       (stat.S_ISFIFO, "a FIFO"), (stat.S_ISSOCK, "a socket"),
                       (stat.S_ISDIR, "a folder")):
        if test(mode):
            return name
    return "not a regular file"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    return True


def _stale(folder: Path, name: str, suffix: str):
    """Entries ``.NAME.PID.*SUFFIX`` in ``folder`` whose process PID is gone."""
    prefix = f".{name}."
    try:
        entries = list(folder.iterdir())
    except OSError:
        return
    for entry in entries:
        if not (entry.name.startswith(prefix) and entry.name.endswith(suffix)):
            continue
        pid_text = entry.name[len(prefix):].split(".", 1)[0]
        if pid_text.isdigit() and int(pid_text) != os.getpid() and not _alive(int(pid_text)):
            yield entry


def output_target(path: str | Path) -> Path:
    """The file a write to ``path`` replaces: ``path`` itself, or the final target of a
    symlink chain; checked to be a regular file or absent, in an existing folder.

    Raises
    ------
    OutputError
        An empty path, a missing folder, or an existing target that is not a regular file.
    """
    if not str(path).strip():
        raise OutputError("output path '': expected a file name")
    target = Path(os.path.realpath(path)) if Path(path).is_symlink() else Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    if not folder.is_dir():
        raise OutputError(f"{path}: cannot write, folder '{folder}' does not exist")
    try:
        mode = os.stat(target).st_mode
    except FileNotFoundError:
        return target
    except OSError as exc:
        raise OutputError(f"{path}: cannot write ({exc.strerror})") from None
    if not stat.S_ISREG(mode):
        raise OutputError(f"{path}: is {_kind(mode)}; mesg writes regular files only, "
                          "never replaces other kinds")
    return target


def write_atomic(path: str | Path, content: str | bytes) -> Path:
    """Write ``content`` to ``path`` atomically (see the module docstring).

    Parameters
    ----------
    path : path
        Target file (or a symlink to it); its folder must exist.
    content : str or bytes
        Text is written as UTF-8.

    Returns
    -------
    Path
        The path given.

    Raises
    ------
    OutputError
        The folder does not exist or cannot be written, or the target is not a regular
        file; the target is left untouched.
    """
    data = content.encode("utf-8") if isinstance(content, str) else content
    with atomic_stream(path) as stream:
        stream.write(data)
    return Path(path)


@contextlib.contextmanager
def atomic_stream(path: str | Path) -> Iterator[BinaryIO]:
    """A binary file to write ``path`` in pieces, atomically: the pieces go to the
    temporary beside the target (see the module docstring), which replaces the target
    when the ``with`` block ends normally and is removed when it raises (an error,
    SIGINT, SIGTERM through mesg's handler), leaving the target as it was.

    Use it for outputs too large to hold whole (a long time run as CSV)::

        with atomic_stream("run.csv") as stream:
            for chunk in chunks:
                stream.write(chunk)

    Raises
    ------
    OutputError
        As :func:`write_atomic`; also when a write fails (a full disk), on the way out.
    """
    target = output_target(path)
    folder = target.parent if str(target.parent) else Path(".")
    for entry in _stale(folder, target.name, ".tmp"):
        with contextlib.suppress(OSError):
            entry.unlink()
    # The temporary is named inside the try, so that an interruption (SIGTERM raises
    # through the handler in mesg.cli) right after mkstemp returns still removes it.
    temporary: str | None = None
    try:
        handle, temporary = tempfile.mkstemp(prefix=f".{target.name}.{os.getpid()}.",
                                             suffix=".tmp", dir=folder)
        with os.fdopen(handle, "wb") as stream:
            # mkstemp creates the file 0600; give it the mode a plain open() would.
            os.fchmod(stream.fileno(), 0o666 & ~_UMASK)
            yield stream
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temporary, target)
    except MesgError:  # raised by the caller's block: its own message
        _remove(temporary)
        raise
    except OSError as exc:
        _remove(temporary)
        raise OutputError(f"{path}: cannot write ({exc.strerror or exc})") from None
    except BaseException:
        _remove(temporary)
        raise


def _not_empty(folder: Path) -> bool:
    """Whether ``folder`` holds anything (an unreadable folder counts as not empty)."""
    try:
        with os.scandir(folder) as entries:
            return any(True for _ in entries)
    except OSError:
        return True


def _remove(temporary: str | None) -> None:
    if temporary is not None:
        Path(temporary).unlink(missing_ok=True)


def exclusive_lock(lock_path: Path, given: str | Path) -> BinaryIO:
    """An exclusive, non-blocking lock on ``lock_path`` (created if missing), held until
    the returned handle is closed; the lock file stays after the run: removing it would
    let a third run lock a new file while a second still holds the old one (flock locks
    the inode).

    Raises
    ------
    OutputError
        The file cannot be written, or another run holds the lock (naming ``given``).
    """
    import fcntl

    try:
        handle = open(lock_path, "ab")  # noqa: SIM115 - held until the caller closes it
    except OSError as exc:
        raise OutputError(f"{given}: cannot write in '{lock_path.parent}' ({exc.strerror})") \
            from None
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        handle.close()
        raise OutputError(f"{given}: another mesg run is writing this folder; wait for it "
                          "or choose another --out") from None
    return handle


def checked_output_folder(target: str | Path) -> tuple[Path, Path]:
    """``target`` as given and resolved, if mesg may write it as an output folder: a name,
    not the current folder or one of its parents, an existing parent, not a file, and
    new, empty or holding the :data:`MARKER` of a folder mesg wrote.

    Raises
    ------
    OutputError
        Naming the folder and what is wrong with it.
    """
    if not str(target).strip():
        raise OutputError("output folder '': expected a folder name")
    given = Path(target)
    resolved = Path(os.path.realpath(given))
    if resolved == Path.cwd().resolve() or resolved in Path.cwd().resolve().parents:
        raise OutputError(f"{target}: is the current folder or one of its parents; "
                          "give a folder of its own")
    if not resolved.parent.is_dir():
        raise OutputError(f"{target}: cannot create the folder, '{given.parent}' does not "
                          "exist")
    if resolved.exists() and not resolved.is_dir():
        raise OutputError(f"{target}: exists and is not a folder")
    if resolved.is_dir() and not (resolved / MARKER).is_file() and _not_empty(resolved):
        raise OutputError(f"{target}: exists, is not empty and was not written by mesg "
                          f"(no {MARKER} in it); mesg replaces only folders it wrote, "
                          "whole: give a new or empty folder")
    return given, resolved


class OutputFolder:
    """A folder written whole (see the module docstring).

    Use as a context manager: the target is locked and a staging folder created on
    entry; files go into :attr:`path`; on a normal exit the staging folder replaces the
    target, on an exception it is removed and the target left as it was.

    Parameters
    ----------
    target : path
        The folder to create or replace; its parent must exist.

    Raises
    ------
    OutputError
        An empty name, the current folder or one of its parents, a missing parent, a
        target that exists and is not a folder, or a target another run is writing.
    """

    def __init__(self, target: str | Path) -> None:
        self.given, self.target = checked_output_folder(target)
        self._lock_handle = None
        self._staging: Path | None = None

    @property
    def path(self) -> Path:
        """The staging folder to write into (valid inside the ``with`` block)."""
        if self._staging is None:
            raise OutputError(f"{self.given}: the output folder is not open")
        return self._staging

    def __enter__(self) -> OutputFolder:
        parent, name = self.target.parent, self.target.name
        self._lock_handle = exclusive_lock(parent / f".{name}.lock", self.given)
        self._recover(parent, name)
        try:
            self._staging = Path(tempfile.mkdtemp(prefix=f".{name}.{os.getpid()}.",
                                                  suffix=".tmp", dir=parent))
            os.chmod(self._staging, 0o777 & ~_UMASK)
            (self._staging / MARKER).write_text(_MARKER_TEXT, encoding="utf-8")
        except OSError as exc:
            self._unlock()
            raise OutputError(f"{self.given}: cannot write in '{parent}' ({exc.strerror})") \
                from None
        return self

    def _recover(self, parent: Path, name: str) -> None:
        """Undo what a killed run left: staging folders are removed; an old folder set
        aside is put back if the target is missing (the kill fell between the renames),
        else removed."""
        for entry in _stale(parent, name, ".tmp"):
            shutil.rmtree(entry, ignore_errors=True)
        for entry in _stale(parent, name, ".old"):
            if not self.target.exists():
                with contextlib.suppress(OSError):
                    entry.rename(self.target)
                    continue
            shutil.rmtree(entry, ignore_errors=True)

    def __exit__(self, kind, value, traceback) -> None:
        staging, self._staging = self._staging, None
        try:
            if kind is not None:
                shutil.rmtree(staging, ignore_errors=True)
                return
            aside = None
            if self.target.exists():
                aside = self.target.parent / f".{self.target.name}.{os.getpid()}.old"
                os.rename(self.target, aside)
            os.rename(staging, self.target)
            if aside is not None:
                shutil.rmtree(aside, ignore_errors=True)
        except OSError as exc:
            shutil.rmtree(staging, ignore_errors=True)
            raise OutputError(f"{self.given}: cannot replace the folder ({exc.strerror})") \
                from None
        finally:
            self._unlock()

    def _unlock(self) -> None:
        if self._lock_handle is not None:
            self._lock_handle.close()  # releases the flock
            self._lock_handle = None
