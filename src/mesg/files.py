"""Reading input files safely: one rule for every file mesg reads.

Every input (parameter files, CSV profiles, analyzer and CSV FRF files) is read through
:func:`read_input_bytes` / :func:`read_input_text`, which

* refuse an empty name, and anything that is not a regular file (a directory, a FIFO,
  a socket, a character or block device such as ``/dev/zero``) *before* reading it: the
  path is checked with ``stat``, opened with ``O_NONBLOCK`` (so that opening a FIFO with
  no writer returns at once instead of blocking) and checked again with ``fstat`` on
  the open descriptor (the path may have been swapped in between);
* refuse a file larger than the limit of its kind, counting the bytes actually read
  (a file that grows while it is read is refused too), so that memory stays bounded;
* strip a UTF-8 byte-order mark from text files (Windows editors write one) and name
  the first byte that is not valid text.

The limits (bytes):

========================  ========  ==================================================
kind                      limit     why
========================  ========  ==================================================
TOML parameter file       1 MiB     a full parameter set is under 2 KiB
CSV (profile, FRF)        64 MiB    a 10 min, 1 kHz profile is ~15 MB; an FRF export
                                    of 250 000 points of four paths ~60 MB
SDF binary, DSA ASCII     64 MiB    analyzer traces are kilobytes (3 201 points at
                                    most on the 3567xA); SDF time captures are larger,
                                    but they are not frequency responses
DSA ASCII ``.HDR``        1 MiB     the 35670A header is ~12 KB
========================  ========  ==================================================

Every problem is raised as the error class the caller names (a
:class:`~mesg.errors.MesgError` subclass), with a one-line message naming the file.
This module imports only the standard library and :mod:`mesg.errors`, so the
parameter layer may use it too.
"""

from __future__ import annotations

import os
import stat
from dataclasses import dataclass
from pathlib import Path

from mesg.errors import MesgError

MiB = 1 << 20
#: Size limits by kind of input (bytes); see the module docstring for the reasons.
TOML_LIMIT = 1 * MiB
CSV_LIMIT = 64 * MiB
ANALYZER_LIMIT = 64 * MiB
HEADER_LIMIT = 1 * MiB

UTF8_BOM = b"\xef\xbb\xbf"
_CHUNK = 1 * MiB

_NOT_REGULAR = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
                (stat.S_ISSOCK, "a socket"), (stat.S_ISCHR, "a character device"),
                (stat.S_ISBLK, "a block device"))


def _size(n: int) -> str:
    return f"{n / MiB:.3g} MiB" if n >= MiB else f"{n} bytes"


def _reason(exc: BaseException) -> str:
    return exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)


def input_name(path: str | os.PathLike[str], noun: str, error: type[MesgError]) -> str:
    """The file name of ``path`` as text (as ``pathlib`` shows it), refusing an empty
    one (``Path('')`` would silently be the current folder)."""
    try:
        name = os.fspath(path)
    except TypeError:
        raise error(f"{path!r}: expected a file name for the {noun}") from None
    if isinstance(name, bytes):
        name = os.fsdecode(name)
    if not name:
        raise error(f"'': empty file name; expected the {noun}'s path")
    if "\0" in name:
        raise error(f"{name!r}: a file name cannot hold a NUL character")
    return str(Path(name))


def _check_regular(name: str, mode: int, noun: str, error: type[MesgError]) -> None:
    if stat.S_ISREG(mode):
        return
    what = next((text for test, text in _NOT_REGULAR if test(mode)), "not a regular file")
    raise error(f"{name}: cannot read {noun}: it is {what}, not a regular file")


def _check_size(name: str, size: int, max_bytes: int, noun: str,
                error: type[MesgError]) -> None:
    if size > max_bytes:
        raise error(f"{name}: cannot read {noun}: {_size(size)} exceeds the limit of "
                    f"{_size(max_bytes)} for {noun}s")


def read_input_bytes(path: str | os.PathLike[str], *, noun: str, max_bytes: int,
                     error: type[MesgError]) -> bytes:
    """The whole content of the regular file ``path``, at most ``max_bytes`` long.

    Parameters
    ----------
    path : path
        The file to read.
    noun : str
        What the file is, for messages ("parameter file", "analyzer file").
    max_bytes : int
        The largest accepted size.
    error : type
        The :class:`~mesg.errors.MesgError` subclass to raise.

    Raises
    ------
    error
        Empty name, missing or unreadable file, not a regular file, over the limit.
    """
    name = input_name(path, noun, error)
    try:
        info = os.stat(name)
    except FileNotFoundError:
        raise error(f"{name}: no such {noun}") from None
    except (OSError, ValueError) as exc:
        raise error(f"{name}: cannot read {noun} ({_reason(exc)})") from None
    _check_regular(name, info.st_mode, noun, error)
    _check_size(name, info.st_size, max_bytes, noun, error)
    flags = os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0) \
        | getattr(os, "O_NOCTTY", 0)
    try:
        fd = os.open(name, flags)
    except FileNotFoundError:
        raise error(f"{name}: no such {noun}") from None
    except OSError as exc:
        raise error(f"{name}: cannot read {noun} ({_reason(exc)})") from None
    try:
        info = os.fstat(fd)  # what was opened, not what the name pointed at before
        _check_regular(name, info.st_mode, noun, error)
        _check_size(name, info.st_size, max_bytes, noun, error)
        chunks, total = [], 0
        while True:
            chunk = os.read(fd, min(_CHUNK, max_bytes + 1 - total))
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
            if total > max_bytes:  # the file grew while being read
                _check_size(name, total, max_bytes, noun, error)
    except OSError as exc:
        raise error(f"{name}: cannot read {noun} ({_reason(exc)})") from None
    finally:
        os.close(fd)
    return b"".join(chunks)


def decode_text(data: bytes, name: str, noun: str, error: type[MesgError],
                encoding: str = "utf-8") -> str:
    """``data`` as text: a leading UTF-8 byte-order mark dropped, undecodable bytes a
    one-line ``error`` naming the first one and its line."""
    if data.startswith(UTF8_BOM):
        data = data[len(UTF8_BOM):]
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise error(f"{name} (line {line}): cannot read {noun}: byte "
                    f"0x{data[exc.start]:02x} at offset {exc.start} is not {encoding} "
                    "text") from None


def read_input_text(path: str | os.PathLike[str], *, noun: str, max_bytes: int,
                    error: type[MesgError], encoding: str = "utf-8") -> str:
    """The text of the regular file ``path`` (:func:`read_input_bytes`, then
    :func:`decode_text`: a UTF-8 byte-order mark is dropped)."""
    data = read_input_bytes(path, noun=noun, max_bytes=max_bytes, error=error)
    return decode_text(data, input_name(path, noun, error), noun, error, encoding)


def is_regular_file(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` names a regular file (False for any error, a long name
    included: ``Path.is_file`` raises on ENAMETOOLONG)."""
    try:
        return stat.S_ISREG(os.stat(path).st_mode)
    except (OSError, ValueError, TypeError):
        return False


@dataclass(frozen=True)
class CsvTable:
    """A CSV file split into cells: the header row and the data rows, each row with
    its 1-based line number; blank lines and ``#`` comment lines are left out."""

    source: str
    header: tuple[str, ...]
    header_line: int
    rows: tuple[tuple[int, tuple[str, ...]], ...]

    def where(self, line: int | None = None) -> str:
        """``source (line N)`` for messages (the header's line by default)."""
        return f"{self.source} (line {self.header_line if line is None else line})"


def read_csv_table(path: str | os.PathLike[str], *, noun: str, error: type[MesgError],
                   max_bytes: int = CSV_LIMIT) -> CsvTable:
    """A comma-separated file as a :class:`CsvTable` (read with :func:`read_input_text`).

    An empty file gives an empty header. A column name given twice is refused, naming
    both positions (1-based): with two ``re`` columns, which one is meant is unknown.
    """
    text = read_input_text(path, noun=noun, max_bytes=max_bytes, error=error)
    source = input_name(path, noun, error)
    lines = [(number, line) for number, line in enumerate(text.splitlines(), start=1)
             if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        return CsvTable(source, (), 0, ())
    header_line, header_text = lines[0]
    header = tuple(cell.strip() for cell in header_text.split(","))
    seen: dict[str, int] = {}
    for position, column in enumerate(header, start=1):
        if column in seen:
            raise error(f"{source} (line {header_line}): column {column!r} appears twice "
                        f"(columns {seen[column]} and {position}); each name may appear "
                        "once")
        seen[column] = position
    rows = tuple((number, tuple(line.split(","))) for number, line in lines[1:])
    return CsvTable(source, header, header_line, rows)
