"""Lane blocks: a batch's members run eight at a time through one straight-line kernel.

A population — Monte Carlo samples, the rates of a turntable test, a parameter grid —
is many runs of loops of one structure: the plant's numbers vary, where the non-zeros
sit barely does. :func:`kernel_for` writes the straight-line run of
:mod:`mesg.digital.straight` once more with every quantity a GCC vector of ``LANES``
members (``u[n]`` holds the n-th work value of eight members, each coefficient's eight
values lie side by side), so that every statement is one vector multiply and one add
instead of eight of each.

Each lane does exactly the single kernel's arithmetic in its order (each row summed
from 0.0 over its non-zeros in ascending column order, every product and sum rounded
on its own with ``-ffp-contract=off``; the ADC range check, the quantisers' ``rint``,
the DAC clamp), and vector instructions round each element as the scalar ones do, so
a member's outputs, saturation flags, lost sample and final state are **bitwise**
those of its single run (``tests/digital/test_lanes.py``).

Members need not share their pattern exactly. Round-off leaves entries of about 1e-16
that are exactly zero in some members of a population and not in others, so
:func:`plan` runs a batch under the union of its members' patterns (a
:class:`Layout`) when they differ in few entries; an entry only some lanes have is
added through a bit mask — ``a + v x`` where the lane has it, ``a``'s very bits where
it has not — so that a lane still sums exactly its own non-zeros. Otherwise each
pattern shared by :data:`MIN_MEMBERS` members or more gets its own blocks.

A lane whose rotor is lost keeps the single run's rule — NaN outputs and no saturation
from that sample on, a NaN final state — and from then on computes zeros, so that no
garbage grows in it; when every lane is lost the block stops. A short last block is
padded with lanes that repeat its last member and write to scratch.

The kernel is built for the machine it runs on (``-march=native``: the vector width is
the point of it; the autovectoriser is off, the vectors are explicit) and cached like
the single kernels, its digest covering the compiler, its flags and the target
``-march=native`` resolves to. :func:`mesg.digital.engine.run` plans a batch once per
packed system and runs the blocks, and any single runs, on a pool of threads when the
work is large.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import subprocess
import threading
from dataclasses import dataclass

import numpy as np

from mesg.digital.straight import GROUP, build, grouped, interleaved
from mesg.native import compiler

#: Members per block: eight doubles are one AVX-512 register, two AVX2 ones.
LANES = 8
#: Bumped when the generated source changes (the hash covers it anyway).
GENERATOR_VERSION = 1
FLAGS = ("-std=c99", "-O3", "-march=native", "-fno-tree-vectorize",
         "-fno-tree-slp-vectorize", "-ffp-contract=off", "-fno-fast-math", "-fPIC", "-shared")
#: ``fastmath=True``, as for the single kernels: not bitwise.
FAST_FLAGS = ("-std=c99", "-O3", "-march=native", "-fno-tree-vectorize",
              "-fno-tree-slp-vectorize", "-ffp-contract=fast",
              "-fassociative-math", "-fno-signed-zeros", "-fno-trapping-math", "-fPIC",
              "-shared")
#: A batch whose members' patterns differ in at most this share of the union's entries
#: runs under the union, the differing entries masked (each costs a few instructions).
MAX_MASKED_SHARE = 0.1
#: Fewer members of one pattern than this run through the single kernels (measured in
#: benchmarks/bench_engine.py --lanes: a block of 8 lanes costs about as much as 3 to 4
#: single runs on AVX-512; a nearly empty block would cost more than its runs).
MIN_MEMBERS = 4
SYMBOL = "mesg_run_lanes"
_LOADED: dict[str, object] = {}
_BUILD_LOCK = threading.Lock()
_TARGET: dict[str, str] = {}


_VALUES = ("vq", "vs", "vy", "vx")


@dataclass(frozen=True, eq=False)  # array fields: compared by identity, keyed by .key
class Layout:
    """What one lane kernel computes: per matrix (Mq, Ms, My, Mx of
    :mod:`mesg.digital.engine`) and row, the columns any member of its group has a
    non-zero in (ascending, the order each single run sums them in), and which of those
    some members lack (added through a mask).

    Attributes
    ----------
    columns : tuple of 4 tuples of int arrays
    partial : tuple of 4 tuples of bool arrays, shaped as ``columns``
    n_x, n_w : int
    """

    columns: tuple[tuple[np.ndarray, ...], ...]
    partial: tuple[tuple[np.ndarray, ...], ...]
    n_x: int
    n_w: int

    @property
    def key(self) -> str:
        """A digest of the layout: the kernel's identity in the cache."""
        digest = hashlib.sha256(repr((GENERATOR_VERSION, LANES, self.n_x, self.n_w)).encode())
        for matrix in range(4):
            for cols, part in zip(self.columns[matrix], self.partial[matrix], strict=True):
                digest.update(b"|" + cols.astype(np.int64).tobytes() + part.tobytes())
        return digest.hexdigest()[:20]

    @property
    def masked(self) -> int:
        """How many entries only some members have."""
        return int(sum(p.sum() for group in self.partial for p in group))

    @property
    def entries(self) -> int:
        return int(sum(c.size for group in self.columns for c in group))


def _dense(packed, matrix: int, members: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Matrix ``matrix`` of each member as dense (members, rows, n_u) arrays: its values
    and where it has a non-zero (from the ELLPACK form)."""
    values, columns, counts = (packed.values[matrix], packed.columns[matrix],
                               packed.counts[matrix])
    shape = (len(members), values.shape[1], packed.n_x + packed.n_w + 4)
    used = np.arange(values.shape[2])[None, None, :] < counts[members][:, :, None]
    b, r, j = np.nonzero(used)
    dense, present = np.zeros(shape), np.zeros(shape, dtype=bool)
    dense[b, r, columns[members][b, r, j]] = values[members][b, r, j]
    present[b, r, columns[members][b, r, j]] = True
    return dense, present


def layout(packed, members) -> Layout:
    """The layout of the group ``members`` of ``packed`` (their union pattern)."""
    columns, partial = [], []
    for matrix in range(4):
        _, present = _dense(packed, matrix, np.asarray(members))
        union, common = present.any(axis=0), present.all(axis=0)
        columns.append(tuple(np.flatnonzero(row) for row in union))
        partial.append(tuple(~common[r, np.flatnonzero(union[r])]
                             for r in range(union.shape[0])))
    return Layout(tuple(columns), tuple(partial), packed.n_x, packed.n_w)


def plan(packed) -> list[tuple[Layout, list[int]]]:
    """The lane groups of a batch: all its members under one layout when their patterns
    differ in few entries (a population's round-off: an entry of 1e-16 exactly zero in
    some members), else one group per pattern shared by at least :data:`MIN_MEMBERS`
    members. Members in no group run singly."""
    members = list(range(packed.batch))
    if len(members) < MIN_MEMBERS:
        return []
    whole = layout(packed, members)
    if whole.masked <= MAX_MASKED_SHARE * whole.entries:
        return [(whole, members)]
    groups: dict[bytes, list[int]] = {}
    for b in members:
        key = b"".join(c[b].tobytes() for c in packed.columns) + \
            b"".join(n[b].tobytes() for n in packed.counts)
        groups.setdefault(key, []).append(b)
    return [(layout(packed, group), group) for group in groups.values()
            if len(group) >= MIN_MEMBERS]


def _rows(layout: Layout, matrix: int, targets: list[str], numbers: list[int]) -> list[str]:
    """Rows ``numbers`` of one matrix for every lane at once, their statements
    interleaved as in :func:`mesg.digital.straight.rows` (each row summed from zero in
    its own order); an entry some lanes lack goes through its mask."""
    values = _VALUES[matrix]
    start = [0]
    for cols in layout.columns[matrix]:
        start.append(start[-1] + cols.size)
    mask_base = sum(int(p.sum()) for group in layout.partial[:matrix] for p in group)
    mask_of = {}
    for r, part in enumerate(layout.partial[matrix]):
        for j in np.flatnonzero(part):
            mask_of[(r, int(j))] = mask_base + len(mask_of)

    def statement(r: int, j: int) -> str:
        v, x = f"{values}[{start[r] + j}]", f"u[{int(layout.columns[matrix][r][j])}]"
        if (r, j) in mask_of:
            return f"{{a}} = MASKED({{a}}, {v}, {x}, mk[{mask_of[(r, j)]}]);"
        return f"{{a}} += {v} * {x};"

    return interleaved(targets, "zero", [
        [statement(r, j) for j in range(layout.columns[matrix][r].size)] for r in numbers])


def source(layout: Layout) -> str:
    """The C source of ``layout`` for a block of :data:`LANES` members.

    Every work value and coefficient is a GCC vector of the block's lanes; the arithmetic
    on them is element by element, each element rounded as the scalar operation would
    be, so a lane is its member's single run. An entry only some lanes have is added
    through a bit mask (the sum kept, bit for bit, in the lanes without it)."""
    n_x, n_w = layout.n_x, layout.n_w
    n_u = n_x + n_w + 4
    iw, im, iv = n_x, n_x + n_w, n_x + n_w + 2
    n_y = len(layout.columns[2])
    L = LANES
    lines = ["/* Generated by mesg.digital.lanes: one loop structure's run, "
             f"{L} members at a time. */",
             "#include <math.h>", "#include <stdint.h>", "",
             f"typedef double vec __attribute__((vector_size({8 * L})));",
             "/* the coefficients need not be aligned */",
             f"typedef double uvec __attribute__((vector_size({8 * L}), aligned(8)));",
             f"typedef int64_t ivec __attribute__((vector_size({8 * L})));",
             f"typedef int64_t uivec __attribute__((vector_size({8 * L}), aligned(8)));",
             "/* a + v u where the lane has the entry, a (its very bits) where it has not */",
             "#define MASKED(a, v, x, m) ((vec)((((ivec)((a) + (v) * (x))) & (m)) | "
             "(((ivec)(a)) & ~(m))))", "",
             f"int64_t {SYMBOL}(const double *vq_, const double *vs_,",
             "                 const double *vy_, const double *vx_,",
             "                 const double *adc_step, const double *adc_limit,",
             "                 const double *dac_limit, const double *dac_step,",
             "                 double *const *x0, double *const *w, int64_t steps,",
             "                 double *const *y, unsigned char *const *saturated,",
             "                 double *const *xf, int64_t *lost, const int64_t *masks_)",
             "{",
             "    const uivec *mk = (const uivec *)masks_;",
             "    const uvec *vq = (const uvec *)vq_, *vs = (const uvec *)vs_;",
             "    const uvec *vy = (const uvec *)vy_, *vx = (const uvec *)vx_;",
             "    const vec zero = {0.0};",
             f"    vec u[{n_u}], nxt[{max(n_x, 1)}], cmd[2], out[{max(n_y, 1)}];",
             "    vec " + ", ".join(f"a{i}" for i in range(GROUP)) + ";",
             f"    int alive[{L}];",
             "    double q, c;", "    int64_t k, kk;", "    int j, l, r, flag, held;",
             "    (void)mk;",
             f"    for (j = 0; j < {n_u}; ++j) u[j] = zero;",
             f"    for (l = 0; l < {L}; ++l) {{",
             "        alive[l] = 1; lost[l] = -1;",
             f"        for (j = 0; j < {n_x}; ++j) u[j][l] = x0[l][j];",
             "    }",
             f"    held = {L};",
             "    for (k = 0; k < steps && held > 0; ++k) {",
             f"        for (l = 0; l < {L}; ++l) {{",
             f"            const double *wk = w[l] + k * {n_w};",
             f"            for (j = 0; j < {n_w}; ++j) u[{iw} + j][l] = wk[j];",
             "        }",
             f"        if (held < {L})",
             f"            for (l = 0; l < {L}; ++l)",
             f"                if (!alive[l]) for (j = 0; j < {n_w}; ++j) u[{iw} + j][l] = 0.0;"]
    lines += _rows(layout, 0, [f"u[{im}]", f"u[{im + 1}]"], [0, 1])
    lines += [f"        for (l = 0; l < {L}; ++l) {{",
              "            if (!alive[l]) continue;",
              f"            if (fabs(u[{im}][l]) > adc_limit[l] || "
              f"fabs(u[{im + 1}][l]) > adc_limit[l]) {{",
              "                /* the single run's rule from here; the lane computes zeros */",
              "                alive[l] = 0; lost[l] = k; --held;",
              f"                for (j = 0; j < {n_u}; ++j) u[j][l] = 0.0;",
              "                continue;",
              "            }",
              "            if (adc_step[l] > 0.0) {",
              "                for (j = 0; j < 2; ++j) {",
              f"                    q = rint(u[{im} + j][l] / adc_step[l]) * adc_step[l];",
              "                    q = (-adc_limit[l] > q) ? -adc_limit[l] : q;",
              f"                    u[{im} + j][l] = (adc_limit[l] < q) ? adc_limit[l] : q;",
              "                }",
              "            }",
              "        }"]
    lines += _rows(layout, 1, ["cmd[0]", "cmd[1]"], [0, 1])
    lines += [f"        for (l = 0; l < {L}; ++l) {{",
              "            flag = 0;",
              "            for (j = 0; j < 2; ++j) {",
              "                c = cmd[j][l];",
              f"                if (c > dac_limit[l]) {{ u[{iv} + j][l] = dac_limit[l]; "
              "flag = 1; }",
              f"                else if (c < -dac_limit[l]) {{ u[{iv} + j][l] = -dac_limit[l]; "
              "flag = 1; }",
              f"                else u[{iv} + j][l] = c;",
              "            }",
              "            if (dac_step[l] > 0.0) {",
              "                for (j = 0; j < 2; ++j) {",
              f"                    q = rint(u[{iv} + j][l] / dac_step[l]) * dac_step[l];",
              "                    q = (-dac_limit[l] > q) ? -dac_limit[l] : q;",
              f"                    u[{iv} + j][l] = (dac_limit[l] < q) ? dac_limit[l] : q;",
              "                }",
              "            }",
              "            if (alive[l]) saturated[l][k] = (unsigned char)flag;",
              "        }"]
    for group in grouped(n_y):
        lines += _rows(layout, 2, [f"out[{r}]" for r in group], group)
    lines += [f"        for (l = 0; l < {L}; ++l) {{", "            double *yk = y[l] + k * "
              f"{n_y};", f"            for (r = 0; r < {n_y}; ++r) yk[r] = out[r][l];",
              "        }"]
    for group in grouped(len(layout.columns[3])):
        lines += _rows(layout, 3, [f"nxt[{r}]" for r in group], group)
    lines += [f"        for (j = 0; j < {n_x}; ++j) u[j] = nxt[j];",
              "    }",
              f"    for (l = 0; l < {L}; ++l) {{",
              "        if (alive[l]) {",
              f"            for (j = 0; j < {n_x}; ++j) xf[l][j] = u[j][l];",
              "            continue;",
              "        }",
              f"        for (j = 0; j < {n_x}; ++j) xf[l][j] = NAN;",
              "        for (kk = lost[l]; kk < steps; ++kk) {",
              "            saturated[l][kk] = 0;",
              f"            for (r = 0; r < {n_y}; ++r) y[l][kk * {n_y} + r] = NAN;",
              "        }",
              "    }",
              "    return 0;", "}", ""]
    return "\n".join(lines)


def _target(name: str) -> str:
    """What ``-march=native`` means on this machine (the library is built for it): the
    compiler's whole target description (every ``-m`` feature it enables), else — a
    compiler that does not print one — the processor's feature flags, so that a cache
    shared between machines never hands one a library for another's instructions."""
    if name not in _TARGET:
        text = ""
        try:
            done = subprocess.run([name, "-march=native", "-Q", "--help=target"],
                                  capture_output=True, text=True, timeout=30, check=False)
            text = done.stdout if done.returncode == 0 else ""
        except (OSError, subprocess.SubprocessError):
            pass
        if "-march=" not in text:
            try:
                with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as info:
                    text = next((line for line in info if line.startswith(("flags",
                                                                            "Features"))),
                                "") or "unknown"
            except OSError:
                text = f"unknown {os.uname().machine} host {os.uname().nodename}"
        _TARGET[name] = hashlib.sha256(text.encode()).hexdigest()
    return _TARGET[name]


def kernel_for(layout: Layout, fastmath: bool = False):
    """The lane-block run of ``layout``, built on first use and loaded from the cache
    afterwards; None where the single kernels of :mod:`mesg.digital.straight` are not
    available either (no compiler, ``MESG_ENGINE=ellpack``), with
    ``MESG_ENGINE=single``, or when the build fails.

    Returns
    -------
    callable or None
        ``kernel(arrays, limits, steps, x0, w, y, saturated, xf, lost)`` on one block:
        ``arrays`` from :func:`block_arrays`, ``limits`` the four per-lane converter
        arrays, the rest lists of :data:`LANES` per-member arrays (as the single
        kernel's) and ``lost`` an int64 array of :data:`LANES`.
    """
    if os.environ.get("MESG_ENGINE", "").lower() in ("ellpack", "single"):
        return None
    flags = FAST_FLAGS if fastmath else FLAGS
    key = f"{layout.key}{'-fast' if fastmath else ''}"
    if key in _LOADED:
        return _LOADED[key]
    with _BUILD_LOCK:
        if key not in _LOADED:
            name = compiler()
            identity = _target(name) if name is not None else ""
            _LOADED[key] = build(source(layout), flags, SYMBOL, _wrap, identity,
                                 "the single-run kernels")
    return _LOADED[key]


def block_arrays(packed, layout: Layout, members: np.ndarray
                 ) -> tuple[tuple[np.ndarray, ...], np.ndarray]:
    """The coefficients of ``members`` (:data:`LANES` of them) in ``layout``'s entries,
    each entry's lanes next to each other (zero where a member lacks it), and the masks
    of the entries only some members have (all bits set where the member has it)."""
    arrays, masks = [], []
    for matrix in range(4):
        dense, has = _dense(packed, matrix, np.asarray(members))
        row_of = np.concatenate([np.full(c.size, i) for i, c in
                                 enumerate(layout.columns[matrix])]).astype(np.int64)
        col_of = np.concatenate(layout.columns[matrix]).astype(np.int64)
        entries = dense[:, row_of, col_of]                     # (LANES, entries)
        arrays.append(np.ascontiguousarray(entries.T).ravel())
        part = np.concatenate(layout.partial[matrix])
        masks.append(has[:, row_of[part], col_of[part]].T)    # (masked, LANES)
    mask = np.concatenate(masks, axis=0) if masks else np.zeros((0, LANES), bool)
    return tuple(arrays), np.ascontiguousarray(np.where(mask, -1, 0).astype(np.int64)).ravel()


def _wrap(function):
    """The Python side of one loaded ``mesg_run_lanes``."""
    double_p = ctypes.POINTER(ctypes.c_double)
    pointers = ctypes.c_void_p * LANES
    function.restype = ctypes.c_int64
    int64_p = ctypes.POINTER(ctypes.c_int64)
    function.argtypes = [double_p] * 8 + [pointers, pointers, ctypes.c_int64, pointers,
                                          pointers, pointers, int64_p, int64_p]

    def kernel(arrays, limits, steps, x0, w, y, saturated, xf, lost):
        values, masks = arrays
        for group, kind in ((x0, np.float64), (w, np.float64), (y, np.float64),
                            (saturated, np.bool_), (xf, np.float64)):
            if len(group) != LANES or not all(a.flags.c_contiguous and a.dtype == kind
                                              for a in group):
                raise ValueError("lane kernel: member arrays must be C-contiguous "
                                 f"{np.dtype(kind).name}, {LANES} of them")
        if lost.shape != (LANES,) or lost.dtype != np.int64:
            raise ValueError("lane kernel: lost must be int64 of shape (LANES,)")

        def p(a):
            return a.ctypes.data_as(double_p)

        def table(group):
            return pointers(*[a.ctypes.data for a in group])

        function(*(p(v) for v in values), *(p(a) for a in limits), table(x0), table(w),
                 int(steps), table(y), table(saturated), table(xf),
                 lost.ctypes.data_as(int64_p),
                 masks.ctypes.data_as(int64_p) if masks.size else
                 ctypes.cast(None, int64_p))

    return kernel
