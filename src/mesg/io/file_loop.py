"""The loop a measured file says it is of: the loop entries of its metadata.

mesg's FRF files name the loop their numbers are of: the metadata block of a CSV
(:mod:`mesg.io.csv_header`) and the ``metadata`` object of the JSON form carry the same
keys (``configuration``, ``model``, ``stiffness_comp``, ``inner``, ``outer``,
``outer_damping``, ``domain``, ``method``, ``prewarp_hz``; a sweep's also ``test``).
:func:`named_loop` reads them back, checked against what the loop options allow, for
the commands that model a measurement (``mesg compare``, ``mesg identify``): they take
the file's loop where the user gives none, and refuse a loop option that contradicts
it. A file that names no configuration (an analyzer's, an older mesg's) names no loop.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from mesg.choices import (
    PRESET_CONFIGURATIONS,
    Configuration,
    Formulation,
    InnerDecoupler,
    Method,
    OuterDecoupler,
    values,
)
from mesg.errors import MeasuredDataError

DOMAINS = ("continuous", "digital")


@dataclass(frozen=True)
class LoopKey:
    """One loop entry of a file's metadata and the command-line option it stands for.

    Attributes
    ----------
    key : str
        The metadata key.
    option : str
        The option (``--loop``).
    dest : str
        Its attribute on the parsed arguments.
    choices : tuple of str or None
        The names allowed; None for a number.
    low, high : float
        For a number: the allowed range, ``low <= value < high`` (``high`` inf: any
        finite value from ``low``); ``low_open``: ``low < value``.
    low_open : bool
    """

    key: str
    option: str
    dest: str
    choices: tuple[str, ...] | None = None
    low: float = 0.0
    high: float = math.inf
    low_open: bool = False

    def check(self, value, source: str):
        """``value`` as the option holds it (a float for a number), or a
        MeasuredDataError naming the file, the key and what is allowed."""
        if self.choices is not None:
            if value not in self.choices:
                raise MeasuredDataError(f"{source}: header {self.key} = {value!r}: expected "
                                        f"one of {', '.join(self.choices)}")
            return value
        allowed = (f"a number {'>' if self.low_open else '>='} {self.low:g}"
                   + ("" if math.isinf(self.high) else f" and < {self.high:g}"))
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise MeasuredDataError(f"{source}: header {self.key} = {value!r}: expected "
                                    f"{allowed}")
        try:
            number = float(value)
        except OverflowError:  # an integer of hundreds of digits
            raise MeasuredDataError(f"{source}: header {self.key} = {value!r}: expected "
                                    f"{allowed}") from None
        above = number > self.low if self.low_open else number >= self.low
        if not (math.isfinite(number) and above and number < self.high):
            raise MeasuredDataError(f"{source}: header {self.key} = {value!r}: expected "
                                    f"{allowed}")
        return number

    def same(self, a, b) -> bool:
        """Whether two values of the option are the same (numbers to 1e-9 relative:
        the file's are written to 17 digits, the user's typed)."""
        if self.choices is not None:
            return a == b
        return math.isclose(float(a), float(b), rel_tol=1e-9, abs_tol=1e-15)

    def text(self, value) -> str:
        """``value`` as the option would be written."""
        return f"{value:g}" if isinstance(value, float) else str(value)


#: The loop entries, in the order the loop options are checked.
LOOP_KEYS = (
    LoopKey("configuration", "--loop", "loop", values(Configuration)),
    LoopKey("model", "--model", "model", values(Formulation)),
    LoopKey("stiffness_comp", "--stiffness-comp", "stiffness_comp"),
    LoopKey("inner", "--inner", "inner", values(InnerDecoupler)),
    LoopKey("outer", "--outer", "outer", values(OuterDecoupler)),
    LoopKey("outer_damping", "--outer-damping", "outer_damping", high=1.0),
    LoopKey("domain", "--domain", "domain", DOMAINS),
    LoopKey("method", "--method", "method", values(Method)),
    LoopKey("prewarp_hz", "--prewarp-hz", "prewarp_hz", low_open=True),
)
#: A sweep's bench test (``mesg sweep --test``).
TEST_KEY = LoopKey("test", "--test", "test", tuple(PRESET_CONFIGURATIONS))
KEYS = {k.key: k for k in (*LOOP_KEYS, TEST_KEY)}


def named_loop(metadata: Mapping, source: str) -> dict[str, object] | None:
    """The loop entries a file's metadata gives (key -> checked value; entries that are
    null, i.e. blocks the loop does not have, left out), with the sweep's ``test`` when
    it has one; None when it names no ``configuration`` (no loop named).

    Raises
    ------
    MeasuredDataError
        An entry whose value no loop option allows (named, with what is allowed).
    """
    if metadata.get("configuration") is None:
        return None
    named = {}
    for key in (*LOOP_KEYS, TEST_KEY):
        value = metadata.get(key.key)
        if value is not None:
            named[key.key] = key.check(value, source)
    if named.get("domain") != "digital":
        named.pop("method", None)      # no DSP: its entries say nothing
        named.pop("prewarp_hz", None)
    return named


def parameter_sets(metadata: Mapping) -> tuple[str, str] | None:
    """The true plant's and the nominal set's sources a file's metadata names
    (``parameters``, ``nominal``: what ``--params`` and ``--nominal`` were), None when
    it names none."""
    plant, nominal = metadata.get("parameters"), metadata.get("nominal")
    if not isinstance(plant, str):
        return None
    return plant, nominal if isinstance(nominal, str) else plant
