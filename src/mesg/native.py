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

import ctypes
import hashlib
import os
import shutil
import stat
import subprocess
import tempfile
import warnings
from pathlib import Path

from mesg.errors import MesgWarning

#: Compiler name -> what its build depends on besides the source (``compiler_identity``).
_IDENTITY: dict[str, str] = {}


#: ($CC, $PATH) -> the compiler found for them: the engine asks before every run, and
#: a search of the path is ten stat calls (18 ms over a 101-point sweep). Not finding
#: one is not remembered: a compiler installed later is found.
_FOUND: dict[tuple[str | None, str | None], str] = {}


def compiler() -> str | None:
    """The system C compiler: ``$CC``, else ``cc``, else ``gcc``; None without one."""
    key = (os.environ.get("CC"), os.environ.get("PATH"))
    if key not in _FOUND:
        found = next((name for name in (key[0], "cc", "gcc")
                      if name and shutil.which(name)), None)
        if found is None:
            return None
        _FOUND[key] = found
    return _FOUND[key]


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


#: Compiler name -> digest of what ``-march=native`` means for it, and the doubles per
#: vector register of that target.
_NATIVE_TARGETS: dict[str, tuple[str, int]] = {}


def _describe_target(name: str) -> tuple[str, int]:
    """The digest of what ``-march=native`` means here (see :func:`native_target`) and
    how many doubles one vector register of that target holds."""
    if name not in _NATIVE_TARGETS:
        text = ""
        try:
            done = subprocess.run([name, "-march=native", "-Q", "--help=target"],
                                  capture_output=True, text=True, timeout=30, check=False)
            text = done.stdout if done.returncode == 0 else ""
        except (OSError, subprocess.SubprocessError):
            pass
        if "-march=" in text:
            enabled = {line.split()[0] for line in text.splitlines()
                       if line.split()[-1:] == ["[enabled]"]}
        else:
            try:
                with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as info:
                    text = next((line for line in info if line.startswith(("flags",
                                                                            "Features"))),
                                "") or "unknown"
            except OSError:
                text = f"unknown {os.uname().machine} host {os.uname().nodename}"
            enabled = {f"-m{flag}" for flag in text.split()}
        doubles = 8 if "-mavx512f" in enabled else 4 if "-mavx" in enabled else 2
        _NATIVE_TARGETS[name] = (hashlib.sha256(text.encode()).hexdigest(), doubles)
    return _NATIVE_TARGETS[name]


def native_target(name: str) -> str:
    """What ``-march=native`` means on this machine (the library is built for it): the
    compiler's whole target description (every ``-m`` feature it enables), else — a
    compiler that does not print one — the processor's feature flags, so that a cache
    shared between machines never hands one a library for another's instructions."""
    return _describe_target(name)[0]


#: The vector widths (doubles) the generated kernels are written for.
VECTOR_DOUBLES = (2, 4, 8)


def check_doubles(doubles: int) -> int:
    """``doubles`` when it is a width of :data:`VECTOR_DOUBLES`, else ValueError."""
    if doubles not in VECTOR_DOUBLES:
        raise ValueError(f"doubles = {doubles!r}: expected 2, 4 or 8")
    return doubles


def native_doubles(name: str | None) -> int:
    """Doubles per vector register of the target ``-march=native`` builds for: 8 with
    AVX-512, 4 with AVX, else 2 (SSE2, NEON). The generated kernels write their vectors
    of eight in pieces of this width: GCC lowers a vector wider than the target's
    registers through the stack (on an AVX2 machine the straight-line kernel ran no
    faster than the ELLPACK one it replaces). None (no compiler): 2."""
    return 2 if name is None else _describe_target(name)[1]


def build(text: str, flags: tuple[str, ...], symbol: str, wrap, target: str, fallback: str):
    """The kernel ``wrap(function)`` of the C function ``symbol`` of one source: loaded
    from the cache, or built into it (once more if the cached library does not load);
    None, with one warning, when that fails. ``target``: what else the build depends
    on (what ``-march=native`` resolves to: :func:`native_target`), part of the
    library's digest; ``fallback``: what runs instead, the warning's last clause."""
    name = compiler()
    folder = cache_folder("kernels") if name is not None else None
    if name is None or folder is None:
        return None
    if name not in _IDENTITY:
        _IDENTITY[name] = compiler_identity(name)
    digest = hashlib.sha256(f"{_IDENTITY[name]}\n{target}\n"
                            f"{' '.join(flags)}\n{text}".encode()).hexdigest()[:20]
    library = folder / f"{symbol}_{digest}.so"
    problem = None
    for attempt in range(2):
        try:
            if attempt or not library.exists():
                _compile(name, flags, text, folder, library)
            function = getattr(ctypes.CDLL(str(library)), symbol)
            break
        except (OSError, subprocess.SubprocessError) as error:
            problem = str(error).strip().splitlines()[0] if str(error).strip() else repr(error)
            library.unlink(missing_ok=True)  # a partial or foreign file: build it again
    else:
        warnings.warn(f"the native kernel {symbol} could not be built ({problem}); "
                      f"{fallback}", MesgWarning, stacklevel=4)
        return None
    return wrap(function)


def _compile(name: str, flags, text: str, folder, library) -> None:
    handle, c_path = tempfile.mkstemp(suffix=".c", prefix=".mesg_run_", dir=folder)
    so_path = c_path[:-2] + ".so"
    try:
        with os.fdopen(handle, "w", encoding="utf-8") as stream:
            stream.write(text)
        built = subprocess.run([name, *flags, "-o", so_path, c_path, "-lm"],
                               capture_output=True, text=True, check=False, timeout=300)
        if built.returncode != 0:
            raise OSError(f"{name} failed: {built.stderr.strip()[:300]}")
        os.replace(so_path, library)
    finally:
        for leftover in (c_path, so_path):
            try:
                os.unlink(leftover)
            except OSError:
                pass
