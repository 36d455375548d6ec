"""Lane blocks: a batch's members run eight at a time through one straight-line kernel.

A population — Monte Carlo samples, the rates of a turntable test, a parameter grid —
is many runs of loops of one structure: the plant's numbers vary, where the non-zeros
sit barely does. :func:`kernel_for` writes the straight-line run of
:mod:`mesg.digital.straight` once more with every quantity held for ``LANES`` members in
GCC vectors (``u[n]`` holds the n-th work value of eight members, each coefficient's
eight values lie side by side), so that every statement is a vector multiply and add
per register of lanes instead of one of each per member.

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
clamp are vector comparisons, and a sample's inputs and outputs move between the
members' records and the lanes through square transposes (lane by lane where the
vector width does not divide their count).

A lane whose rotor is lost keeps the single run's rule — NaN outputs and no saturation
from that sample on, a NaN final state — and from then on computes zeros, so that no
garbage grows in it; when every lane is lost the block stops. A short last block is
padded with lanes that repeat its last member and write to scratch.

The kernel is built for the machine it runs on (``-march=native``: the vector width is
the point of it; the autovectoriser is off, the vectors are explicit), each quantity's
eight lanes written as vectors of the target's width (:func:`mesg.native.native_doubles`:
two of four doubles with AVX2, where GCC lowers a vector of eight through the stack and
the block ran at half the speed), and cached like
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

from mesg.digital.straight import GROUP, interleaved
from mesg.native import (
    VECTOR_DOUBLES,
    build,
    check_doubles,
    compiler,
    native_doubles,
    native_target,
)

#: Members per block: eight doubles are one AVX-512 register, two AVX2 ones, four SSE2
#: or NEON ones.
LANES = 8
#: Bumped when the generated source changes (the hash covers it anyway).
GENERATOR_VERSION = 4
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


def _rows(layout: Layout, matrix: int, targets: list[str], numbers: list[int],
          doubles: int) -> list[str]:
    """Rows ``numbers`` of one matrix for every lane at once, each row's lanes in
    ``LANES // doubles`` pieces (``targets[i]`` the array of row i's pieces), their
    statements interleaved as in :func:`mesg.digital.straight.interleaved` (each row
    summed from zero in its own order); an entry some lanes lack goes through its
    mask."""
    values, parts = _VALUES[matrix], LANES // doubles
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

    def statement(r: int, j: int, p: int) -> str:
        one, at = place[(r, j)]
        v = f"s{values}[{at}]" if one else f"{values}[{at * parts + p}]"
        x = f"u[{int(layout.columns[matrix][r][j])}][{p}]"
        if (r, j) in mask_of:
            return f"{{a}} = MASKED({{a}}, {v}, {x}, mk[{mask_of[(r, j)] * parts + p}]);"
        return f"{{a}} += {v} * {x};"

    return interleaved([f"{target}[{p}]" for target in targets for p in range(parts)], "zero", [
        [statement(r, j, p) for j in range(layout.columns[matrix][r].size)]
        for r in numbers for p in range(parts)])


def _transpose(rows: list[str], targets: list[str]) -> list[str]:
    """A square transpose of ``len(rows)`` vectors (2, 4 or 8) in rounds of two-source
    shuffles: ``targets[l]`` gets element l of every vector in ``rows``, in order."""
    size = len(rows)
    assert len(targets) == size and size in VECTOR_DOUBLES
    lines, current = [], list(rows)
    held = [[(r, lane) for lane in range(size)] for r in range(size)]  # what each holds
    width, step = 1, 0
    while width < size:
        low = [((i // width) % 2) * size + (i // (2 * width)) * 2 * width + i % width
               for i in range(size)]
        named, now = [f"t{step}_{i}" for i in range(size)], [None] * size
        for a in (a for a in range(size) if (a // width) % 2 == 0):
            b = a + width
            for target, pick in ((a, low), (b, [index + width for index in low])):
                lines.append(f"        {named[target]} = SHUFFLE({current[a]}, {current[b]}, "
                             + ", ".join(str(v) for v in pick) + ");")
                now[target] = [(held[a] + held[b])[v] for v in pick]
        current, held = named, now
        width, step = 2 * width, step + 1
    for i, contents in enumerate(held):
        lane = contents[0][1]
        assert contents == [(r, lane) for r in range(size)]
        lines.append(f"        {targets[lane]} = {current[i]};")
    return lines


def source(layout: Layout, doubles: int = LANES) -> str:
    """The C source of ``layout`` for a block of :data:`LANES` members.

    Every work value and coefficient holds the block's lanes in ``LANES // doubles``
    GCC vectors of ``doubles`` (the target's width, :func:`mesg.native.native_doubles`:
    a vector wider than the target's registers GCC lowers through the stack); the
    arithmetic on them is element by element, each element rounded as the scalar
    operation would be, so a lane is its member's single run. An entry only some lanes
    have is added through a bit mask (the sum kept, bit for bit, in the lanes without
    it). The ADC range check and the DAC clamp are vector comparisons (a lane's values
    where the scalar run would take them), per lane only when a lane is lost or a
    quantiser is on; the inputs and the outputs reach the lanes through square
    transposes of ``doubles`` (one by one where ``doubles`` does not divide their
    count); the state is double-buffered. ``doubles`` defaults to AVX-512's eight;
    :func:`kernel_for` passes the target's."""
    check_doubles(doubles)
    n_x, n_w = layout.n_x, layout.n_w
    n_u = n_x + n_w + 4
    iw, im, iv = n_x, n_x + n_w, n_x + n_w + 2
    n_y = len(layout.columns[2])
    L, D, P = LANES, doubles, LANES // doubles
    # rows summed side by side: GROUP vector accumulators in all, whatever the pieces
    # (the ADC and DAC rows, two, take 2 P of them)
    rows_per_group = max(1, GROUP // P)
    assert 2 * P <= GROUP

    def groups(count: int) -> list[list[int]]:
        return [list(range(first, min(first + rows_per_group, count)))
                for first in range(0, count, rows_per_group)]

    lines = ["/* Generated by mesg.digital.lanes: one loop structure's run, "
             f"{L} members at a time, in {P} vector(s) of {D}. */",
             "#include <math.h>", "#include <stdint.h>", "#include <string.h>", "",
             f"typedef double vec __attribute__((vector_size({8 * D})));",
             "/* the coefficients and records need not be aligned */",
             f"typedef double uvec __attribute__((vector_size({8 * D}), aligned(8)));",
             f"typedef int64_t ivec __attribute__((vector_size({8 * D})));",
             f"typedef int64_t uivec __attribute__((vector_size({8 * D}), aligned(8)));",
             "/* a + v u where the lane has the entry, a (its very bits) where it has not */",
             "#define MASKED(a, v, x, m) ((vec)((((ivec)((a) + (v) * (x))) & (m)) | "
             "(((ivec)(a)) & ~(m))))",
             "#define ABS(x) ((vec)(((ivec)(x)) & (ivec){" +
             ", ".join(["0x7fffffffffffffffLL"] * D) + "}))",
             "#define PICK(m, a, b) ((vec)((((ivec)(a)) & (m)) | (((ivec)(b)) & ~(m))))",
             f"/* lane l of an array of {P} pieces */",
             f"#define LANE(v, l) ((v)[(l) / {D}][(l) % {D}])",
             f"/* elements i0..i{D - 1} of the {2 * D} of a and b (GCC's and clang's "
             "spellings) */",
             "#if defined(__clang__)",
             "#define SHUFFLE(a, b, ...) __builtin_shufflevector(a, b, __VA_ARGS__)",
             "#else",
             "#define SHUFFLE(a, b, ...) __builtin_shuffle(a, b, (ivec){__VA_ARGS__})",
             "#endif", "",
             "static int any(ivec m)",
             "{",
             "    int64_t t = 0;",
             f"    for (int l = 0; l < {D}; ++l) t |= m[l];",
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
             f"    vec ua[{n_u}][{P}], ub[{n_u}][{P}], cmd[2][{P}], out[{max(n_y, 1)}][{P}];",
             f"    vec (*u)[{P}] = ua, (*nxt)[{P}] = ub, (*swap)[{P}];",
             "    vec " + ", ".join(f"a{i}" for i in range(GROUP)) + ";",
             "    vec " + ", ".join(f"t{r}_{i}" for r in range(D.bit_length() - 1)
                                for i in range(D)) + ";",
             f"    vec adc_lim[{P}], dac_lim[{P}], flags[{P}], win[{L}][{max(n_w // D, 1)}];",
             "    const vec one = {" + ", ".join(["1.0"] * D) + "};",
             "    ivec hi, lo, over;",
             f"    const double *wl[{L}];",
             f"    int alive[{L}];",
             "    int adc_quantise = 0, dac_quantise = 0;",
             "    double q;", "    int64_t k, kk, o;", "    int j, l, p, r, held;",
             "    (void)mk; (void)o; (void)win;",
             "    (void)vq; (void)vs; (void)vy; (void)vx; (void)svq; (void)svs; (void)svy; "
             "(void)svx;",
             f"    for (j = 0; j < {n_u}; ++j) for (p = 0; p < {P}; ++p) "
             "ua[j][p] = ub[j][p] = zero;",
             f"    for (l = 0; l < {L}; ++l) {{",
             "        alive[l] = 1; lost[l] = -1; wl[l] = w[l];",
             "        LANE(adc_lim, l) = adc_limit[l]; LANE(dac_lim, l) = dac_limit[l];",
             "        adc_quantise |= adc_step[l] > 0.0; dac_quantise |= dac_step[l] > 0.0;",
             f"        for (j = 0; j < {n_x}; ++j) LANE(u[j], l) = x0[l][j];",
             "    }",
             f"    held = {L};",
             "    for (k = 0; k < steps && held > 0; ++k) {"]
    if n_w % D == 0 and n_w > 0:
        # each lane's inputs of a sample are contiguous: loaded in vectors, transposed
        for c in range(n_w // D):
            lines += [f"        win[{lane}][{c}] = *(const uvec *)(wl[{lane}] + k * {n_w} + "
                      f"{c * D});" for lane in range(L)]
            for p in range(P):
                lines += _transpose([f"win[{p * D + i}][{c}]" for i in range(D)],
                                    [f"u[{iw + c * D + i}][{p}]" for i in range(D)])
    else:
        for j in range(n_w):
            lines.append(f"        o = k * {n_w} + {j};")
            lines += [f"        u[{iw + j}][{p}] = (vec){{" +
                      ", ".join(f"wl[{p * D + i}][o]" for i in range(D)) + "};"
                      for p in range(P)]
    lines += [f"        if (held < {L})",
              f"            for (l = 0; l < {L}; ++l)",
              f"                if (!alive[l]) for (j = 0; j < {n_w}; ++j) "
              f"LANE(u[{iw} + j], l) = 0.0;"]
    lines += _rows(layout, 0, [f"u[{im}]", f"u[{im + 1}]"], [0, 1], D)
    lines += ["        over = (ivec){0};",
              f"        for (p = 0; p < {P}; ++p) over |= (ABS(u[{im}][p]) > adc_lim[p]) | "
              f"(ABS(u[{im + 1}][p]) > adc_lim[p]);",
              "        if (adc_quantise || any(over))",
              f"        for (l = 0; l < {L}; ++l) {{",
              "            if (!alive[l]) continue;",
              f"            if (fabs(LANE(u[{im}], l)) > adc_limit[l] || "
              f"fabs(LANE(u[{im + 1}], l)) > adc_limit[l]) {{",
              "                /* the single run's rule from here; the lane computes zeros */",
              "                alive[l] = 0; lost[l] = k; --held;",
              f"                for (j = 0; j < {n_u}; ++j) LANE(u[j], l) = 0.0;",
              "                continue;",
              "            }",
              "            if (adc_step[l] > 0.0) {",
              "                for (j = 0; j < 2; ++j) {",
              f"                    q = rint(LANE(u[{im} + j], l) / adc_step[l]) * adc_step[l];",
              "                    q = (-adc_limit[l] > q) ? -adc_limit[l] : q;",
              f"                    LANE(u[{im} + j], l) = (adc_limit[l] < q) ? adc_limit[l] : q;",
              "                }",
              "            }",
              "        }"]
    lines += _rows(layout, 1, ["cmd[0]", "cmd[1]"], [0, 1], D)
    lines += ["        /* the scalar run's clamp: over the limit, under minus it, else c */",
              f"        for (p = 0; p < {P}; ++p) {{",
              "            flags[p] = zero;",
              "            for (j = 0; j < 2; ++j) {",
              "                hi = cmd[j][p] > dac_lim[p]; lo = cmd[j][p] < -dac_lim[p];",
              f"                u[{iv} + j][p] = PICK(hi, dac_lim[p], PICK(lo, -dac_lim[p], "
              "cmd[j][p]));",
              "                flags[p] = PICK(hi | lo, one, flags[p]);",
              "            }",
              "        }",
              "        if (dac_quantise)",
              f"        for (l = 0; l < {L}; ++l) {{",
              "            if (dac_step[l] > 0.0) {",
              "                for (j = 0; j < 2; ++j) {",
              f"                    q = rint(LANE(u[{iv} + j], l) / dac_step[l]) * dac_step[l];",
              "                    q = (-dac_limit[l] > q) ? -dac_limit[l] : q;",
              f"                    LANE(u[{iv} + j], l) = (dac_limit[l] < q) ? dac_limit[l] : q;",
              "                }",
              "            }",
              "        }",
              f"        for (l = 0; l < {L}; ++l) "
              "saturated[l][k] = (unsigned char)(LANE(flags, l) != 0.0);"]
    for group in groups(n_y):
        lines += _rows(layout, 2, [f"out[{r}]" for r in group], group, D)
    if n_y % D == 0 and n_y > 0:
        # each lane's outputs of a sample are contiguous: transposed, stored in vectors
        for c in range(n_y // D):
            for p in range(P):
                lines += _transpose([f"out[{c * D + i}][{p}]" for i in range(D)],
                                    [f"*(uvec *)(y[{p * D + i}] + k * {n_y} + {c * D})"
                                     for i in range(D)])
    else:
        lines += [f"        for (l = 0; l < {L}; ++l) {{", "            double *yk = y[l] + "
                  f"k * {n_y};", f"            for (r = 0; r < {n_y}; ++r) "
                  "yk[r] = LANE(out[r], l);", "        }"]
    for group in groups(len(layout.columns[3])):
        lines += _rows(layout, 3, [f"nxt[{r}]" for r in group], group, D)
    lines += ["        swap = u; u = nxt; nxt = swap;",
              "    }",
              f"    for (l = 0; l < {L}; ++l) {{",
              "        if (alive[l]) {",
              f"            for (j = 0; j < {n_x}; ++j) xf[l][j] = LANE(u[j], l);",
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
            _LOADED[key] = build(source(layout, native_doubles(name)), flags, SYMBOL,
                                 _wrap, identity,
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
