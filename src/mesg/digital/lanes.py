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

What a lane block streams per step is its coefficients, so an entry every member of
the group has with the very same value (the controller's, D's and O's, when only the
plant varies: 385 of Table 1's 433 under a Je and C spread) is one scalar broadcast to
the lanes, not a vector of eight; only the entries that differ are vectors
(:attr:`Layout.shared`, part of the kernel's key). The ADC range check and the DAC
clamp are vector comparisons, inputs no member ever sets are never gathered, and the
outputs reach each member's record through an 8 x 8 transpose.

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
import threading
from dataclasses import dataclass

import numpy as np

from mesg.digital.straight import GROUP, grouped, interleaved
from mesg.native import build, compiler, native_target

#: Members per block: eight doubles are one AVX-512 register, two AVX2 ones.
LANES = 8
#: Bumped when the generated source changes (the hash covers it anyway).
GENERATOR_VERSION = 3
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
    shared : tuple of 4 tuples of bool arrays, shaped as ``columns``, optional
        The entries every member has with the very same value: one scalar broadcast to
        the lanes instead of a vector of coefficients (a population varies few of them:
        a Je and C spread 48 of Table 1's 433). None: no entry is shared.
    """

    columns: tuple[tuple[np.ndarray, ...], ...]
    partial: tuple[tuple[np.ndarray, ...], ...]
    n_x: int
    n_w: int
    shared: tuple[tuple[np.ndarray, ...], ...] | None = None

    @property
    def key(self) -> str:
        """A digest of the layout: the kernel's identity in the cache."""
        digest = hashlib.sha256(repr((GENERATOR_VERSION, LANES, self.n_x, self.n_w)).encode())
        for matrix in range(4):
            for r, (cols, part) in enumerate(zip(self.columns[matrix], self.partial[matrix],
                                                 strict=True)):
                digest.update(b"|" + cols.astype(np.int64).tobytes() + part.tobytes()
                              + self.is_shared(matrix, r).tobytes())
        return digest.hexdigest()[:20]

    def is_shared(self, matrix: int, row: int) -> np.ndarray:
        """Which entries of one row every member has with the same value."""
        if self.shared is None:
            return np.zeros(self.columns[matrix][row].size, dtype=bool)
        return self.shared[matrix][row]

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
    columns, partial, shared = [], [], []
    for matrix in range(4):
        dense, present = _dense(packed, matrix, np.asarray(members))
        union, common = present.any(axis=0), present.all(axis=0)
        bits = dense.view(np.int64)
        same = common & np.all(bits == bits[:1], axis=0)
        columns.append(tuple(np.flatnonzero(row) for row in union))
        partial.append(tuple(~common[r, np.flatnonzero(union[r])]
                             for r in range(union.shape[0])))
        shared.append(tuple(same[r, np.flatnonzero(union[r])] for r in range(union.shape[0])))
    return Layout(tuple(columns), tuple(partial), packed.n_x, packed.n_w, tuple(shared))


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
    interleaved as in :func:`mesg.digital.straight.interleaved` (each row summed from zero in
    its own order); an entry some lanes lack goes through its mask."""
    values = _VALUES[matrix]
    # each entry's place among the row-ordered vector entries or the shared scalars
    place, counted = {}, [0, 0]
    for r in range(len(layout.columns[matrix])):
        for j, one in enumerate(layout.is_shared(matrix, r)):
            place[(r, j)] = (bool(one), counted[bool(one)])
            counted[bool(one)] += 1
    mask_base = sum(int(p.sum()) for group in layout.partial[:matrix] for p in group)
    mask_of = {}
    for r, part in enumerate(layout.partial[matrix]):
        for j in np.flatnonzero(part):
            mask_of[(r, int(j))] = mask_base + len(mask_of)

    def statement(r: int, j: int) -> str:
        one, at = place[(r, j)]
        v = f"s{values}[{at}]" if one else f"{values}[{at}]"
        x = f"u[{int(layout.columns[matrix][r][j])}]"
        if (r, j) in mask_of:
            return f"{{a}} = MASKED({{a}}, {v}, {x}, mk[{mask_of[(r, j)]}]);"
        return f"{{a}} += {v} * {x};"

    return interleaved(targets, "zero", [
        [statement(r, j) for j in range(layout.columns[matrix][r].size)] for r in numbers])


def _transpose(rows: list[str], targets: list[str]) -> list[str]:
    """An 8 x 8 transpose in three rounds of two-source shuffles: ``targets[l]`` gets
    element l of every vector in ``rows``, in order (one member's outputs)."""
    assert len(rows) == len(targets) == LANES == 8
    lines, current = [], list(rows)
    held = [[(r, lane) for lane in range(8)] for r in range(8)]  # what each vector holds
    for step, width in enumerate((1, 2, 4)):
        low = [((i // width) % 2) * 8 + (i // (2 * width)) * 2 * width + i % width
               for i in range(8)]
        named, now = [f"t{step}_{i}" for i in range(8)], [None] * 8
        for a in (a for a in range(8) if (a // width) % 2 == 0):
            b = a + width
            for target, pick in ((a, low), (b, [index + width for index in low])):
                lines.append(f"        {named[target]} = SHUFFLE({current[a]}, {current[b]}, "
                             + ", ".join(str(v) for v in pick) + ");")
                now[target] = [(held[a] + held[b])[v] for v in pick]
        current, held = named, now
    for i, contents in enumerate(held):
        lane = contents[0][1]
        assert contents == [(r, lane) for r in range(8)]
        lines.append(f"        {targets[lane]} = {current[i]};")
    return lines


def source(layout: Layout) -> str:
    """The C source of ``layout`` for a block of :data:`LANES` members.

    Every work value and coefficient is a GCC vector of the block's lanes; the arithmetic
    on them is element by element, each element rounded as the scalar operation would
    be, so a lane is its member's single run. An entry only some lanes have is added
    through a bit mask (the sum kept, bit for bit, in the lanes without it). The ADC
    range check and the DAC clamp are vector comparisons (a lane's values where the
    scalar run would take them), per lane only when a lane is lost or a quantiser is on;
    inputs no lane ever sets are never gathered; the outputs reach each member's record
    through an 8 x 8 transpose; the state is double-buffered."""
    n_x, n_w = layout.n_x, layout.n_w
    n_u = n_x + n_w + 4
    iw, im, iv = n_x, n_x + n_w, n_x + n_w + 2
    n_y = len(layout.columns[2])
    L = LANES
    gather = ", ".join(f"wl[{lane}][o]" for lane in range(L))
    lines = ["/* Generated by mesg.digital.lanes: one loop structure's run, "
             f"{L} members at a time. */",
             "#include <math.h>", "#include <stdint.h>", "#include <string.h>", "",
             f"typedef double vec __attribute__((vector_size({8 * L})));",
             "/* the coefficients and records need not be aligned */",
             f"typedef double uvec __attribute__((vector_size({8 * L}), aligned(8)));",
             f"typedef int64_t ivec __attribute__((vector_size({8 * L})));",
             f"typedef int64_t uivec __attribute__((vector_size({8 * L}), aligned(8)));",
             "/* a + v u where the lane has the entry, a (its very bits) where it has not */",
             "#define MASKED(a, v, x, m) ((vec)((((ivec)((a) + (v) * (x))) & (m)) | "
             "(((ivec)(a)) & ~(m))))",
             "#define ABS(x) ((vec)(((ivec)(x)) & (ivec){" +
             ", ".join(["0x7fffffffffffffffLL"] * L) + "}))",
             "#define PICK(m, a, b) ((vec)((((ivec)(a)) & (m)) | (((ivec)(b)) & ~(m))))",
             "/* elements i0..i7 of the 16 of a and b (GCC's and clang's spellings) */",
             "#if defined(__clang__)",
             "#define SHUFFLE(a, b, ...) __builtin_shufflevector(a, b, __VA_ARGS__)",
             "#else",
             "#define SHUFFLE(a, b, ...) __builtin_shuffle(a, b, (ivec){__VA_ARGS__})",
             "#endif", "",
             "static int any(ivec m)",
             "{",
             "    int64_t t = 0;",
             f"    for (int l = 0; l < {L}; ++l) t |= m[l];",
             "    return t != 0;",
             "}", "",
             f"int64_t {SYMBOL}(const double *vq_, const double *vs_,",
             "                 const double *vy_, const double *vx_,",
             "                 const double *svq, const double *svs,",
             "                 const double *svy, const double *svx,",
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
             f"    vec ua[{n_u}], ub[{n_u}], cmd[2], out[{max(n_y, 1)}];",
             "    vec *u = ua, *nxt = ub, *swap;",
             "    vec " + ", ".join(f"a{i}" for i in range(GROUP)) + ";",
             "    vec " + ", ".join(f"t{r}_{i}" for r in range(3) for i in range(L)) + ";",
             "    vec adc_lim, dac_lim, flags;",
             "    const vec one = {" + ", ".join(["1.0"] * L) + "};",
             "    ivec hi, lo;",
             f"    const double *wl[{L}];",
             f"    int alive[{L}], used[{max(n_w, 1)}];",
             "    int adc_quantise = 0, dac_quantise = 0;",
             "    double q, c;", "    int64_t k, kk, o;", "    int j, l, r, held;",
             "    uint64_t bits;",
             "    (void)mk; (void)hi; (void)lo; (void)o; (void)bits;",
             "    (void)vq; (void)vs; (void)vy; (void)vx; (void)svq; (void)svs; (void)svy; "
             "(void)svx;",
             f"    for (j = 0; j < {n_u}; ++j) ua[j] = ub[j] = zero;",
             f"    for (j = 0; j < {max(n_w, 1)}; ++j) used[j] = 0;",
             f"    for (l = 0; l < {L}; ++l) {{",
             "        alive[l] = 1; lost[l] = -1; wl[l] = w[l];",
             "        adc_lim[l] = adc_limit[l]; dac_lim[l] = dac_limit[l];",
             "        adc_quantise |= adc_step[l] > 0.0; dac_quantise |= dac_step[l] > 0.0;",
             f"        for (j = 0; j < {n_x}; ++j) u[j][l] = x0[l][j];",
             "        /* an input no lane ever sets (not even to -0.0) stays zero */",
             f"        for (o = 0; o < steps * {n_w}; ++o) {{",
             "            memcpy(&bits, w[l] + o, sizeof bits);",
             f"            if (bits) used[o % {max(n_w, 1)}] = 1;",
             "        }",
             "    }",
             f"    held = {L};",
             "    for (k = 0; k < steps && held > 0; ++k) {"]
    lines += [line for j in range(n_w) for line in (
        f"        if (used[{j}]) {{ o = k * {n_w} + {j}; u[{iw + j}] = (vec){{{gather}}}; }}",)]
    lines += [f"        if (held < {L})",
              f"            for (l = 0; l < {L}; ++l)",
              f"                if (!alive[l]) for (j = 0; j < {n_w}; ++j) u[{iw} + j][l] = 0.0;"]
    lines += _rows(layout, 0, [f"u[{im}]", f"u[{im + 1}]"], [0, 1])
    lines += [f"        if (adc_quantise || any((ABS(u[{im}]) > adc_lim) | "
              f"(ABS(u[{im + 1}]) > adc_lim)))",
              f"        for (l = 0; l < {L}; ++l) {{",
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
    lines += ["        /* the scalar run's clamp: over the limit, under minus it, else c */",
              "        flags = zero;",
              "        for (j = 0; j < 2; ++j) {",
              "            hi = cmd[j] > dac_lim; lo = cmd[j] < -dac_lim;",
              f"            u[{iv} + j] = PICK(hi, dac_lim, PICK(lo, -dac_lim, cmd[j]));",
              "            flags = PICK(hi | lo, one, flags);",
              "        }",
              "        if (dac_quantise)",
              f"        for (l = 0; l < {L}; ++l) {{",
              "            if (dac_step[l] > 0.0) {",
              "                for (j = 0; j < 2; ++j) {",
              f"                    q = rint(u[{iv} + j][l] / dac_step[l]) * dac_step[l];",
              "                    q = (-dac_limit[l] > q) ? -dac_limit[l] : q;",
              f"                    u[{iv} + j][l] = (dac_limit[l] < q) ? dac_limit[l] : q;",
              "                }",
              "            }",
              "        }",
              f"        for (l = 0; l < {L}; ++l) "
              "saturated[l][k] = (unsigned char)(flags[l] != 0.0);"]
    for group in grouped(n_y):
        lines += _rows(layout, 2, [f"out[{r}]" for r in group], group)
    if n_y == L:
        lines += _transpose([f"out[{r}]" for r in range(L)],
                            [f"*(uvec *)(y[{lane}] + k * {n_y})" for lane in range(L)])
    else:
        lines += [f"        for (l = 0; l < {L}; ++l) {{", "            double *yk = y[l] + "
                  f"k * {n_y};", f"            for (r = 0; r < {n_y}; ++r) yk[r] = out[r][l];",
                  "        }"]
    for group in grouped(len(layout.columns[3])):
        lines += _rows(layout, 3, [f"nxt[{r}]" for r in group], group)
    lines += ["        swap = u; u = nxt; nxt = swap;",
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
            identity = native_target(name) if name is not None else ""
            _LOADED[key] = build(source(layout), flags, SYMBOL, _wrap, identity,
                                 "this batch runs on the single-run kernels")
    return _LOADED[key]


def block_arrays(packed, layout: Layout, members: np.ndarray
                 ) -> tuple[tuple[np.ndarray, ...], np.ndarray]:
    """The coefficients of ``members`` (:data:`LANES` of them) in ``layout``'s entries:
    per matrix the entries that differ between members, each entry's lanes next to
    each other (zero where a member lacks it), then per matrix the shared entries' one
    value each; and the masks of the entries only some members have (all bits set where
    the member has it)."""
    arrays, scalars, masks = [], [], []
    for matrix in range(4):
        dense, has = _dense(packed, matrix, np.asarray(members))
        row_of = np.concatenate([np.full(c.size, i) for i, c in
                                 enumerate(layout.columns[matrix])]).astype(np.int64)
        col_of = np.concatenate(layout.columns[matrix]).astype(np.int64)
        one = np.concatenate([layout.is_shared(matrix, r)
                              for r in range(len(layout.columns[matrix]))]).astype(bool)
        entries = dense[:, row_of, col_of]                     # (LANES, entries)
        arrays.append(np.ascontiguousarray(entries[:, ~one].T).ravel())
        scalars.append(np.ascontiguousarray(entries[0, one]))
        part = np.concatenate(layout.partial[matrix])
        masks.append(has[:, row_of[part], col_of[part]].T)    # (masked, LANES)
    mask = np.concatenate(masks, axis=0) if masks else np.zeros((0, LANES), bool)
    return tuple(arrays + scalars), \
        np.ascontiguousarray(np.where(mask, -1, 0).astype(np.int64)).ravel()


def _wrap(function):
    """The Python side of one loaded ``mesg_run_lanes``."""
    double_p = ctypes.POINTER(ctypes.c_double)
    pointers = ctypes.c_void_p * LANES
    function.restype = ctypes.c_int64
    int64_p = ctypes.POINTER(ctypes.c_int64)
    function.argtypes = [double_p] * 12 + [pointers, pointers, ctypes.c_int64, pointers,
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
