"""No silent NaN: every result is finite before anyone trusts it.

A result that holds NaN or infinity comes from arithmetic that left float64 (an
overflow, a division by a quantity that underflowed to 0, a singular solve), not from
the physics. :func:`require_finite` turns such a result into one
:class:`~mesg.errors.NonFiniteResultError` naming what overflowed and where (the index,
the frequency, the key of a summary), so that the command line prints one line and
exits 1 instead of printing or writing NaN. The library calls it where it returns
results a user would trust (:func:`mesg.loop.closed_loop_frf`,
:func:`mesg.digital.digital_frf`, the bench's procedures); the command line calls it
before every print and write.

Values that are *not applicable* rather than overflowed (a sweep's points after the
rotor was lost, a turntable's asymmetry without rates of both signs, the noise floor
of a run without noise) are the caller's to leave out (or to pass as None in a
document, which :func:`require_finite_document` accepts); everything given is checked.

The argument checks of the public entry points live here too:
:func:`require_instance` (a :class:`~mesg.errors.ArgumentTypeError`),
:func:`real_number` and :func:`real_array` (types, then finiteness and range, as
:class:`~mesg.errors.ConfigurationError`).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from mesg.errors import ArgumentTypeError, ConfigurationError, NonFiniteResultError

__all__ = ["real_array", "real_number", "require_finite", "require_finite_document",
           "require_finite_frf", "require_instance"]


def _describe(value: complex | float) -> str:
    value = complex(value)
    parts = [p for p in (value.real, value.imag) if not math.isfinite(p)]
    return "nan" if any(math.isnan(p) for p in parts) else "inf"


def require_finite(what: str, values: Any, *, where: Sequence | None = None,
                   unit: str = "") -> Any:
    """``values`` unchanged when every element is finite (real and imaginary parts).

    Parameters
    ----------
    what : str
        The result, for the message ("the frequency response", "drive_y").
    values : float, complex or array_like
    where : sequence, optional
        A label per element of the first axis (e.g. the frequencies, Hz); the message
        names the label of the first bad element instead of its index.
    unit : str
        The unit of ``where`` ("Hz").

    Raises
    ------
    NonFiniteResultError
        Naming ``what``, the first non-finite element (its index or label) and its value.
    """
    array = np.asarray(values)
    if array.dtype.kind not in "iufcb":
        raise ArgumentTypeError(f"{what}: expected numbers, got {array.dtype}")
    if array.dtype.kind in "fc":
        bad = ~np.isfinite(array)
        if bad.any():
            index = np.unravel_index(int(np.argmax(bad)), array.shape) if array.ndim else ()
            value = array[index]
            if where is not None and array.ndim:
                at = f" at {where[index[0]]:g}{' ' + unit if unit else ''}"
            else:
                at = f" at index {index[0] if len(index) == 1 else tuple(map(int, index))}" \
                    if array.ndim else ""
            count = int(bad.sum())
            more = f" ({count} of {array.size} values)" if array.size > 1 else ""
            raise NonFiniteResultError(
                f"{what}{at} is {_describe(value)}{more}: the computation overflowed float64 "
                "(or divided by a quantity that underflowed to 0); nothing is output — "
                "bring the arguments or parameters into a physical range")
    return values


def require_finite_frf(response, what: str = "the frequency response"):
    """``response`` (a :class:`~mesg.response.FrequencyResponse`) unchanged when its data
    are finite; else :class:`NonFiniteResultError` naming the first bad path and
    frequency."""
    data = np.asarray(response.data)
    bad = ~np.isfinite(data)
    if bad.any():
        i, o, j = np.unravel_index(int(np.argmax(bad)), data.shape)
        require_finite(f"{what}, {response.inputs[j]} -> {response.outputs[o]},",
                       data[:, o, j], where=response.frequency_hz, unit="Hz")
    return response


def require_finite_document(what: str, document: Any, _path: str = "") -> Any:
    """``document`` (a JSON-ready dict/list tree) unchanged when every number in it is
    finite; None marks a value that does not apply and is accepted.

    Raises
    ------
    NonFiniteResultError
        Naming ``what`` and the key path of the first non-finite number
        (``summary.json: error_vs_digital_model.pos_x.max_abs_db``).
    """
    if isinstance(document, Mapping):
        for key, value in document.items():
            require_finite_document(what, value, f"{_path}.{key}" if _path else str(key))
    elif isinstance(document, (list, tuple)):
        for index, value in enumerate(document):
            require_finite_document(what, value, f"{_path}[{index}]")
    elif isinstance(document, np.ndarray):
        require_finite(f"{what}: {_path}" if _path else what, document)
    elif isinstance(document, (float, complex, np.floating, np.complexfloating)) \
            and not np.isfinite(document):
        require_finite(f"{what}: {_path}" if _path else what, document)
    return document


# --------------------------------------------------------------------------------------
# Argument checks of the public entry points
# --------------------------------------------------------------------------------------

def require_instance(function: str, name: str, value: Any, kind: type | tuple[type, ...],
                     expected: str) -> Any:
    """``value`` when it is an instance of ``kind``; else :class:`ArgumentTypeError`
    ``"{function}: {name} = {value!r}: expected {expected}"``."""
    if not isinstance(value, kind):
        raise ArgumentTypeError(f"{function}: {name} = {_short(value)}: expected {expected}")
    return value


def real_number(function: str, name: str, value: Any, *, minimum: float | None = None,
                positive: bool = False, maximum: float | None = None,
                below: float | None = None, unit: str = "") -> float:
    """``value`` as a finite real float, within the bounds given.

    Raises
    ------
    ArgumentTypeError
        Not a real number (None, a string, a bool, a complex, an array).
    ConfigurationError
        NaN, infinite or out of the bounds; the message names ``function``, ``name``,
        the value and what is allowed.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ArgumentTypeError(f"{function}: {name} = {_short(value)}: expected a real "
                                "number")
    value = float(value)
    u = f" {unit}" if unit else ""
    if not math.isfinite(value):
        raise ConfigurationError(f"{function}: {name} = {value!r}: expected a finite number")
    if positive and not value > 0:
        raise ConfigurationError(f"{function}: {name} = {value!r}{u}: expected a value > 0")
    if minimum is not None and value < minimum:
        raise ConfigurationError(f"{function}: {name} = {value!r}{u}: expected >= "
                                 f"{minimum:g}{u}")
    if maximum is not None and value > maximum:
        raise ConfigurationError(f"{function}: {name} = {value!r}{u}: expected <= "
                                 f"{maximum:g}{u}")
    if below is not None and not value < below:
        raise ConfigurationError(f"{function}: {name} = {value!r}{u}: expected < "
                                 f"{below:g}{u}")
    return value


def real_array(function: str, name: str, values: Any, *, finite: bool = True) -> np.ndarray:
    """``values`` as a float64 array of finite real numbers (``finite=False``: the type
    check alone, NaN and infinity left to the caller's own rule).

    Raises
    ------
    ArgumentTypeError
        Not numbers, or complex numbers (a frequency or a time is real).
    ConfigurationError
        A NaN or infinite element (naming its index).
    """
    if values is None or isinstance(values, (str, bytes)):
        raise ArgumentTypeError(f"{function}: {name} = {_short(values)}: expected an array "
                                "of real numbers")
    try:
        array = np.asarray(values)
    except (TypeError, ValueError):
        raise ArgumentTypeError(f"{function}: {name}: expected an array of real numbers") \
            from None
    if array.dtype.kind == "c" or (array.dtype == object and any(
            isinstance(v, complex) for v in array.ravel().tolist())):
        raise ArgumentTypeError(f"{function}: {name}: complex values; expected real "
                                "numbers")
    if array.dtype.kind not in "iuf":
        raise ArgumentTypeError(f"{function}: {name}: {array.dtype} values; expected real "
                                "numbers")
    array = array.astype(np.float64)
    bad = np.flatnonzero(~np.isfinite(array.ravel())) if finite else ()
    if len(bad):
        raise ConfigurationError(f"{function}: {name}[{int(bad[0])}] = "
                                 f"{float(array.ravel()[bad[0]])!r}: expected finite numbers")
    return array


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else f"{text[:57]}..."
