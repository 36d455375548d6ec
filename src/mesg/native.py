"""Native code mesg builds for itself: the C compiler and the per-user cache folder.

Two parts of mesg compile C at run time — the engine's straight-line kernels
(:mod:`mesg.digital.straight`) and the exported DSP code on the bench
(:mod:`mesg.dsp.compiled`). Both find the compiler with :func:`compiler` and keep what
they build in :func:`cache_folder`: ``$MESG_CACHE_DIR``, else ``$XDG_CACHE_HOME/mesg``,
else ``~/.cache/mesg``, else a folder in the system's temporary folder. A folder in the
shared temporary folder is only used if it is this user's own — created with mode
0700, not a symlink, owned by this uid, writable by nobody else — so that another
local user cannot plant a library there for mesg to load.
"""

from __future__ import annotations

import os
import shutil
import stat
import subprocess
import tempfile
from pathlib import Path


def compiler() -> str | None:
    """The system C compiler: ``$CC``, else ``cc``, else ``gcc``; None without one."""
    for name in (os.environ.get("CC"), "cc", "gcc"):
        if name and shutil.which(name):
            return name
    return None


def compiler_identity(name: str) -> str:
    """What a build depends on besides its source: the compiler's target and version
    (``-dumpmachine -dumpfullversion``; the name alone when it does not say)."""
    try:
        done = subprocess.run([name, "-dumpmachine", "-dumpfullversion"], capture_output=True,
                              text=True, timeout=30, check=False)
    except (OSError, subprocess.SubprocessError):
        return name
    return f"{name} {done.stdout.strip()}" if done.returncode == 0 else name


def _private(folder: Path) -> bool:
    """Create ``folder`` (0700) if missing; whether it is this user's own and safe."""
    try:
        folder.mkdir(mode=0o700, parents=True, exist_ok=True)
        info = os.lstat(folder)
    except OSError:
        return False
    return (stat.S_ISDIR(info.st_mode) and info.st_uid == os.getuid()
            and not info.st_mode & (stat.S_IWGRP | stat.S_IWOTH))


def cache_folder(kind: str) -> Path | None:
    """A private folder ``<cache>/<kind>`` for built libraries, None if there is none."""
    candidates = []
    for variable, suffix in (("MESG_CACHE_DIR", ""), ("XDG_CACHE_HOME", "mesg")):
        if os.environ.get(variable):
            candidates.append(Path(os.environ[variable]) / suffix)
    try:
        candidates.append(Path.home() / ".cache" / "mesg")
    except (RuntimeError, KeyError):  # no home folder (an unnamed uid in a container)
        pass
    try:
        candidates.append(Path(tempfile.gettempdir()) / f"mesg-cache-{os.getuid()}")
    except AttributeError:  # no uid: not a POSIX system
        return None
    for base in candidates:
        folder = base / kind
        if _private(base) and _private(folder) and os.access(folder, os.W_OK):
            return folder
    return None
