"""The z-domain frequency response of the digital loop.

The linear discrete loop (:meth:`mesg.digital.model.LureSystem.linear`: ideal ADC,
unsaturated DAC) evaluated on the unit circle, z = exp(j 2 pi f T), with the rate
input's first-order hold making its input matrix depend on z (the rate enters at
samples k and k + 1). Solved in chunks of frequencies so memory stays bounded.
"""

from __future__ import annotations

import numpy as np

from mesg.digital.model import W_COLUMNS, DigitalOptions, LinearDiscrete, digital_loop
from mesg.errors import ConfigurationError
from mesg.finite import require_finite_frf, require_instance
from mesg.loop.config import INPUTS, OUTPUTS, Loop
from mesg.loop.frf import check_loop, frequency_axis, loop_metadata
from mesg.response import FrequencyResponse

_CHUNK = 512


def frequency_response_z(system: LinearDiscrete, frequency_hz: np.ndarray,
                         rows: list[int], cols: dict[str, tuple[int, ...]]) -> np.ndarray:
    """C (zI - A)^-1 B(z) + D(z) on z = exp(j 2 pi f T) for the chosen output rows and
    input groups: each entry of ``cols`` lists the w columns that carry that input at
    sample offsets 0, 1, ... (the rate enters at k and k + 1)."""
    f = np.asarray(frequency_hz, dtype=float)
    z = np.exp(2j * np.pi * f * system.period_s)
    n = system.A.shape[0]
    names = list(cols)
    B = np.zeros((f.size, n, len(names)), dtype=complex)
    D = np.zeros((f.size, len(rows), len(names)), dtype=complex)
    for j, name in enumerate(names):
        for offset, col in enumerate(cols[name]):
            B[:, :, j] += z[:, None] ** offset * system.B[:, col]
            D[:, :, j] += z[:, None] ** offset * system.D[rows, col]
    out = np.empty((f.size, len(rows), len(names)), dtype=complex)
    C = system.C[rows]
    for start in range(0, f.size, _CHUNK):  # bounded memory: (chunk, n, n) at a time
        part = slice(start, start + _CHUNK)
        M = z[part, None, None] * np.eye(n) - system.A
        out[part] = np.einsum("on,fni->foi", C, np.linalg.solve(M, B[part])) + D[part]
    return out


def digital_frf(loop: Loop, frequency_hz: np.ndarray, options: DigitalOptions | None = None):
    """The z-domain frequency response of the digital loop, every input to every output.

    Returns a :class:`~mesg.response.FrequencyResponse` with the same inputs and
    outputs as :func:`mesg.loop.closed_loop_frf`; frequencies must lie below the
    Nyquist frequency.

    Raises
    ------
    ArgumentTypeError
        ``loop`` is not a :class:`~mesg.loop.Loop`, ``options`` not a
        :class:`~mesg.digital.DigitalOptions` (or None), ``frequency_hz`` not real.
    ConfigurationError
        A bad frequency axis, or a frequency at or above the Nyquist frequency.
    NonFiniteResultError
        A response value is NaN or infinite (a frequency so low that z rounds to 1 where
        the loop has an integrator, an overflow with extreme parameters): refused,
        naming the path and the frequency, as in :func:`mesg.loop.closed_loop_frf`.
    """
    check_loop("digital_frf", loop)
    if options is not None:
        require_instance("digital_frf", "options", options, DigitalOptions,
                         "a mesg.digital.DigitalOptions or None")
    f, _ = frequency_axis(frequency_hz)
    nyquist = loop.plant.electronics.sample_rate_hz / 2
    if f[-1] >= nyquist:
        raise ConfigurationError(f"frequency {f[-1]:g} Hz: the digital loop's response is "
                                 f"defined below the Nyquist frequency {nyquist:g} Hz")
    options = options or DigitalOptions()
    system = digital_loop(loop, options).linear()
    try:
        with np.errstate(all="ignore"):  # non-finite values are refused just below
            data = frequency_response_z(system, f, list(range(len(OUTPUTS))), W_COLUMNS)
    except np.linalg.LinAlgError:  # zI - A exactly singular: z rounded onto a pole
        data = np.full((f.size, len(OUTPUTS), len(INPUTS)), np.nan + 0j)
    return require_finite_frf(FrequencyResponse(f, data, INPUTS, OUTPUTS, {
        **loop_metadata(loop), "domain": "digital", "method": options.method.value,
        "sample_rate_hz": loop.plant.electronics.sample_rate_hz,
        "compute_delay_samples": loop.plant.electronics.compute_delay_samples}),
        "digital_frf")
