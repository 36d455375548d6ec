"""Exact continuous-time frequency responses of the rebalance loop.

At each frequency the loop is solved in closed form from the blocks (DESIGN §1)::

    M theta = -Kv Vc + Kn theta + N Omega                   rotor + torquer
    Vc = Ka (D Gc (Ks theta - phi_e) + k Kc Ks theta)        controller, D, stiffness comp
    =>  L theta = P D Gc phi_e + N Omega,   P = Kv Ka
        L = R + P D Gc Ks,  R = M + k P Kc Ks - Kn
    pos = Ks theta,  drive = Vd = Ka D Gc e,  rate_out = O Vd
    e = Ks theta - phi_e = Ks L^-1 (N Omega - R Ks^-1 phi_e)

(the last form is the same error signal without the cancellation of Ks theta
against phi_e inside the loop's bandwidth, where it would cost log10|loop gain|
digits)
a 2x2 complex solve per frequency (Cramer's rule) in one compiled, parallel pass with
no temporaries; true parameters in M, N, Kv, Ka, Ks, Kn, nominal ones in Kc, D, O and
the design of Gc. Where a C compiler is there the pass runs in the vector C of
:mod:`mesg.loop.frf_vector` (as many frequencies per instruction as a vector register
holds, bitwise the numba kernel's values, 2-4x faster per thread), else in the numba
kernel below.
Nothing is approximated, so the result is exact to rounding: the tests compare it with
the seed's closed forms, the complex (isotropic) form, the state-space
interconnection, python-control and mpmath.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numba
import numpy as np
from numba import njit, prange

from mesg.blocks.controller import zpk_value
from mesg.blocks.decouplers import damping_coefficient, inner_decoupler, outer_decoupler
from mesg.blocks.rotor import mass_matrix, rate_matrix
from mesg.errors import ArgumentTypeError, ConfigurationError
from mesg.finite import require_finite_frf
from mesg.loop import frf_vector
from mesg.loop.config import INPUTS, OUTPUTS, Loop
from mesg.loop.description import describe, has_fast_path, pair
from mesg.params.model import KA_X, KA_Y, KS_X, KS_Y, KV_X, KV_Y
from mesg.response import FrequencyResponse, check_frequency_axis


@njit(cache=True, inline="always")
def _decoupler(s, q, inner, damping):  # pragma: no cover - compiled
    """D(s) when the loop has the inner decoupler, else the identity; ``damping`` holds
    (c_d, w_h) of the damped decoupler (zeros for the seed's)."""
    if inner:
        return inner_decoupler(s, q, damping[0], damping[1])
    return 1.0 + 0j, 0j, 0j, 1.0 + 0j


@njit(cache=True, inline="always")
def _closed_loop_point(index, s_values, p, q, gc_gain, gc_zeros, gc_poles, formulation,
                       inner, damping, outer, outer_c, net, columns, slots,
                       out):  # pragma: no cover - compiled
    """Point ``index``: input ``columns[j]`` into ``out[index, :, j]``, output r into row
    ``slots[r]`` (-1: not asked for, not computed)."""
    px = p[KV_X] * p[KA_X]
    py = p[KV_Y] * p[KA_Y]
    ksx, ksy = p[KS_X], p[KS_Y]
    kax, kay = p[KA_X], p[KA_Y]
    s = s_values[index]
    m11, m12, m21, m22 = mass_matrix(s, p)
    n11, n12, n21, n22 = rate_matrix(s, p, formulation)
    gc = zpk_value(s, gc_gain, gc_zeros, gc_poles)
    d11, d12, d21, d22 = _decoupler(s, q, inner, damping)
    # R = M + k P Kc Ks - Kn, loop matrix L = R + P D Gc Ks.
    r11 = m11 + net[0]
    r22 = m22 + net[1]
    l11 = r11 + px * d11 * gc * ksx
    l12 = m12 + px * d12 * gc * ksy
    l21 = m21 + py * d21 * gc * ksx
    l22 = r22 + py * d22 * gc * ksy
    inv_det = 1.0 / (l11 * l22 - l12 * l21)
    i11, i12, i21, i22 = l22 * inv_det, -l12 * inv_det, -l21 * inv_det, l11 * inv_det
    # Right-hand sides for theta, columns rate_x, rate_y (N), excite_x, excite_y
    # (P D Gc). The error e = Ks theta - phi_e is solved for separately: for the
    # excitation, Ks L^-1 P D Gc - I = -Ks L^-1 R Ks^-1 with R = L - P D Gc Ks,
    # which avoids the cancellation of Ks theta against phi_e where the loop
    # gain is large.
    t1 = (n11, n12, px * d11 * gc, px * d12 * gc)
    t2 = (n21, n22, py * d21 * gc, py * d22 * gc)
    e1 = (n11, n12, -r11 / ksx, -m12 / ksy)
    e2 = (n21, n22, -m21 / ksx, -r22 / ksy)
    # The seed's O after D: O Vd = Kv^-1 B M^-1 R M diag(P/a) Gc e (nominal M, a, b, P;
    # R = Ka / Ka_nom), with M^-1 R M = R + M^-1 [R, M] so that M^-1 never meets M when
    # R is scalar: forming O and Vd apart cancels M^-1 against M numerically, which
    # near a lightly damped nutation costs digits.
    # (D = M diag(P/a) exactly: the seed's D, not the damped one.)
    rate_rows = slots[4] >= 0 or slots[5] >= 0
    direct = outer == 1 and inner and damping[0] == 0.0
    if not rate_rows:
        pass
    elif direct:
        am_x, bm_x, mbm_y, am_y = mass_matrix(s, q)
        rx, ry = kax / q[KA_X], kay / q[KA_Y]
        if rx == ry:
            x11, x12, x21, x22 = rx + 0j, 0j, 0j, ry + 0j
        else:
            c12, c21 = (rx - ry) * bm_x, (ry - rx) * mbm_y
            inv_detm = 1.0 / (am_x * am_y - bm_x * mbm_y)
            x11, x12 = rx - bm_x * c21 * inv_detm, am_y * c12 * inv_detm
            x21, x22 = am_x * c21 * inv_detm, ry - mbm_y * c12 * inv_detm
        wgx = q[KV_X] * q[KA_X] * gc / am_x
        wgy = q[KV_Y] * q[KA_Y] * gc / am_y
    elif outer != 0:
        o11, o12, o21, o22 = outer_decoupler(s, q, outer, outer_c)
    for j in range(columns.size):
        col = columns[j]
        if slots[0] >= 0:
            out[index, slots[0], j] = ksx * (i11 * t1[col] + i12 * t2[col])
        if slots[1] >= 0:
            out[index, slots[1], j] = ksy * (i21 * t1[col] + i22 * t2[col])
        e_x = ksx * (i11 * e1[col] + i12 * e2[col])
        e_y = ksy * (i21 * e1[col] + i22 * e2[col])
        v_x = kax * gc * (d11 * e_x + d12 * e_y)
        v_y = kay * gc * (d21 * e_x + d22 * e_y)
        if slots[2] >= 0:
            out[index, slots[2], j] = v_x
        if slots[3] >= 0:
            out[index, slots[3], j] = v_y
        if not rate_rows:
            continue
        if direct:
            w_x, w_y = wgx * e_x, wgy * e_y
            r_x = bm_x * (x21 * w_x + x22 * w_y) / q[KV_X]
            r_y = mbm_y * (x11 * w_x + x12 * w_y) / q[KV_Y]
        elif outer != 0:
            r_x = o11 * v_x + o12 * v_y
            r_y = o21 * v_x + o22 * v_y
        else:
            r_x, r_y = v_x, v_y
        if slots[4] >= 0:
            out[index, slots[4], j] = r_x
        if slots[5] >= 0:
            out[index, slots[5], j] = r_y


@njit(cache=True)
def _closed_loop_serial(s_values, p, q, gc_gain, gc_zeros, gc_poles, formulation, inner,
                        damping, outer, outer_c, net, columns, slots,
                        out):  # pragma: no cover - compiled
    for index in range(s_values.size):
        _closed_loop_point(index, s_values, p, q, gc_gain, gc_zeros, gc_poles, formulation,
                           inner, damping, outer, outer_c, net, columns, slots, out)


@njit(cache=True, parallel=True)
def _closed_loop_parallel(s_values, p, q, gc_gain, gc_zeros, gc_poles, formulation, inner,
                          damping, outer, outer_c, net, columns, slots,
                          out):  # pragma: no cover - compiled
    for index in prange(s_values.size):
        _closed_loop_point(index, s_values, p, q, gc_gain, gc_zeros, gc_poles, formulation,
                           inner, damping, outer, outer_c, net, columns, slots, out)


@njit(cache=True, inline="always")
def _return_ratio_point(index, s_values, p, q, gc_gain, gc_zeros, gc_poles, inner, damping,
                        net, out):  # pragma: no cover - compiled
    px = p[KV_X] * p[KA_X]
    py = p[KV_Y] * p[KA_Y]
    s = s_values[index]
    m11, m12, m21, m22 = mass_matrix(s, p)
    gc = zpk_value(s, gc_gain, gc_zeros, gc_poles)
    d11, d12, d21, d22 = _decoupler(s, q, inner, damping)
    # Plant seen from the controller output: theta = -(M + k P Kc Ks - Kn)^-1 P D u
    l11 = m11 + net[0]
    l22 = m22 + net[1]
    inv_det = 1.0 / (l11 * l22 - m12 * m21)
    i11, i12, i21, i22 = l22 * inv_det, -m12 * inv_det, -m21 * inv_det, l11 * inv_det
    # L = Gc Ks (.)^-1 P D
    a11, a12 = i11 * px * d11 + i12 * py * d21, i11 * px * d12 + i12 * py * d22
    a21, a22 = i21 * px * d11 + i22 * py * d21, i21 * px * d12 + i22 * py * d22
    out[index, 0, 0] = gc * p[KS_X] * a11
    out[index, 0, 1] = gc * p[KS_X] * a12
    out[index, 1, 0] = gc * p[KS_Y] * a21
    out[index, 1, 1] = gc * p[KS_Y] * a22


@njit(cache=True)
def _return_ratio_serial(s_values, p, q, gc_gain, gc_zeros, gc_poles, inner, damping, net,
                         out):  # pragma: no cover - compiled
    for index in range(s_values.size):
        _return_ratio_point(index, s_values, p, q, gc_gain, gc_zeros, gc_poles, inner, damping,
                            net, out)


@njit(cache=True, parallel=True)
def _return_ratio_parallel(s_values, p, q, gc_gain, gc_zeros, gc_poles, inner, damping, net,
                           out):  # pragma: no cover - compiled
    for index in prange(s_values.size):
        _return_ratio_point(index, s_values, p, q, gc_gain, gc_zeros, gc_poles, inner, damping,
                            net, out)


# Each kernel has a serial and a parallel driver around one per-point function: for the
# many short calls of margin searches and mismatch studies the parallel launch costs
# more than it saves. Measured (benchmarks/bench_frf.py --threshold, 2 cores, warm
# threads): serial and parallel are even at 32 points, parallel 1.36x faster at 256 and
# 2.3x at 4096; 256 keeps the gain when the other core is busy. (Two drivers, not one
# function jitted twice: numba's disk cache keys on the function, so the two variants
# would share a file.)
PARALLEL_MIN_POINTS = 256
#: The vector C kernel of :mod:`mesg.loop.frf_vector` is the closed loop's route where a
#: C compiler is there, from this many points on: its call through ctypes costs about
#: 60 us more than the numba kernel's, which a point at a quarter of the numba kernel's
#: cost pays back from about 100 points (the two give the same bits, so the choice
#: changes no value).
VECTOR_MIN_POINTS = 128
#: The vector kernel splits the points between threads from this many on. Measured
#: (benchmarks/bench_frf.py --threshold, 2 vCPUs): its divisions keep the two busy
#: together no faster than one up to 65536 points (the vCPUs share one divider); a
#: larger result (over glibc's 32 MB mmap limit) is fresh memory whose first touch the
#: two threads share, 1.5x faster at 1e5 points.
VECTOR_THREADS_MIN_POINTS = 65536
_CLOSED_LOOP = (_closed_loop_serial, _closed_loop_parallel)
_RETURN_RATIO = (_return_ratio_serial, _return_ratio_parallel)


def _kernel(kernels, n: int):
    return kernels[n >= PARALLEL_MIN_POINTS]


def frequency_axis(frequency_hz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Validated frequencies (Hz, float64, contiguous) and s = j 2 pi f.

    Raises
    ------
    ConfigurationError
        Empty, non-finite, non-positive or not strictly increasing, naming the index.
    """
    from mesg.finite import real_array

    f = check_frequency_axis(np.atleast_1d(real_array("frequency axis", "frequency_hz",
                                                      frequency_hz, finite=False)),
                             "frequency")
    if not math.isfinite(2 * math.pi * float(f[-1])):  # Python floats: no warning
        raise ConfigurationError(f"frequency {f[-1]:g} Hz: s = j 2 pi f overflows float64; "
                                 "expected frequencies below 2.8e307 Hz")
    return f, 2j * np.pi * f


def check_loop(function: str, loop) -> Loop:
    """``loop`` when it is a :class:`~mesg.loop.Loop`, else
    :class:`~mesg.errors.ArgumentTypeError` naming ``function``."""
    from mesg.finite import require_instance

    return require_instance(function, "loop", loop, Loop,
                            "a mesg.Loop (mesg.Loop.build(params, options))")


def _controller_arrays(loop: Loop):
    c = loop.design.controller
    return (float(c.gain), np.ascontiguousarray(c.zeros, dtype=np.complex128),
            np.ascontiguousarray(c.poles, dtype=np.complex128))


def closed_loop_frf(loop: Loop, frequency_hz: np.ndarray, *,
                    inputs: Sequence[str] | None = None,
                    outputs: Sequence[str] | None = None,
                    out: np.ndarray | None = None) -> FrequencyResponse:
    """Every input to every output of the closed loop at ``frequency_hz`` (or the
    paths from ``inputs`` to ``outputs`` only).

    Parameters
    ----------
    loop : Loop
    frequency_hz : array_like, shape (n,)
        Positive, strictly increasing frequencies, Hz.
    inputs, outputs : sequence of str, optional
        The inputs (of :data:`~mesg.loop.INPUTS`) and outputs (of
        :data:`~mesg.loop.OUTPUTS`) to compute, in that order, each once; default all.
        Only those paths are computed (one path in about 40 % of the time of all 24);
        their values are those of the whole response, bit for bit.
    out : ndarray, shape (n, len(outputs), len(inputs)), complex128, C-contiguous, optional
        Where to write the response (on the compiled path a buffer reused across calls
        saves allocating and first touching a fresh one, about 2 ms of 21 at 1e5
        points); the result's ``data`` is this array, so an earlier result written into
        the same buffer changes with it.

    Returns
    -------
    FrequencyResponse
        Inputs :data:`~mesg.loop.INPUTS` (rate in rad/s, excitation in V) or
        ``inputs``, outputs :data:`~mesg.loop.OUTPUTS` (V) or ``outputs``; ``data``
        shaped (n, outputs, inputs), every value finite.

    Raises
    ------
    ArgumentTypeError
        ``loop`` is not a :class:`Loop`; ``frequency_hz`` is not real numbers (complex).
    ConfigurationError
        ``frequency_hz`` is empty, not finite, not > 0 or not strictly increasing; an
        unknown, repeated or empty list of inputs or outputs.
    NonFiniteResultError
        A response value is NaN or infinite (the loop's equations overflow or underflow
        float64 at that frequency, e.g. 1e300 Hz or 1e-308 Hz, or with extreme
        parameters): refused, naming the path and the frequency, rather than returned.
        (0 Hz, where D's integrator makes the response infinite, is not a frequency
        this accepts.)
    """
    check_loop("closed_loop_frf", loop)
    f, s = frequency_axis(frequency_hz)
    inputs = _names("inputs", inputs, INPUTS)
    outputs = _names("outputs", outputs, OUTPUTS)
    shape = (f.size, len(outputs), len(inputs))
    if out is not None and not (isinstance(out, np.ndarray) and out.shape == shape
                                and out.dtype == np.complex128 and out.flags.c_contiguous
                                and out.flags.writeable):
        got = (f"{out.dtype} {out.shape}" if isinstance(out, np.ndarray)
               else type(out).__name__)
        raise ConfigurationError(f"closed_loop_frf: out must be a writeable C-contiguous "
                                 f"complex128 array of shape {shape}; got {got}")
    opts = loop.options
    outer = opts.outer.code if opts.configuration.has_outer else 0
    checked = False
    fast = has_fast_path(loop)
    if fast:
        out = np.empty(shape, dtype=np.complex128) if out is None else out
        columns = np.array([INPUTS.index(name) for name in inputs], dtype=np.int64)
        slots = np.full(len(OUTPUTS), -1, dtype=np.int64)
        for slot, name in enumerate(outputs):
            slots[OUTPUTS.index(name)] = slot
        arguments = (s, loop.plant.plant_vector(), loop.nominal.plant_vector(),
                     *_controller_arrays(loop), opts.formulation.code,
                     opts.configuration.has_inner, np.array(loop.inner_damping), outer,
                     damping_coefficient(loop.nominal, opts.outer_damping),
                     np.array(loop.net_stiffness), columns, slots)
        vector = frf_vector.kernel() if f.size >= VECTOR_MIN_POINTS else None
        if vector is not None:
            threads = numba.get_num_threads() if f.size >= VECTOR_THREADS_MIN_POINTS else 1
            status = vector(*arguments, out, threads=threads)
            if status == frf_vector.SINGULAR:
                out[:] = _singular_points(s, out)
            checked = status == frf_vector.FINITE  # checked as written: no second pass
        else:
            try:
                _kernel(_CLOSED_LOOP, f.size)(*arguments, out)
            except ZeroDivisionError:  # the 2x2 loop matrix underflowed to exactly singular
                out[:] = _singular_points(s, out)
    elif out is None:
        out = general_frf(loop, f, inputs, outputs)
    else:
        out[...] = general_frf(loop, f, inputs, outputs)
    metadata = {**loop_metadata(loop), "domain": "continuous"}
    # the compiled route's out was made or checked above for its shape, and the axis is
    # frequency_axis's: not checked again
    response = FrequencyResponse._from_checked(f, out, inputs, outputs, metadata) \
        if fast else FrequencyResponse(f, out, inputs, outputs, metadata)
    return response if checked else require_finite_frf(response, "closed_loop_frf")


def _names(what: str, given: Sequence[str] | None, allowed: tuple[str, ...]
           ) -> tuple[str, ...]:
    """``given`` checked against ``allowed`` (all of them for None)."""
    if given is None:
        return allowed
    if isinstance(given, str):
        raise ArgumentTypeError(f"closed_loop_frf: {what} = {given!r}: expected a sequence "
                                f"of names, e.g. ({allowed[0]!r},)")
    try:
        names = tuple(given)
    except TypeError:
        raise ArgumentTypeError(f"closed_loop_frf: {what} = {given!r}: expected a sequence "
                                f"of names, e.g. ({allowed[0]!r},)") from None
    unknown = [n for n in names if n not in allowed]
    if unknown or not names or len(set(names)) != len(names):
        problem = (f"unknown {unknown[0]!r}" if unknown else
                   "none given" if not names else "a name repeated")
        raise ConfigurationError(f"closed_loop_frf: {what} = {list(names)}: {problem}; "
                                 f"expected distinct names of {', '.join(allowed)}")
    return names


def _singular_points(s: np.ndarray, out: np.ndarray) -> np.ndarray:
    """NaN at the points the compiled kernel could not solve: it stops at the first
    division by an exactly zero determinant (numba raises instead of returning inf), so
    every point is marked and :func:`require_finite_frf` names the first frequency."""
    return np.full_like(out, np.nan)


def general_frf(loop: Loop, frequency_hz: np.ndarray,
                inputs: tuple[str, ...] = INPUTS, outputs: tuple[str, ...] = OUTPUTS
                ) -> np.ndarray:
    """``inputs`` (default every input) to ``outputs`` (every output) from the loop's
    one description (:meth:`~mesg.loop.description.LoopDescription.frequency_response`):
    the general route, for any block list; shape (n, outputs, inputs).
    :func:`closed_loop_frf` uses it when the loop has blocks the compiled closed form
    does not know."""
    return describe(loop).frequency_response(frequency_hz, inputs, outputs)


def loop_metadata(loop: Loop) -> dict:
    """What an FRF of ``loop`` carries as metadata: the loop's options (configuration,
    model, stiffness_comp, outer and inner when present, the anti-alias corner when the
    plant has one), the signals' units and where the parameters came from. Every model
    FRF (continuous, digital, the virtual bench) starts from this one dict."""
    opts = loop.options
    return {"configuration": opts.configuration.value, "model": opts.formulation.value,
            "stiffness_comp": opts.k,
            "outer": opts.outer.value if opts.configuration.has_outer else None,
            "inner": opts.inner.value if opts.configuration.has_inner else None,
            **({} if loop.plant.electronics.antialias_hz is None
               else {"antialias_hz": loop.plant.electronics.antialias_hz}),
            "units": {"rate_x": "rad/s", "rate_y": "rad/s", "excite_x": "V",
                      "excite_y": "V", **dict.fromkeys(OUTPUTS, "V")},
            "parameters": loop.plant.source, "nominal": loop.nominal.source}


def loop_return_ratio(loop: Loop, s: np.ndarray) -> np.ndarray:
    """The 2x2 return ratio broken at the controller output (the DAC), shape (n, 2, 2).

    L(s) = Gc Ks (M + k P Kc Ks - Kn)^-1 P D: stiffness compensation and D stay
    inside, so with matched parameters and D each axis is the decoupled loop
    Kv Ka Ks Gc / (Je s^2 + C s) the controller was designed on. The closed loop is
    (I + L)^-1. The rate input and the formulation do not enter. Loops with blocks the
    compiled closed form does not know take the general route (the description broken
    at ``u``).
    """
    s = np.ascontiguousarray(np.atleast_1d(s), dtype=np.complex128)
    if not has_fast_path(loop):
        broken = describe(loop).broken("u")
        return -broken.response_at(s, pair("u"), pair("u_loop"))
    out = np.empty((s.size, 2, 2), dtype=np.complex128)
    _kernel(_RETURN_RATIO, s.size)(s, loop.plant.plant_vector(), loop.nominal.plant_vector(),
                         *_controller_arrays(loop), loop.options.configuration.has_inner,
                         np.array(loop.inner_damping),
                         np.array(loop.net_stiffness), out)
    return out
