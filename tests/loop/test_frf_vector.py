"""The vector C kernel of the closed loop's FRF (``mesg.loop.frf_vector``) against the
numba kernel it transcribes: bitwise the same values on every configuration,
formulation, outer and inner decoupler, a mismatched and an anisotropic gyro, any
number of points (whole vectors and a short tail), one and two threads, and any
requested paths; a zero divisor reported where numba raises; the numba route without
a compiler."""

from __future__ import annotations

import itertools
import warnings

import numpy as np
import pytest

import mesg
from mesg.blocks.decouplers import damping_coefficient
from mesg.loop import frf, frf_vector
from mesg.params import params_from_mapping

ANISOTROPIC = {"rotor": {"Je": [7.0e-13, 7.4e-13], "C": [1.1e-9, 1.3e-9],
                         "lambda": [2.0e-9, 2.6e-9]},
               "electronics": {"Kv": [1.9e-10, 2.1e-10], "Ka": [1.0, 1.05],
                               "Ks": [2.4, 2.6]}}


def _arguments(loop, s, columns=range(4), slots=range(6)):
    opts = loop.options
    outer = opts.outer.code if opts.configuration.has_outer else 0
    return (s, loop.plant.plant_vector(), loop.nominal.plant_vector(),
            *frf._controller_arrays(loop), opts.formulation.code,
            opts.configuration.has_inner, np.array(loop.inner_damping), outer,
            damping_coefficient(loop.nominal, opts.outer_damping),
            np.array(loop.net_stiffness), np.asarray(list(columns), dtype=np.int64),
            np.asarray(list(slots), dtype=np.int64))


def _both(loop, s, columns=range(4), slots=range(6), threads=1):
    arguments = _arguments(loop, s, columns, slots)
    shape = (s.size, int(np.count_nonzero(arguments[-1] >= 0)), arguments[-2].size)
    numba_out, vector_out = np.empty(shape, complex), np.empty(shape, complex)
    frf._closed_loop_serial(*arguments, numba_out)
    kernel = frf_vector.kernel()
    assert kernel is not None  # the machine has a C compiler
    assert kernel(*arguments, vector_out, threads=threads) == frf_vector.FINITE
    return numba_out, vector_out


def _bitwise(a, b) -> bool:
    return np.array_equal(a.view(np.int64), b.view(np.int64))


@pytest.mark.parametrize("configuration, formulation, outer, inner", list(itertools.product(
    ["plain", "stiffness", "inner", "full"], ["rigid-body", "paper"], ["paper", "rigid-body"],
    ["seed", "damped"])))
def test_bitwise_on_every_loop(configuration, formulation, outer, inner):
    options = mesg.LoopOptions(configuration, formulation, outer=outer, inner=inner)
    loop = mesg.Loop.build(mesg.load_params(), options)
    s = 2j * np.pi * np.logspace(-2, 5, 1003)
    assert _bitwise(*_both(loop, s))


@pytest.mark.filterwarnings("ignore::mesg.errors.MesgWarning")
@pytest.mark.parametrize("configuration", ["inner", "full"])
def test_bitwise_mismatched_and_anisotropic(configuration):
    """A true gyro other than the nominal the design uses (the direct route of O with
    Ka off its nominal value), and an anisotropic one."""
    nominal = mesg.load_params()
    true = params_from_mapping(ANISOTROPIC)
    for inner in ("seed", "damped"):
        options = mesg.LoopOptions(configuration, "paper", inner=inner)
        for loop in (mesg.Loop.build(true, options, nominal=nominal),
                     mesg.Loop.build(true, options)):
            s = 2j * np.pi * np.logspace(-1, 4, 517)
            assert _bitwise(*_both(loop, s))


@pytest.mark.parametrize("doubles", [2, 4, 8])
def test_bitwise_at_every_vector_width(doubles, tmp_path, monkeypatch):
    """Vectors of 2, 4 or 8 frequencies (SSE2 or NEON, AVX, AVX-512; the compiler lowers
    a width its target lacks): the same bits, with a short tail and on two threads, and
    a zero divisor still reported."""
    from mesg import native

    monkeypatch.setenv("MESG_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(frf_vector, "_LOADED", [])
    monkeypatch.setattr(native, "native_doubles", lambda name: doubles)
    options = mesg.LoopOptions("full", "paper", inner="damped")
    loop = mesg.Loop.build(params_from_mapping(ANISOTROPIC), options,
                           nominal=mesg.load_params())
    for points, threads in ((1, 1), (doubles + 3, 1), (4099, 2)):
        s = 2j * np.pi * np.logspace(-1, 4, points)
        assert _bitwise(*_both(loop, s, threads=threads))
    assert f"vector_size({8 * doubles})" in frf_vector.source(doubles)
    assert list(tmp_path.glob("kernels/mesg_frf_*.so"))  # built at this width, here
    zero = _arguments(mesg.Loop.build(mesg.load_params(), mesg.LoopOptions("inner")),
                      np.array([0j, 1j, 2j]))  # a_y = 0 at s = 0, as below
    assert frf_vector.kernel()(*zero, np.empty((3, 6, 4), complex)) == frf_vector.SINGULAR


@pytest.mark.parametrize("points", [1, 7, 8, 9, 17, 4099])
@pytest.mark.parametrize("threads", [1, 2])
def test_any_number_of_points_and_threads(points, threads):
    loop = mesg.Loop.build(mesg.load_params(), mesg.LoopOptions("full"))
    s = 2j * np.pi * np.logspace(-1, 4, points)
    assert _bitwise(*_both(loop, s, threads=threads))


def test_requested_paths_and_complex_s():
    """Some inputs and outputs only (the others not computed), in any order, and s off
    the imaginary axis (the kernel takes any complex s)."""
    loop = mesg.Loop.build(mesg.load_params(), mesg.LoopOptions("full", "paper"))
    rng = np.random.default_rng(3)
    s = 2j * np.pi * np.logspace(-1, 4, 300) + rng.normal(0, 50, 300)
    whole = _both(loop, s)[0]
    slots = np.array([-1, -1, -1, -1, 0, 1])  # rate_out_x, rate_out_y only
    numba_out, vector_out = _both(loop, s, columns=[3, 0], slots=slots)
    assert _bitwise(numba_out, vector_out)
    assert _bitwise(vector_out, np.ascontiguousarray(whole[:, 4:6][:, :, [3, 0]]))


def test_a_zero_divisor_is_reported_where_numba_raises():
    """At s = 0 the inner decoupler divides by a_y = 0: numba raises ZeroDivisionError,
    the vector kernel returns False (closed_loop_frf then marks the response as
    singular either way)."""
    loop = mesg.Loop.build(mesg.load_params(), mesg.LoopOptions("inner"))
    s = np.array([0j, 1j, 2j])
    arguments = _arguments(loop, s)
    with pytest.raises(ZeroDivisionError):
        frf._closed_loop_serial(*arguments, np.empty((3, 6, 4), complex))
    assert frf_vector.kernel()(*arguments, np.empty((3, 6, 4), complex)) == frf_vector.SINGULAR


def test_closed_loop_frf_takes_the_vector_route_and_agrees_without_it(monkeypatch):
    """closed_loop_frf runs the vector kernel from VECTOR_MIN_POINTS on (the numba one
    below), and its values are those of the numba route (MESG_ENGINE=ellpack) bit for
    bit, below that threshold, above it and above the threads'."""
    loop = mesg.Loop.build(mesg.load_params(), mesg.LoopOptions("full"))
    real, ran = frf_vector.kernel, []

    def spy():
        kernel = real()
        if kernel is None:
            return None
        return lambda *arguments, **options: (ran.append(arguments[0].size),
                                              kernel(*arguments, **options))[1]

    monkeypatch.setattr(frf_vector, "kernel", spy)
    for points in (frf.VECTOR_MIN_POINTS - 1, frf.VECTOR_MIN_POINTS + 3,
                   frf.VECTOR_THREADS_MIN_POINTS + 5):
        f = np.logspace(-1, 4, points)
        ran.clear()
        vector = frf.closed_loop_frf(loop, f).data
        assert ran == ([points] if points >= frf.VECTOR_MIN_POINTS else [])
        monkeypatch.setenv("MESG_ENGINE", "ellpack")
        assert frf_vector.kernel() is None
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            numba_route = frf.closed_loop_frf(loop, f).data
        monkeypatch.delenv("MESG_ENGINE")
        assert _bitwise(vector, numba_route)


def test_out_of_shape_is_refused():
    loop = mesg.Loop.build(mesg.load_params(), mesg.LoopOptions("full"))
    s = 2j * np.pi * np.logspace(0, 3, 10)
    with pytest.raises(ValueError, match="out does not fit"):
        frf_vector.kernel()(*_arguments(loop, s), np.empty((10, 6, 3), complex))


def test_a_failing_compiler_warns_once_and_keeps_the_numba_route(tmp_path, monkeypatch):
    from mesg import native
    from mesg.errors import MesgWarning

    loop = mesg.Loop.build(mesg.load_params(), mesg.LoopOptions("full"))
    f = np.logspace(0, 3, 50)
    expected = frf.closed_loop_frf(loop, f).data
    monkeypatch.setenv("MESG_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("CC", "false")
    monkeypatch.setattr(frf_vector, "_LOADED", [])
    monkeypatch.setattr(native, "_IDENTITY", {})
    with pytest.warns(MesgWarning, match="mesg_frf could not be built.*numba kernel"):
        assert frf_vector.kernel() is None
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the failure is remembered: no second warning
        assert _bitwise(frf.closed_loop_frf(loop, f).data, expected)


def test_a_value_that_overflows_is_reported_and_named():
    """At 1e150 Hz the loop's equations overflow: the kernel says so (closed_loop_frf
    then scans the result and names the path and frequency, as on the numba route);
    a finite response is reported finite, so closed_loop_frf does not scan it again."""
    from mesg.errors import NonFiniteResultError

    loop = mesg.Loop.build(mesg.load_params(), mesg.LoopOptions("full"))
    s = 2j * np.pi * np.array([1.0, 1e150])
    out = np.empty((2, 6, 4), complex)
    assert frf_vector.kernel()(*_arguments(loop, s), out) == frf_vector.NOT_FINITE
    assert np.all(np.isfinite(out[0])) and not np.all(np.isfinite(out[1]))
    with pytest.raises(NonFiniteResultError, match=r"rate_x -> pos_x, at 1e\+150 Hz"):
        frf.closed_loop_frf(loop, [1.0, 1e150])
    assert frf_vector.kernel()(*_arguments(loop, s[:1]), out[:1]) == frf_vector.FINITE
