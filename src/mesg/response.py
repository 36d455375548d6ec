"""The frequency-response container and pure metrics on it.

One container for every FRF in mesg, model or measured: a frequency axis in Hz, a
complex array shaped (n_freq, n_out, n_in) — frequency first — and the names of the
inputs and outputs (the signal names of DESIGN §1 for loop responses). Like
scikit-rf's split of a Frequency from the Network it carries, the math lives in pure
functions on arrays; the object only names them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from mesg.errors import ConfigurationError


def first_bad_frequency(f: np.ndarray) -> int | None:
    """Index of the first point of the 1-D float array ``f`` that is not finite, not
    > 0 Hz or not above its predecessor; None when there is none."""
    # the usual case in four passes without temporaries of indices (a fifth of a
    # 1e3-point closed_loop_frf went to finding no bad point, twice)
    if f.size and np.isfinite(f).all() and f[0] > 0 and (f[1:] > f[:-1]).all():
        return None
    bad = np.flatnonzero(~np.isfinite(f) | (f <= 0))
    with np.errstate(invalid="ignore"):  # inf - inf: that point is already in ``bad``
        steps = np.flatnonzero(np.diff(f) <= 0) + 1
    found = [int(i[0]) for i in (bad, steps) if i.size]
    return min(found) if found else None


def frequency_axis_problem(f, name: str = "frequency_hz") -> str | None:
    """What keeps ``f`` from being a frequency axis, in one line naming ``name``, the
    index and the value; None when it is one.

    A frequency axis is a non-empty 1-D sequence of finite frequencies > 0 Hz, strictly
    increasing. This is the one statement of that rule: the model responses
    (:func:`mesg.loop.frf.frequency_axis`), the measured-file readers (:mod:`mesg.io`)
    and the command line's ``--freq-hz`` all ask it.
    """
    try:
        f = np.asarray(f, dtype=float)
    except (TypeError, ValueError):
        return f"{name}: expected a list of numbers (frequencies, Hz)"
    if f.ndim != 1 or f.size == 0:
        return f"{name}: got shape {f.shape}; expected a non-empty 1-D list of values > 0 Hz"
    i = first_bad_frequency(f)
    if i is None:
        return None
    if not (math.isfinite(f[i]) and f[i] > 0):
        return f"{name}[{i}] = {float(f[i])!r}: frequencies must be finite and > 0 Hz"
    return (f"{name}[{i}] = {float(f[i])!r} does not exceed {name}[{i - 1}] = "
            f"{float(f[i - 1])!r}: frequencies must strictly increase")


def check_frequency_axis(f, name: str = "frequency_hz",
                         error: type[Exception] = ConfigurationError) -> np.ndarray:
    """``f`` as a validated frequency axis (float64, contiguous, 1-D).

    Raises
    ------
    error
        :class:`ConfigurationError` unless given (e.g. ``MeasuredDataError`` for a
        file), with the message of :func:`frequency_axis_problem`.
    """
    problem = frequency_axis_problem(f, name)
    if problem is not None:
        raise error(problem)
    return np.ascontiguousarray(f, dtype=np.float64)


def db(values: np.ndarray) -> np.ndarray:
    """20 log10 |values| (DESIGN §5)."""
    with np.errstate(divide="ignore"):
        return 20.0 * np.log10(np.abs(values))


@dataclass(frozen=True, eq=False)
class FrequencyResponse:
    """A batched frequency response.

    Attributes
    ----------
    frequency_hz : ndarray, shape (n,)
        Strictly increasing, positive.
    data : ndarray of complex, shape (n, n_out, n_in)
    inputs, outputs : tuple of str
    metadata : dict
        Free-form description (configuration, file header, ...).
    """

    frequency_hz: np.ndarray
    data: np.ndarray
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    metadata: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        f = np.asarray(self.frequency_hz, dtype=float)
        d = np.asarray(self.data, dtype=complex)
        if f.ndim != 1 or d.shape != (f.size, len(self.outputs), len(self.inputs)):
            raise ConfigurationError(f"FrequencyResponse data has shape {d.shape}, expected "
                                     f"{(f.size, len(self.outputs), len(self.inputs))}")
        if f.size:  # an empty response (no measured point) is legal
            check_frequency_axis(f)
        object.__setattr__(self, "frequency_hz", f)
        object.__setattr__(self, "data", d)

    @classmethod
    def _from_checked(cls, frequency_hz: np.ndarray, data: np.ndarray,
                      inputs: tuple[str, ...], outputs: tuple[str, ...],
                      metadata: dict) -> FrequencyResponse:
        """A response whose maker has checked its axis (a float64 frequency axis) and
        built ``data`` (complex128, shaped to the axis and the names) itself: the model
        FRF, where checking the axis again cost a twentieth of a 1e3-point call."""
        response = object.__new__(cls)
        for name, value in (("frequency_hz", frequency_hz), ("data", data),
                            ("inputs", inputs), ("outputs", outputs), ("metadata", metadata)):
            object.__setattr__(response, name, value)
        return response

    def path(self, input_name: str, output_name: str) -> np.ndarray:
        """The complex response from ``input_name`` to ``output_name``, shape (n,)."""
        return self.data[:, self._index(self.outputs, output_name, "output"),
                         self._index(self.inputs, input_name, "input")]

    def select(self, inputs: Sequence[str], outputs: Sequence[str]) -> FrequencyResponse:
        """The sub-response on the named inputs and outputs."""
        rows = [self._index(self.outputs, name, "output") for name in outputs]
        cols = [self._index(self.inputs, name, "input") for name in inputs]
        return FrequencyResponse(self.frequency_hz, self.data[:, rows][:, :, cols],
                                 tuple(inputs), tuple(outputs), dict(self.metadata))

    @staticmethod
    def _index(names: tuple[str, ...], name: str, kind: str) -> int:
        try:
            return names.index(name)
        except ValueError:
            raise ConfigurationError(f"unknown {kind} '{name}'; allowed: "
                                     f"{', '.join(names)}") from None


def rate_coupling_db(frf: FrequencyResponse) -> np.ndarray:
    """Cross-axis-to-sensing ratio of the rate output for a rate about x, dB."""
    return db(frf.path("rate_x", "rate_out_x") / frf.path("rate_x", "rate_out_y"))


def position_coupling_db(frf: FrequencyResponse) -> np.ndarray:
    """excite_x -> pos_y over excite_x -> pos_x, dB (the seed's position coupling)."""
    return db(frf.path("excite_x", "pos_y") / frf.path("excite_x", "pos_x"))


def position_attenuation_db(without_d: FrequencyResponse, with_d: FrequencyResponse
                            ) -> np.ndarray:
    """How much D reduces the excite_x -> pos_y coupling, dB (seed Figs. 6, 12)."""
    return db(without_d.path("excite_x", "pos_y") / with_d.path("excite_x", "pos_y"))


def frf_errors(measured: np.ndarray, model: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Magnitude error (dB) and phase error (degrees, wrapped to (-180, 180]) of a
    measured response against a model at the same frequencies."""
    ratio = np.asarray(measured) / np.asarray(model)
    return db(ratio), np.degrees(np.angle(ratio))
