"""The straight-line kernel (``mesg.digital.straight``) against the ELLPACK kernel it
replaces for single runs: bitwise identical outputs, saturation flags, lost sample and
final state, on every configuration and formulation, with the ADC and DAC quantisers
and pick-off noise, through DAC saturation and a lost rotor, and with an optional block; one library
per loop structure; the ELLPACK kernel when switched off."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from support.table1 import table1_loop

from mesg import native
from mesg.digital import straight
from mesg.digital.engine import _run_serial, pack
from mesg.digital.engine import run as engine_run
from mesg.digital.inputs import Sine
from mesg.digital.model import DigitalOptions, digital_loop
from mesg.digital.simulate import input_array
from mesg.loop import Loop, LoopOptions
from mesg.params import params_from_mapping
from mesg.thread_pools import ThreadPools

STEPS = 6000


def _ellpack(packed, w, x0):
    """The ELLPACK kernel's single run, called directly."""
    y = np.empty((1, w.shape[0], packed.n_y))
    saturated = np.empty((1, w.shape[0]), dtype=np.bool_)
    lost = np.empty(1, dtype=np.int64)
    xf = np.empty((1, packed.n_x))
    vq, vs, vy, vx = packed.values
    cq, cs, cy, cx = packed.columns
    nq, ns, ny, nx = packed.counts
    _run_serial(vq, cq, nq, vs, cs, ns, vy, cy, ny, vx, cx, nx, packed.n_x, packed.n_w,
                packed.adc_step, packed.adc_limit, packed.dac_limit, packed.dac_step, x0[None],
                w[None], y, saturated, lost, xf)
    return y, saturated, lost, xf


def _compare(system, stimuli, tilt=(0.0, 0.0), rng=None):
    packed = pack([system])
    w = input_array(stimuli, STEPS, system.period_s, system.noise_sigma, rng, system=system)
    x0 = np.zeros(packed.n_x)
    x0[system.states.index("rotor.theta_x")] = tilt[0]
    assert straight.kernel_for(packed) is not None  # the machine has a C compiler
    final = np.empty((1, packed.n_x))
    y, saturated, lost = engine_run(packed, w[None], x0[None], final)
    y_ref, sat_ref, lost_ref, xf_ref = _ellpack(packed, w, x0)
    assert np.array_equal(y, y_ref, equal_nan=True)
    assert np.array_equal(saturated, sat_ref) and np.array_equal(lost, lost_ref)
    assert np.array_equal(final, xf_ref, equal_nan=True)
    return saturated, lost


@pytest.mark.parametrize("formulation", ["rigid-body", "paper"])
@pytest.mark.parametrize("configuration", ["plain", "stiffness", "inner", "full"])
def test_bitwise_on_every_configuration(configuration, formulation):
    loop = table1_loop(configuration, formulation)
    _compare(digital_loop(loop), {"rate_x": Sine(0.01, 37.0), "excite_y": Sine(0.002, 413.0)})


@pytest.mark.parametrize("doubles", [2, 4, 8])
@pytest.mark.parametrize("configuration", ["inner", "full"])
def test_bitwise_at_every_vector_width(configuration, doubles, tmp_path, monkeypatch):
    """A block of WIDTH rows written as vectors of 2, 4 or 8 doubles (SSE2 or NEON, AVX,
    AVX-512; the compiler lowers a width its target lacks): the same bits."""
    monkeypatch.setenv("MESG_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(straight, "_LOADED", {})
    monkeypatch.setattr(straight, "native_doubles", lambda name: doubles)
    system = digital_loop(table1_loop(configuration, inner="damped"))
    _compare(system, {"rate_x": Sine(0.01, 37.0), "excite_y": Sine(0.002, 413.0)},
             rng=np.random.default_rng(2))
    source = straight.source(*_pattern_of(pack([system])), doubles=doubles)
    assert f"vector_size({8 * doubles})" in source
    assert doubles == 8 or "vector_size(64)" not in source


def _pattern_of(packed):
    return (tuple(c[0] for c in packed.columns), tuple(n[0] for n in packed.counts),
            tuple(v.shape[2] for v in packed.values), packed.n_x, packed.n_w)


@pytest.mark.parametrize("method", ["zoh", "matched"])
def test_bitwise_with_quantiser_noise_and_other_methods(method):
    loop = table1_loop("full", inner="damped")
    options = DigitalOptions(method=method if method == "matched" else "tustin",
                             adc_bits=14, noise_v_per_rthz=2e-6)
    _compare(digital_loop(loop, options), {"excite_x": Sine(0.005, 100.0)},
             rng=np.random.default_rng(3))


def test_bitwise_through_saturation_and_a_lost_rotor():
    system = digital_loop(table1_loop("full", inner="damped"))
    saturated, lost = _compare(system, {"excite_x": Sine(0.05, 2000.0)})
    assert saturated.sum() > 1000 and lost[0] == -1
    saturated, lost = _compare(system, {"rate_x": Sine(4.0, 5.0)}, tilt=(1e-4, 0.0))
    assert 0 < lost[0] < STEPS  # the rotor at its stops: NaN from there, in both


@pytest.mark.filterwarnings("ignore::mesg.errors.MesgWarning")  # the filter's phase cost
def test_bitwise_with_an_optional_block():
    plant = params_from_mapping({"electronics": {"antialias_hz": 8000.0}})
    loop = Loop.build(plant, LoopOptions("full"))
    _compare(digital_loop(loop), {"rate_y": Sine(0.02, 11.0)})


def test_one_library_per_structure(tmp_path, monkeypatch):
    """Loops of one structure with other numbers share the kernel (the values stay in
    the packed arrays); another structure gets its own; the library is built once into
    the cache folder. The other numbers are the loop's non-zeros scaled: another
    parameter set (Ks = 600) may also move round-off entries of about 1e-20 to or
    from exact zero, by how the machine's BLAS rounds, and so be another structure."""
    monkeypatch.setenv("MESG_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(straight, "_LOADED", {})
    system = digital_loop(table1_loop("full", inner="damped"))
    first = pack([system])
    other = pack([dataclasses.replace(system, **{
        name: getattr(system, name) * 1.25 for name in ("A", "E", "Bq", "Bs", "Cs", "Fs",
                                                          "Cy")})])
    assert not np.array_equal(other.values[3], first.values[3])
    kernel = straight.kernel_for(first)
    assert straight.kernel_for(other) is kernel
    assert straight.kernel_for(pack([digital_loop(table1_loop("inner"))])) is not kernel
    assert len(list((tmp_path / "kernels").glob("mesg_run_*.so"))) == 2


def test_bitwise_with_the_dac_quantiser():
    loop = table1_loop("full")
    options = DigitalOptions(dac_bits=12, adc_bits=16, noise_v_per_rthz=2e-6)
    system = digital_loop(loop, options)
    assert system.dac_step == pytest.approx(2 * 1.25 / 4096)
    _compare(system, {"rate_x": Sine(0.01, 37.0)}, rng=np.random.default_rng(5))
    y, _, _ = engine_run(pack([system]), input_array(
        {"rate_x": Sine(0.01, 37.0)}, STEPS, system.period_s, system.noise_sigma,
        np.random.default_rng(5), system=system)[None])
    dac = y[0, :, system.outputs.index("dac_x")]
    # every DAC value written is a whole number of steps
    np.testing.assert_array_equal(dac, np.round(dac / system.dac_step) * system.dac_step)
    assert np.unique(dac).size > 10


def test_switched_off_keeps_the_ellpack_kernel(monkeypatch):
    monkeypatch.setenv("MESG_ENGINE", "ellpack")
    assert straight.kernel_for(pack([digital_loop(table1_loop("full"))])) is None


@pytest.mark.filterwarnings("ignore::mesg.errors.MesgWarning")  # margins of the Je spread
def test_batch_bitwise_against_the_parallel_ellpack_kernel():
    """A batch of three parameter sets, long enough to run on the thread pool, equals the
    parallel ELLPACK kernel bitwise, member by member."""
    from mesg.digital.engine import _run_parallel

    loops = [Loop.build(params_from_mapping({"rotor": {"Je": je}}), LoopOptions("full"))
             for je in (7.0e-13, 7.17e-13, 7.3e-13)]
    systems = [digital_loop(loop) for loop in loops]
    packed = pack(systems)
    steps = 9000
    w = np.stack([input_array({"rate_x": Sine(0.01 * (b + 1), 23.0)}, steps, s.period_s,
                              system=s) for b, s in enumerate(systems)])
    y, saturated, lost = engine_run(packed, w)
    y_ref = np.empty_like(y)
    sat_ref = np.empty_like(saturated)
    lost_ref = np.empty_like(lost)
    xf = np.empty((3, packed.n_x))
    vq, vs, vy, vx = packed.values
    cq, cs, cy, cx = packed.columns
    nq, ns, ny, nx = packed.counts
    _run_parallel(vq, cq, nq, vs, cs, ns, vy, cy, ny, vx, cx, nx, packed.n_x, packed.n_w,
                  packed.adc_step, packed.adc_limit, packed.dac_limit, packed.dac_step,
                  np.zeros((3, packed.n_x)), w, y_ref, sat_ref, lost_ref, xf)
    assert np.array_equal(y, y_ref) and np.array_equal(saturated, sat_ref)
    assert np.array_equal(lost, lost_ref)


def test_fastmath_is_close_but_its_own_kernel():
    """fastmath=True builds the variant the compiler may reassociate: within 1e-11 of
    each output's scale of the bitwise run, and its own library."""
    system = digital_loop(table1_loop("full", inner="damped"))
    packed = pack([system])
    w = input_array({"rate_x": Sine(0.01, 37.0), "excite_y": Sine(0.002, 413.0)}, STEPS,
                    system.period_s, system=system)[None]
    exact = engine_run(packed, w)[0]
    fast = engine_run(packed, w, fastmath=True)[0]
    scale = np.max(np.abs(exact), axis=1)
    assert np.all(np.max(np.abs(fast - exact), axis=1) <= 1e-11 * scale)
    assert straight.kernel_for(packed, fastmath=True) is not straight.kernel_for(packed)


def test_a_nan_reading_stays_nan_through_the_quantiser():
    """A NaN in the state with the ADC quantiser on: the ELLPACK kernel's
    min(max(q, -L), L) keeps it NaN, and so must the C clamp (a ternary written the
    other way round turns it into -L, a believable full-scale reading)."""
    loop = table1_loop("full", inner="damped")
    system = digital_loop(loop, DigitalOptions(adc_bits=14))
    packed = pack([system])
    w = input_array({}, 200, system.period_s, system=system)
    x0 = np.zeros(packed.n_x)
    x0[system.states.index("rotor.theta_x")] = np.nan
    y, saturated, lost = engine_run(packed, w[None], x0[None])
    y_ref, sat_ref, lost_ref, _ = _ellpack(packed, w, x0)
    assert np.array_equal(y, y_ref, equal_nan=True) and np.array_equal(saturated, sat_ref)
    assert np.array_equal(lost, lost_ref)


def test_a_wrong_initial_state_is_refused():
    from mesg.errors import ConfigurationError

    packed = pack([digital_loop(table1_loop("full"))])
    w = np.zeros((1, 10, packed.n_w))
    with pytest.raises(ConfigurationError, match=r"x0 has shape \(1, 3\), expected"):
        engine_run(packed, w, np.zeros((1, 3)))


def test_a_batch_with_enough_work_runs_on_the_thread_pool(monkeypatch):
    """Under xdist numba has one thread; with two, a batch of 2^19 steps in all goes to
    the pool (made once, kept for the next batch), and equals its members run one by
    one."""
    import concurrent.futures

    import mesg.digital.engine as engine

    used = []
    real = concurrent.futures.ThreadPoolExecutor

    def spy(*args, **kwargs):
        used.append(kwargs.get("max_workers"))
        return real(*args, **kwargs)

    monkeypatch.setattr(engine.numba, "get_num_threads", lambda: 2)
    monkeypatch.setattr(concurrent.futures, "ThreadPoolExecutor", spy)
    monkeypatch.setattr(engine, "_POOLS", ThreadPools("mesg-engine"))
    systems = [digital_loop(table1_loop("full", inner="damped"))] * 2
    packed = pack(systems)
    steps = 1 << 18
    w = np.stack([input_array({"excite_x": Sine(0.001 * (b + 1), 50.0)}, steps,
                              s.period_s, system=s) for b, s in enumerate(systems)])
    y, _, _ = engine_run(packed, w)
    assert used == [2]
    assert np.array_equal(engine_run(packed, w)[0], y) and used == [2]  # the pool is kept
    single = pack(systems[:1])
    for b in range(2):
        assert np.array_equal(y[b], engine_run(single, w[b:b + 1])[0][0])


def test_a_broken_cached_library_is_rebuilt(tmp_path, monkeypatch):
    """A truncated library under the expected name (a crash mid-write, another machine's
    file) fails to load, is removed and built again, and the kernel works."""
    packed = pack([digital_loop(table1_loop("inner"))])
    monkeypatch.setenv("MESG_CACHE_DIR", str(tmp_path / "first"))
    monkeypatch.setattr(straight, "_LOADED", {})
    assert straight.kernel_for(packed) is not None
    built = next((tmp_path / "first" / "kernels").glob("mesg_run_*.so"))
    # the same name in another cache, truncated (not the file this process has mapped)
    (tmp_path / "second" / "kernels").mkdir(parents=True, mode=0o700)
    (tmp_path / "second").chmod(0o700)
    broken = tmp_path / "second" / "kernels" / built.name
    broken.write_bytes(built.read_bytes()[:100])
    monkeypatch.setenv("MESG_CACHE_DIR", str(tmp_path / "second"))
    monkeypatch.setattr(straight, "_LOADED", {})
    assert straight.kernel_for(packed) is not None
    assert broken.stat().st_size == built.stat().st_size  # rebuilt whole
    w = np.zeros((1, 50, packed.n_w))
    assert engine_run(packed, w)[2][0] == -1


def test_a_failing_compiler_warns_and_keeps_the_ellpack_kernel(tmp_path, monkeypatch):
    from mesg.errors import MesgWarning

    monkeypatch.setenv("MESG_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("CC", "false")
    monkeypatch.setattr(straight, "_LOADED", {})
    monkeypatch.setattr(native, "_IDENTITY", {})
    packed = pack([digital_loop(table1_loop("stiffness"))])
    with pytest.warns(MesgWarning, match="could not be built"):
        assert straight.kernel_for(packed) is None
    w = np.zeros((1, 30, packed.n_w))
    assert engine_run(packed, w)[2][0] == -1  # the ELLPACK kernel ran


def test_row_blocks_cover_every_row_once_and_share_columns():
    """Every state and output row sits in exactly one block of at most WIDTH rows; a
    block's rows take their coefficients from their own ELLPACK entries, in column
    order; the plan never costs more vector statements than rows taken WIDTH at a time
    in order (Table 1's full loop: 40 against 42 where the state rows have 210
    non-zeros, 41 against 41 where the machine's round-off leaves 181), and rows of two
    patterns in turn go to one block per pattern."""
    packed = pack([digital_loop(table1_loop("full"))])
    for matrix in (2, 3):
        columns, counts = packed.columns[matrix][0], packed.counts[matrix][0]
        pattern = straight.patterns(columns, counts)
        plan = straight.BlockPlan.of(pattern)
        rows = sorted(r for block in plan.rows for r in block)
        assert rows == list(range(len(pattern)))
        assert all(len(block) <= straight.WIDTH for block in plan.rows)
        width = packed.values[matrix].shape[2]
        gather = plan.gather(pattern, width).reshape(-1, straight.WIDTH)
        at = 0
        for block, union, lanes in zip(plan.rows, plan.columns, plan.lanes, strict=True):
            for c, have in zip(union, lanes, strict=True):
                for lane in range(straight.WIDTH):
                    index = gather[at, lane]
                    if lane in have:
                        r, j = divmod(int(index), width)
                        assert r == block[lane] and pattern[r][j] == c
                    else:
                        assert index == -1
                at += 1
    def in_order(pattern):
        return sum(len(set().union(*pattern[first:first + straight.WIDTH]))
                   for first in range(0, len(pattern), straight.WIDTH))

    def cost(plan):
        return sum(len(union) for union in plan.columns)

    pattern = straight.patterns(packed.columns[3][0], packed.counts[3][0])
    plan = straight.BlockPlan.of(pattern)
    assert len(plan.rows) == 3 and cost(plan) <= in_order(pattern)
    alternating = [tuple(range(10)) if r % 2 == 0 else tuple(range(10, 20))
                   for r in range(2 * straight.WIDTH)]
    plan = straight.BlockPlan.of(alternating)
    assert sorted(sorted(block) for block in plan.rows) == [
        list(range(0, 2 * straight.WIDTH, 2)), list(range(1, 2 * straight.WIDTH, 2))]
    assert cost(plan) == 20 and in_order(alternating) == 40


@pytest.mark.filterwarnings("ignore:This process.*is multi-threaded:DeprecationWarning")
def test_a_forked_child_makes_its_own_thread_pool():
    """A child forked after the parent ran a pooled batch has none of its threads: the
    kept pools are dropped in the child, which makes its own."""
    import multiprocessing

    import mesg.digital.engine as engine

    engine._POOLS.get(2).submit(int).result()
    assert 2 in engine._POOLS
    context = multiprocessing.get_context("fork")
    queue = context.SimpleQueue()
    child = context.Process(target=_report_pools, args=(queue,))
    child.start()
    child.join(30)
    assert child.exitcode == 0 and queue.get() == ([], 7)


def _report_pools(queue):
    import mesg.digital.engine as engine

    before = [n for n in (1, 2) if n in engine._POOLS]
    queue.put((before, engine._POOLS.get(2).submit(int, "7").result()))
