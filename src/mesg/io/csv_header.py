"""The metadata block of mesg's CSV files: which loop the numbers are of, in which units.

Every CSV mesg writes (``mesg frf``, ``mesg import``, a sweep's ``frf.csv``, a
``mesg simulate`` run) has, right after its row of column names, a block of ``#``
comment lines::

    frequency_hz,re(excite_x->pos_y),im(excite_x->pos_y)
    # mesg 0.1.0 frequency response
    # configuration = inner
    # model = rigid-body
    # stiffness_comp = 1.0
    # outer = null
    # domain = digital
    # units.excite_x = V
    # column_units = Hz,V/V,V/V
    1,0.0012,-0.0004

* The first line names the mesg version that wrote the file and what the file holds
  (:data:`FREQUENCY_RESPONSE`, :data:`SWEEP`, :data:`RUN`).
* Then one ``# key = value`` line per entry of the data's metadata: the same keys as
  the ``metadata`` object of the JSON form (``mesg frf --format json``), a nested object
  flattened with dots (``units.pos_x``, ``stability.verdict``). A value is JSON
  (numbers, ``true``/``false``, ``null`` for a block the loop does not have, lists,
  strings in quotes) unless it is text that JSON does not read (``inner``,
  ``default (seed Table 1)``), which is written bare.
* ``column_units`` gives the unit of each column, in the columns' order: ``Hz`` for
  ``frequency_hz``, a response OUT/IN as ``V/V`` or ``V/(rad/s)``, ``0/1`` for a flag.

The block follows the column names, not precedes them, so that the table reads as a
table without it: ``numpy.loadtxt(path, delimiter=",", comments="#", skiprows=1)``,
``numpy.genfromtxt(path, delimiter=",", names=True)`` and
``pandas.read_csv(path, comment="#")`` give the same array as for a file without the
block, and mesg's readers (:func:`mesg.files.read_csv_table`) skip ``#`` lines wherever
they are. A file without the block (an older mesg's, a spreadsheet's) has no metadata:
:func:`parse_header` returns None for it.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from mesg import __version__
from mesg.errors import MeasuredDataError
from mesg.io.strict_json import strict

#: What a file holds, as its first header line names it.
FREQUENCY_RESPONSE = "frequency response"
SWEEP = "sweep"
RUN = "simulation run"

#: The key of the columns' units (CSV only: the JSON form has no columns).
COLUMN_UNITS = "column_units"
#: The unit of a 0/1 flag column.
FLAG_UNIT = "0/1"

_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_FIRST = re.compile(r"#\s*mesg\s+(\S+)\s+(\S.*?)\s*")
_ENTRY = re.compile(r"#\s*([A-Za-z_][A-Za-z0-9_.]*)\s*=\s*(.*?)\s*")


@dataclass(frozen=True)
class CsvHeader:
    """The metadata block of a CSV file.

    Attributes
    ----------
    version : str
        The mesg version that wrote it.
    kind : str
        What the file holds (:data:`FREQUENCY_RESPONSE`, :data:`SWEEP`, :data:`RUN`).
    metadata : dict
        The entries, nested again (``units.pos_x`` -> ``metadata["units"]["pos_x"]``),
        without ``column_units``.
    column_units : tuple of str or None
        The unit of each column (None when the block gives none).
    """

    version: str
    kind: str
    metadata: dict
    column_units: tuple[str, ...] | None = None


def ratio_unit(output_unit: str, input_unit: str) -> str:
    """The unit of a response OUT/IN: ``V/V``, ``V/(rad/s)``, ``(rad/s)/V``."""
    def term(unit: str) -> str:
        return f"({unit})" if "/" in unit or " " in unit else unit
    return f"{term(output_unit)}/{term(input_unit)}"


def response_unit(units: Mapping | None, input_name: str, output_name: str) -> str | None:
    """The unit of the response ``input_name -> output_name`` from the signals' units
    (``metadata["units"]``); None when either is unknown."""
    if not isinstance(units, Mapping):
        return None
    out, inp = units.get(output_name), units.get(input_name)
    if not (isinstance(out, str) and out and isinstance(inp, str) and inp):
        return None
    return ratio_unit(out, inp)


def _value_text(value) -> str:
    """``value`` as it is written after ``=``: bare text when JSON would not read it
    (so that it reads back as that text), JSON otherwise (a numpy scalar or array as
    its Python value)."""
    if hasattr(value, "tolist"):
        value = value.tolist()
    if isinstance(value, str) and value == value.strip() and value.isprintable():
        try:
            json.loads(value)
        except ValueError:
            return value
    return json.dumps(value, ensure_ascii=False)


def _entries(metadata: Mapping, prefix: str = ""):
    """(key, value) of ``metadata`` flattened: an object whose keys are all names is
    written key by key under ``parent.``; anything else is one value."""
    for key, value in metadata.items():
        if not (isinstance(key, str) and _NAME.fullmatch(key)):
            raise ValueError(f"metadata key {prefix}{key!r}: expected a name (letters, "
                             "digits, _), to be written as a CSV header entry")
        if isinstance(value, Mapping) and value and all(
                isinstance(k, str) and _NAME.fullmatch(k) for k in value):
            yield from _entries(value, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}", value


def header_lines(kind: str, metadata: Mapping,
                 column_units: Sequence[str] | None = None) -> str:
    """The metadata block (each line ending in a newline), for right after the column
    names.

    Parameters
    ----------
    kind : str
        What the file holds (:data:`FREQUENCY_RESPONSE`, :data:`SWEEP`, :data:`RUN`).
    metadata : mapping
        The data's metadata (JSON-ready values, a non-finite number written as null as
        in :mod:`mesg.io.strict_json`; nested mappings are flattened).
    column_units : sequence of str, optional
        One unit per column, written as ``column_units``.

    Raises
    ------
    ValueError
        A metadata key that is not a name, or a key ``column_units``.
    """
    if COLUMN_UNITS in metadata:
        raise ValueError(f"metadata key {COLUMN_UNITS!r} is the header's own")
    lines = [f"# mesg {__version__} {kind}"]
    # the values the JSON form writes: a non-finite number (undefined) as null
    lines += [f"# {key} = {_value_text(value)}"
              for key, value in _entries(strict(dict(metadata)))]
    if column_units is not None:
        lines.append(f"# {COLUMN_UNITS} = {','.join(column_units)}")
    return "\n".join(lines) + "\n"


def _parse_value(text: str):
    try:
        return json.loads(text)
    except ValueError:
        return text


def _nest(flat: list[tuple[str, object, int]], source: str) -> dict:
    nested: dict = {}
    for key, value, line in flat:
        node = nested
        *parents, last = key.split(".")
        for depth, name in enumerate(parents):
            child = node.setdefault(name, {})
            if not isinstance(child, dict):
                raise MeasuredDataError(f"{source} (line {line}): header entry {key} under "
                                        f"{'.'.join(parents[:depth + 1])}, which has a "
                                        "value of its own")
            node = child
        if last in node:
            raise MeasuredDataError(f"{source} (line {line}): header entry {key} is given "
                                    "twice")
        node[last] = value
    return nested


def parse_header(text: str, source: str) -> CsvHeader | None:
    """The metadata block of the CSV ``text`` (None when it has none: an older file, a
    spreadsheet's).

    The block is the ``#`` lines from ``# mesg VERSION KIND`` up to the first data row
    (before or after the column names); other comment lines (``# stability: ...``) are
    passed over. A ``# key = value`` line's value is read as JSON, and as the text itself
    when it is not JSON.

    Raises
    ------
    MeasuredDataError
        An entry given twice, or one nested under an entry that has a value.
    """
    found: CsvHeader | None = None
    flat: list[tuple[str, object, int]] = []
    units: tuple[str, ...] | None = None
    names_seen = False
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip().lstrip("\ufeff")
        if not line:
            continue
        if not line.startswith("#"):
            if names_seen:
                break        # the first data row: the block is over
            names_seen = True
            continue
        if found is None:
            first = _FIRST.fullmatch(line)
            if first is not None:
                found = CsvHeader(first.group(1), first.group(2), {})
            continue
        entry = _ENTRY.fullmatch(line)
        if entry is None:
            continue
        key, value = entry.group(1), entry.group(2)
        if key == COLUMN_UNITS:
            units = tuple(unit.strip() for unit in value.split(","))
        else:
            flat.append((key, _parse_value(value), number))
    if found is None:
        return None
    return CsvHeader(found.version, found.kind, _nest(flat, source), units)
