"""The compiled time-domain engine: one kernel for any Lur'e loop of mesg.

:class:`~mesg.digital.model.LureSystem` is packed into four sparse matrices acting on
the work vector u = [x; w; m; v] (state, inputs, ADC reading, DAC output)::

    m = Q(Mq u)        Mq = [Cq Dq 0 0]
    c = Ms u           Ms = [Cs Ds Fs 0]        v = Qd(sat(c))      Qd: the optional DAC quantiser
    y = My u           My = [Cy Dy Fy Gy]
    x[k+1] = Mx u      Mx = [A E Bq Bs]

stored in ELLPACK form (a fixed width of non-zeros per row, padded, with each row's
count so the padding is never multiplied), so that a batch of systems with different
numbers shares one array layout and the kernel runs them in parallel with ``prange``.
The loop matrices are sparse — the plant, each axis's controller and each decoupler
are separate blocks — so a step costs a few hundred multiply-adds, not the n^2 of a
dense update.

Every configuration and both formulations go through this one kernel; nothing is
written by hand per configuration. Results of a batch equal one-at-a-time runs exactly (the
same arithmetic in the same order). Every run takes generated C when a C compiler is
there: a single run the straight-line kernel of :mod:`mesg.digital.straight` (the same
arithmetic unrolled for the loop's pattern, its rows in vector blocks: about 7x the
ELLPACK kernel), a batch of at least four members lane blocks of
:mod:`mesg.digital.lanes` (eight members at a time on vector instructions), the blocks
and the single runs on a pool of threads when the work is large; all bitwise
identical. The ELLPACK kernels
remain the route without a compiler (or with ``MESG_ENGINE=ellpack``;
``MESG_ENGINE=single`` keeps batches off the lane blocks).
"""

from __future__ import annotations

import os
import weakref
from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np
from numba import njit, prange

from mesg.digital.model import LureSystem
from mesg.errors import ConfigurationError
from mesg.thread_pools import ThreadPools


@dataclass(frozen=True, eq=False)  # compared and hashed by identity (the jobs' cache)
class PackedSystem:
    """ELLPACK matrices of one or more Lur'e systems (leading axis = batch); read-only
    (:func:`run` keeps the lane blocks it plans for it)."""

    values: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]   # Mq, Ms, My, Mx
    columns: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
    counts: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]   # non-zeros per row
    n_x: int
    n_w: int
    n_y: int
    adc_step: np.ndarray
    adc_limit: np.ndarray
    dac_limit: np.ndarray
    dac_step: np.ndarray

    @property
    def batch(self) -> int:
        return self.values[0].shape[0]


def _work_matrices(sys: LureSystem) -> list[np.ndarray]:
    n_x, n_w = sys.A.shape[0], sys.E.shape[1]
    z_q = np.zeros((2, 2))
    Mq = np.hstack([sys.Cq, sys.Dq, z_q, z_q])
    Ms = np.hstack([sys.Cs, sys.Ds, sys.Fs, z_q])
    My = np.hstack([sys.Cy, sys.Dy, sys.Fy, sys.Gy])
    Mx = np.hstack([sys.A, sys.E, sys.Bq, sys.Bs])
    assert Mq.shape[1] == n_x + n_w + 4
    return [Mq, Ms, My, Mx]


def pack(systems: Sequence[LureSystem]) -> PackedSystem:
    """Pack systems of identical dimensions for :func:`run`."""
    mats = [_work_matrices(s) for s in systems]
    shapes = {tuple(m.shape for m in group) for group in mats}
    if len(shapes) != 1:
        raise ConfigurationError("a batch needs systems of identical dimensions (same "
                                 "configuration and formulation)")
    values, columns, counts = [], [], []
    for which in range(4):
        width = max(int(np.max(np.count_nonzero(group[which], axis=1), initial=0))
                    for group in mats)
        width = max(width, 1)
        rows = mats[0][which].shape[0]
        v = np.zeros((len(mats), rows, width))
        c = np.zeros((len(mats), rows, width), dtype=np.int64)
        n = np.zeros((len(mats), rows), dtype=np.int64)
        for b, group in enumerate(mats):
            for r in range(rows):
                nz = np.flatnonzero(group[which][r])
                v[b, r, :nz.size] = group[which][r, nz]
                c[b, r, :nz.size] = nz
                n[b, r] = nz.size
        values.append(v)
        columns.append(c)
        counts.append(n)
    limits = [np.array([getattr(s, name) for s in systems])
              for name in ("adc_step", "adc_limit", "dac_limit", "dac_step")]
    # read-only: the engine keeps what it derives from them per packed system (_JOBS)
    for array in values + columns + counts + limits:
        array.flags.writeable = False
    first = systems[0]
    return PackedSystem(tuple(values), tuple(columns), tuple(counts), first.A.shape[0],
                        first.E.shape[1], first.Cy.shape[0], *limits)


@njit(cache=True, inline="always")
def _matvec(values, columns, counts, u, out, offset):  # pragma: no cover - compiled
    for r in range(values.shape[0]):
        acc = 0.0
        for j in range(counts[r]):
            acc += values[r, j] * u[columns[r, j]]
        out[offset + r] = acc


@njit(cache=True, inline="always")
def _simulate_one(vq, cq, nq, vs, cs, ns, vy, cy, ny, vx, cx, nx, n_x, n_w, adc_step,
                  adc_limit, dac_limit, dac_step, x0, w, y, saturated,
                  xf):  # pragma: no cover - compiled
    """Returns the first sample at which the pick-off left its range (-1: never); from
    there on outputs are NaN and the run stops."""
    n_u = n_x + n_w + 4
    u = np.zeros(n_u)
    nxt = np.zeros(n_x)
    c = np.zeros(2)
    u[:n_x] = x0
    iw, im, iv = n_x, n_x + n_w, n_x + n_w + 2
    for k in range(w.shape[0]):
        for j in range(n_w):
            u[iw + j] = w[k, j]
        # ADC; a reading beyond its range means the rotor is lost (at the stops).
        _matvec(vq, cq, nq, u, u, im)
        if abs(u[im]) > adc_limit or abs(u[im + 1]) > adc_limit:
            for kk in range(k, w.shape[0]):
                saturated[kk] = False
                for r in range(y.shape[1]):
                    y[kk, r] = np.nan
            for j in range(n_x):
                xf[j] = np.nan
            return k
        if adc_step > 0.0:
            for j in range(2):
                q = np.round(u[im + j] / adc_step) * adc_step
                u[im + j] = min(max(q, -adc_limit), adc_limit)
        # DSP command and DAC
        _matvec(vs, cs, ns, u, c, 0)
        flag = False
        for j in range(2):
            if c[j] > dac_limit:
                u[iv + j] = dac_limit
                flag = True
            elif c[j] < -dac_limit:
                u[iv + j] = -dac_limit
                flag = True
            else:
                u[iv + j] = c[j]
        if dac_step > 0.0:
            for j in range(2):
                q = np.round(u[iv + j] / dac_step) * dac_step
                u[iv + j] = min(max(q, -dac_limit), dac_limit)
        saturated[k] = flag
        # Record, then advance.
        for r in range(vy.shape[0]):
            acc = 0.0
            for j in range(ny[r]):
                acc += vy[r, j] * u[cy[r, j]]
            y[k, r] = acc
        _matvec(vx, cx, nx, u, nxt, 0)
        for j in range(n_x):
            u[j] = nxt[j]
    for j in range(n_x):
        xf[j] = u[j]
    return -1


@njit(cache=True)
def _run_serial(vq, cq, nq, vs, cs, ns, vy, cy, ny, vx, cx, nx, n_x, n_w, adc_step,
                adc_limit, dac_limit, dac_step, x0, w, y, saturated, lost,
                xf):  # pragma: no cover - compiled
    for b in range(w.shape[0]):
        lost[b] = _simulate_one(vq[b], cq[b], nq[b], vs[b], cs[b], ns[b], vy[b], cy[b], ny[b],
                                vx[b], cx[b], nx[b], n_x,
                                n_w, adc_step[b], adc_limit[b], dac_limit[b], dac_step[b],
                                x0[b], w[b], y[b], saturated[b], xf[b])


@njit(cache=True, parallel=True)
def _run_parallel(vq, cq, nq, vs, cs, ns, vy, cy, ny, vx, cx, nx, n_x, n_w, adc_step,
                  adc_limit, dac_limit, dac_step, x0, w, y, saturated, lost,
                  xf):  # pragma: no cover - compiled
    for b in prange(w.shape[0]):
        lost[b] = _simulate_one(vq[b], cq[b], nq[b], vs[b], cs[b], ns[b], vy[b], cy[b], ny[b],
                                vx[b], cx[b], nx[b], n_x,
                                n_w, adc_step[b], adc_limit[b], dac_limit[b], dac_step[b],
                                x0[b], w[b], y[b], saturated[b], xf[b])


def _run_straight(packed: PackedSystem, x0, w, y, saturated, lost, xf,
                  fastmath: bool = False) -> bool:
    """Run every member through its pattern's straight-line kernel
    (:mod:`mesg.digital.straight`: the same arithmetic without the index loads), members
    that share a pattern in lane blocks (:mod:`mesg.digital.lanes`) where there are
    enough of them, on a pool of threads when the work is large; False, nothing run,
    when there is no such kernel."""
    from mesg.native import compiler

    if os.environ.get("MESG_ENGINE", "").lower() == "ellpack" or compiler() is None:
        return False
    vq, vs, vy, vx = packed.values
    jobs = _jobs(packed, fastmath)
    if jobs is None:
        return False

    def one(job) -> None:
        kernel, members, arrays = job
        if arrays is None:
            b = members[0]
            lost[b] = kernel(vq[b], vs[b], vy[b], vx[b], packed.adc_step[b],
                             packed.adc_limit[b], packed.dac_limit[b], packed.dac_step[b],
                             x0[b], w[b], y[b], saturated[b], xf[b])
        else:
            _run_block(kernel, arrays, packed, members, x0, w, y, saturated, lost, xf)

    # threads pay for themselves from about 2^19 steps of work in all (measured on 2
    # cores: 16 x 5000 steps gained nothing, 64 x 20000 ran 1.94x faster)
    work = packed.batch * w.shape[1]
    threads = min(len(jobs), numba.get_num_threads()) if work >= 1 << 19 else 1
    if threads <= 1:
        for job in jobs:
            one(job)
    else:
        from concurrent.futures import wait

        futures = [_POOLS.get(threads).submit(one, job) for job in jobs]
        try:
            for future in futures:
                future.result()
        finally:  # nothing left writing into the caller's arrays when run() returns
            for future in futures:
                future.cancel()
            wait(futures)
    return True


#: The batches' threads, kept from batch to batch (starting two for every batch delayed
#: the second one's first block by 1-5 ms of a 45 ms batch).
_POOLS = ThreadPools("mesg-engine")


#: Per packed system and (fastmath, MESG_ENGINE): its jobs, so that a system run again
#: (in chunks, or point after point) plans its lane blocks once.
_JOBS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _jobs(packed: PackedSystem, fastmath: bool):
    """The batch's work: lane blocks ``(kernel, members, ((values, masks), limits))`` and
    single runs ``(kernel, [member], None)``; None when a single kernel is missing (its
    build failed: the batch runs on the ELLPACK kernels)."""
    from mesg.digital import lanes
    from mesg.digital.straight import kernel_for

    key = (fastmath, os.environ.get("MESG_ENGINE", "").lower())
    known = _JOBS.setdefault(packed, {})
    if key in known:
        return known[key]
    jobs: list = []
    blocked: set[int] = set()
    planned = [] if key[1] == "single" else lanes.plan(packed)
    for layout, members in planned:
        block_kernel = lanes.kernel_for(layout, fastmath)
        if block_kernel is None:
            continue
        whole = len(members) - len(members) % lanes.LANES
        tail = members[whole:]
        # a short tail pays a whole block: below MIN_MEMBERS its members run singly
        chosen = members[:whole] + (tail if len(tail) >= lanes.MIN_MEMBERS else [])
        for first in range(0, len(chosen), lanes.LANES):
            block = chosen[first:first + lanes.LANES]
            # the missing lanes of a short block repeat its last member
            padded = np.array(block + [block[-1]] * (lanes.LANES - len(block)))
            limits = tuple(np.ascontiguousarray(a[padded]) for a in
                           (packed.adc_step, packed.adc_limit, packed.dac_limit,
                            packed.dac_step))
            jobs.append((block_kernel, block,
                         (lanes.block_arrays(packed, layout, padded), limits)))
        blocked.update(chosen)
    for b in range(packed.batch):
        if b not in blocked:  # single runs: the kernel of each one's own pattern
            kernel = kernel_for(packed, b, fastmath)
            if kernel is None:
                return None
            jobs.append((kernel, [b], None))
    known[key] = jobs
    return jobs


def _run_block(kernel, arrays, packed: PackedSystem, members: list[int], x0, w, y,
               saturated, lost, xf) -> None:
    """One lane block: ``members`` (at most LANES of them; the missing lanes repeat the
    last member's inputs and write to one scratch record)."""
    from mesg.digital.lanes import LANES

    values, limits = arrays
    padding = LANES - len(members)
    lanes = members + [members[-1]] * padding
    steps = w.shape[1]
    outputs = [y[b] for b in members] + [np.empty((steps, packed.n_y))] * padding
    flags = [saturated[b] for b in members] + [np.empty(steps, dtype=np.bool_)] * padding
    # the final states through copies: a caller's final_state need not be contiguous
    finals = [np.empty(packed.n_x) for _ in range(LANES)]
    block_lost = np.empty(LANES, dtype=np.int64)
    kernel(values, limits, steps, [np.ascontiguousarray(x0[b]) for b in lanes],
           [w[b] for b in lanes], outputs, flags, finals, block_lost)
    for lane, b in enumerate(members):
        lost[b] = block_lost[lane]
        xf[b] = finals[lane]


def run(packed: PackedSystem, w: np.ndarray, x0: np.ndarray | None = None,
        final_state: np.ndarray | None = None, *, fastmath: bool = False
        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Run a packed batch.

    Parameters
    ----------
    packed : PackedSystem
    w : ndarray, shape (batch, steps, n_w)
        Inputs per sample (see :data:`mesg.digital.model.W_NAMES`).
    x0 : ndarray, shape (batch, n_x), optional
        Initial states (zero by default).
    final_state : ndarray, shape (batch, n_x), optional
        Filled with the state after the last step (NaN for a lost rotor), to continue
        a run in segments (the swept-sine analyzer does).
    fastmath : bool
        Let the compiler reassociate the sums and fuse products into them (the generated
        C kernels, single and lane blocks): no longer bitwise identical to the ELLPACK kernels
        (about 3e-13 of an output's scale on Table 1), and no faster on x86-64 without
        FMA.

    Returns
    -------
    y : ndarray, shape (batch, steps, n_y)
        Recorded outputs per sample (:data:`mesg.digital.model.Y_NAMES`).
    saturated : ndarray of bool, shape (batch, steps)
        Whether the DAC clipped at that sample.
    lost : ndarray of int, shape (batch,)
        First sample at which the position reading left the ADC range (the rotor is
        at its stops; outputs are NaN from there), -1 if never.
    """
    w = np.ascontiguousarray(w, dtype=np.float64)
    if w.ndim != 3 or w.shape[0] != packed.batch or w.shape[2] != packed.n_w:
        raise ConfigurationError(f"inputs have shape {w.shape}, expected ({packed.batch}, "
                                 f"steps, {packed.n_w})")
    x0 = np.zeros((packed.batch, packed.n_x)) if x0 is None else \
        np.ascontiguousarray(x0, dtype=np.float64)
    if x0.shape != (packed.batch, packed.n_x):
        raise ConfigurationError(f"x0 has shape {x0.shape}, expected ({packed.batch}, "
                                 f"{packed.n_x})")
    y = np.empty((packed.batch, w.shape[1], packed.n_y))
    saturated = np.empty((packed.batch, w.shape[1]), dtype=np.bool_)
    lost = np.empty(packed.batch, dtype=np.int64)
    xf = np.empty((packed.batch, packed.n_x)) if final_state is None else final_state
    if xf.shape != (packed.batch, packed.n_x) or xf.dtype != np.float64:
        raise ConfigurationError(f"final_state must be a float64 array of shape "
                                 f"({packed.batch}, {packed.n_x}); got {xf.dtype} "
                                 f"{xf.shape}")
    vq, vs, vy, vx = packed.values
    if _run_straight(packed, x0, w, y, saturated, lost, xf, fastmath):
        return y, saturated, lost
    kernel = _run_parallel if packed.batch > 1 else _run_serial
    cq, cs, cy, cx = packed.columns
    nq, ns, ny, nx = packed.counts
    kernel(vq, cq, nq, vs, cs, ns, vy, cy, ny, vx, cx, nx, packed.n_x, packed.n_w,
           packed.adc_step, packed.adc_limit, packed.dac_limit, packed.dac_step, x0, w, y,
           saturated, lost, xf)
    return y, saturated, lost
