"""Straight-line kernels: the engine's single run unrolled for one loop's non-zero pattern.

The ELLPACK kernel of :mod:`mesg.digital.engine` spends its time loading each
coefficient's column index before it can load the value it multiplies. For a single
run the pattern is fixed, so :func:`kernel_for` writes the whole run out as C — every
column a literal, every coefficient read from an array at a literal offset — builds it
with the system compiler and calls it through ctypes.

The output and state rows are summed in vector blocks of :data:`WIDTH` rows
(:class:`BlockPlan`: rows that share their columns go together — with one machine's
round-off, on Table 1's full loop 22 state rows of 321 non-zeros become 3 blocks and 48
vector statements, the 8 output rows one block of 24). A statement broadcasts one work
value and multiplies it by the block's coefficients for that column; a row that lacks
the column keeps its sum's very bits through a mask. So each lane does its row's
arithmetic exactly as the ELLPACK kernel does — summed from 0.0 over its non-zeros in
ascending column order, every product and sum rounded on its own (``-ffp-contract=off``,
no fast-math) — and the ADC and DAC rows (two each) are scalar sums in the same order,
with the same ADC range check, quantiser (``rint``, round half to even, as
``np.round``), DAC clamp, DAC quantiser and lost-rotor rule. The results are **bitwise
identical** (``tests/digital/test_straight.py``); the index loads are gone and a vector
statement does the work of as many scalar ones as the target's vector holds.

The source depends on the pattern only (the coefficients stay in arrays, gathered into
the blocks' order on each call), so every loop of the same structure — configuration,
formulation, options, and the same coefficients exactly zero — shares one library,
whatever its parameter values. It is built for this machine (``-march=native``: the
vector width is the point; a block of eight rows is written as vectors of the target's
own width, :func:`mesg.native.native_doubles` — two of four doubles with AVX2, one with
AVX-512 — since GCC lowers wider vectors through the stack) once into the private
per-user cache of
:func:`mesg.native.cache_folder` (``$MESG_CACHE_DIR``, ``$XDG_CACHE_HOME/mesg``,
``~/.cache/mesg``, or a 0700 folder in the system's temporary folder), named by the
source's hash, and loaded from there afterwards (about 0.1-0.3 s to build; the digest
also covers the compiler's version and what ``-march=native`` means here, a library
that fails to load is rebuilt once, and a build that fails warns once and leaves that
structure to the ELLPACK kernel). A batch runs its members in the lane blocks of
:mod:`mesg.digital.lanes` where four or more fit one, the others through this kernel,
on a pool of threads (ctypes releases the GIL) when there are 2^19 steps of work in
all. ``fastmath=True`` (:func:`mesg.digital.engine.run`) builds a variant with two
accumulators per block that the compiler may also reassociate and contract into FMAs:
not bitwise, about 1e-13 of an output's scale on Table 1. Without a C compiler, or
with ``MESG_ENGINE=ellpack``, the engine keeps its ELLPACK kernels. Numba was tried
first for the scalar source: as fast, but 12 s to compile each structure.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import threading
from dataclasses import dataclass

import numpy as np

from mesg.native import build, check_doubles, compiler, native_doubles, native_target

#: Bumped when the generated source changes (the hash covers it anyway).
GENERATOR_VERSION = 6
#: Rows per vector block of the output and state rows (eight doubles: one AVX-512
#: register, two AVX2 ones).
WIDTH = 8
#: ``fastmath``: accumulators per block, so that a block's sum is several shorter chains.
SPLIT = 2
#: Scalar rows summed side by side, their statements interleaved (:func:`interleaved`:
#: here the ADC and DAC rows, in :mod:`mesg.digital.lanes` every row; measured best of
#: 1, 2, 4, 8, 12 and 18 on Table 1's full loop).
GROUP = 8
FLAGS = ("-std=c99", "-O3", "-march=native", "-ffp-contract=off", "-fno-fast-math", "-fPIC",
         "-shared")
#: ``fastmath=True``: the compiler may reassociate the sums (and contract products into
#: them where the target has FMA); NaN and infinities keep their meaning, so a lost rotor
#: still reads NaN. Not bitwise.
FAST_FLAGS = ("-std=c99", "-O3", "-march=native", "-ffp-contract=fast", "-fassociative-math",
              "-fno-signed-zeros", "-fno-trapping-math", "-fPIC", "-shared")
#: Pattern key or source digest -> kernel (None: that build failed in this process).
_LOADED: dict[str, object] = {}
_BUILD_LOCK = threading.Lock()


def interleaved(targets: list[str], zero: str, statements: list[list[str]]) -> list[str]:
    """Row sums side by side: row i's accumulator ``a<i>`` starts at ``zero``, takes its
    own ``statements[i]`` (each with ``{a}`` for the accumulator) in order, the rows'
    j-th statements next to each other, and is written to ``targets[i]``."""
    names = [f"a{i}" for i in range(len(statements))]
    lines = [f"        {name} = {zero};" for name in names]
    for j in range(max((len(row) for row in statements), default=0)):
        lines += [f"        {row[j].format(a=name)}"
                  for name, row in zip(names, statements, strict=True) if j < len(row)]
    return lines + [f"        {target} = {name};"
                    for target, name in zip(targets, names, strict=True)]


def grouped(count: int) -> list[list[int]]:
    """Rows 0..count-1 in groups of :data:`GROUP` (summed side by side)."""
    return [list(range(first, min(first + GROUP, count))) for first in range(0, count, GROUP)]


def patterns(columns, counts) -> list[tuple[int, ...]]:
    """Each row's non-zero columns (ascending: the order its sum takes them in)."""
    return [tuple(int(c) for c in columns[r][:int(counts[r])]) for r in range(len(counts))]


def row_blocks(pattern: list[tuple[int, ...]]) -> list[list[int]]:
    """Rows in blocks of at most :data:`WIDTH`, chosen so that each block's rows share
    most of their columns (a block costs one vector statement per column any of its
    rows has): a block starts from the largest set of rows with one pattern and takes
    in every row whose columns it already has; rows taken in order, :data:`WIDTH` at a
    time, where that costs less."""
    remaining = list(range(len(pattern)))
    blocks = []
    while remaining:
        alike: dict[tuple[int, ...], list[int]] = {}
        for r in remaining:
            alike.setdefault(pattern[r], []).append(r)
        seed = max(alike, key=lambda p: (len(alike[p]), len(p), -alike[p][0]))
        block, union = alike[seed][:WIDTH], set(seed)
        for r in remaining:
            if len(block) < WIDTH and r not in block and union.issuperset(pattern[r]):
                block.append(r)
        blocks.append(sorted(block))
        remaining = [r for r in remaining if r not in block]
    in_order = [list(range(first, min(first + WIDTH, len(pattern))))
                for first in range(0, len(pattern), WIDTH)]
    return min((blocks, in_order), key=lambda chosen: sum(
        len(set().union(*(pattern[r] for r in block))) for block in chosen))


@dataclass(frozen=True)
class BlockPlan:
    """Rows of one matrix in vector blocks: per block its rows (lane l holds row
    ``rows[l]``), the columns any of them has (ascending) and, per column, the lanes
    that have it."""

    rows: tuple[tuple[int, ...], ...]
    columns: tuple[tuple[int, ...], ...]
    lanes: tuple[tuple[tuple[int, ...], ...], ...]

    @classmethod
    def of(cls, pattern: list[tuple[int, ...]]) -> BlockPlan:
        rows, columns, lanes = [], [], []
        for block in row_blocks(pattern):
            union = sorted(set().union(*(pattern[r] for r in block)))
            rows.append(tuple(block))
            columns.append(tuple(union))
            lanes.append(tuple(tuple(lane for lane, r in enumerate(block) if c in pattern[r])
                               for c in union))
        return cls(tuple(rows), tuple(columns), tuple(lanes))

    def gather(self, columns, width: int) -> np.ndarray:
        """Where each block coefficient comes from in the flattened ELLPACK values
        (``row * width + j``), -1 where its lane has no entry: block after block,
        column after column, :data:`WIDTH` lanes each."""
        index = []
        for block, union in zip(self.rows, self.columns, strict=True):
            at = {c: i for i, c in enumerate(union)}
            part = np.full((len(union), WIDTH), -1, dtype=np.int64)
            for lane, r in enumerate(block):
                for j, c in enumerate(columns[r]):
                    part[at[c], lane] = r * width + j
            index.append(part.ravel())
        return np.concatenate(index) if index else np.zeros(0, dtype=np.int64)


def source(columns, counts, widths, n_x: int, n_w: int, fastmath: bool = False,
           doubles: int = WIDTH) -> str:
    """The C source of one pattern (``columns``, ``counts``: the packed system's four
    ELLPACK index arrays and row counts of member 0; ``widths``: their widths).

    The ADC and DAC rows (two each, on the loop's critical path) are scalar sums, two
    side by side. The output and state rows run in vector blocks of :data:`WIDTH` rows
    (:class:`BlockPlan`): one statement per column any row of the block has, the
    column's value broadcast, its coefficients a vector; a row without that column keeps
    its sum's very bits through a mask, so each lane still sums exactly its own row's
    non-zeros in their order. The state lives in the work vector block by block (a
    block's new values are one vector store). ``fastmath``: two accumulators per block,
    added at the end (and FMA contraction from the flags). ``doubles``: the target's
    vector width (:func:`mesg.native.native_doubles`); a block's vector of
    :data:`WIDTH` rows is written as ``WIDTH // doubles`` vectors of that width, each
    statement once per piece (a piece whose rows all lack the column has none), so
    that the compiler keeps them in registers — the same arithmetic per row (default
    eight, AVX-512's; :func:`kernel_for` passes the target's)."""
    cq, cs, cy, cx = columns
    nq, ns, ny, nx = counts
    wq, ws, _, _ = widths
    n_y = len(ny)
    split = SPLIT if fastmath else 1
    plans = (BlockPlan.of(patterns(cy, ny)), BlockPlan.of(patterns(cx, nx)))
    slot = {r: b * WIDTH + lane for b, block in enumerate(plans[1].rows)
            for lane, r in enumerate(block)}
    iw = WIDTH * len(plans[1].rows)
    im, iv = iw + n_w, iw + n_w + 2
    n_u = iv + 2

    def at(c: int) -> int:
        return slot[c] if c < n_x else iw + c - n_x

    def scalar_rows(targets, values, width, cols, cnts) -> list[str]:
        return interleaved(targets, "0.0", [
            [f"{{a}} += {values}[{r * width + j}] * u[{at(int(cols[r][j]))}];"
             for j in range(int(cnts[r]))] for r in range(len(targets))])

    def block_rows(plan: BlockPlan, values: str, name: str) -> list[str]:
        statements, first = [], 0
        for b, (union, lanes) in enumerate(zip(plan.columns, plan.lanes, strict=True)):
            row = []
            for i, (c, have) in enumerate(zip(union, lanes, strict=True)):
                for p in range(parts):
                    piece = range(p * doubles, (p + 1) * doubles)
                    if not any(lane in have for lane in piece):
                        continue  # no row of this piece has the column
                    acc = f"{name}{b}_{i % split}_{p}"
                    term = f"{acc} + {values}[{(first + i) * parts + p}] * u[{at(c)}]"
                    if all(lane in have or lane >= len(plan.rows[b]) for lane in piece):
                        row.append(f"        {acc} = {term};")
                    else:
                        mask = ", ".join("-1" if lane in have else "0" for lane in piece)
                        row.append(f"        {acc} = KEEP({acc}, {term}, ((ivec){{{mask}}}));")
            statements.append(row)
            first += len(union)
        lines = [f"        {name}{b}_{s}_{p} = zero;" for b in range(len(statements))
                 for s in range(split) for p in range(parts)]
        for j in range(max((len(row) for row in statements), default=0)):
            lines += [row[j] for row in statements if j < len(row)]
        if split > 1:  # pairwise: (a0 + a1) + (a2 + a3)
            lines += [f"        {name}{b}_0_{p} = " + " + ".join(
                f"({name}{b}_{s}_{p} + {name}{b}_{s + 1}_{p})" if s + 1 < split
                else f"{name}{b}_{s}_{p}" for s in range(0, split, 2)) + ";"
                for b in range(len(statements)) for p in range(parts)]
        return lines

    check_doubles(doubles)
    parts = WIDTH // doubles
    accumulators = [f"{name}{b}_{s}_{p}" for name, plan in zip("yx", plans, strict=True)
                    for b in range(len(plan.rows)) for s in range(split)
                    for p in range(parts)]
    lines = ["/* Generated by mesg.digital.straight: one loop structure's run. */",
             "#include <math.h>", "#include <stdint.h>", "",
             f"/* a block of {WIDTH} rows is {parts} vector(s) of this target's width */",
             f"typedef double vec __attribute__((vector_size({8 * doubles})));",
             "/* the coefficients and outputs need not be aligned */",
             f"typedef double uvec __attribute__((vector_size({8 * doubles}), aligned(8)));",
             f"typedef int64_t ivec __attribute__((vector_size({8 * doubles})));",
             "/* t where the lane has the entry, a (its very bits) where it has not */",
             "#define KEEP(a, t, m) ((vec)((((ivec)(t)) & (m)) | (((ivec)(a)) & ~(m))))", "",
             "int64_t mesg_run(const double *vq, const double *vs, const double *vy_,",
             "                 const double *vx_, double adc_step, double adc_limit,",
             "                 double dac_limit, double dac_step, const double *x0,",
             "                 const double *w,",
             "                 int64_t steps, double *y, unsigned char *saturated, double *xf)",
             "{",
             f"    double u[{n_u}] __attribute__((aligned({8 * WIDTH}))) = {{0}};",
             "    const uvec *vy = (const uvec *)vy_, *vx = (const uvec *)vx_;",
             "    const vec zero = {0.0};",
             "    double c0, c1, q, " + ", ".join(f"a{i}" for i in range(GROUP)) + ";",
             *([f"    vec {', '.join(accumulators)};"] if accumulators else []),
             "    int64_t k, kk;", "    int j, r, flag;", "    (void)vy; (void)vx;",
             *[f"    u[{slot[r]}] = x0[{r}];" for r in range(n_x)],
             "    for (k = 0; k < steps; ++k) {",
             f"        for (j = 0; j < {n_w}; ++j) u[{iw} + j] = w[k * {n_w} + j];"]
    lines += scalar_rows([f"u[{im}]", f"u[{im + 1}]"], "vq", wq, cq, nq)
    lines += [f"        if (fabs(u[{im}]) > adc_limit || fabs(u[{im + 1}]) > adc_limit) {{",
              "            for (kk = k; kk < steps; ++kk) {",
              "                saturated[kk] = 0;",
              f"                for (r = 0; r < {n_y}; ++r) y[kk * {n_y} + r] = NAN;",
              "            }",
              f"            for (j = 0; j < {n_x}; ++j) xf[j] = NAN;",
              "            return k;", "        }",
              "        if (adc_step > 0.0) {",
              "            for (j = 0; j < 2; ++j) {",
              f"                q = rint(u[{im} + j] / adc_step) * adc_step;",
              "                /* Python's max(q, -L) then min(q, L): a NaN stays NaN */",
              "                q = (-adc_limit > q) ? -adc_limit : q;",
              f"                u[{im} + j] = (adc_limit < q) ? adc_limit : q;",
              "            }", "        }"]
    lines += scalar_rows(["c0", "c1"], "vs", ws, cs, ns)
    lines += ["        flag = 0;"]
    for r in range(2):
        lines += [f"        if (c{r} > dac_limit) {{ u[{iv + r}] = dac_limit; flag = 1; }}",
                  f"        else if (c{r} < -dac_limit) {{ u[{iv + r}] = -dac_limit; "
                  "flag = 1; }",
                  f"        else u[{iv + r}] = c{r};"]
    lines += ["        if (dac_step > 0.0) {",
              "            for (j = 0; j < 2; ++j) {",
              f"                q = rint(u[{iv} + j] / dac_step) * dac_step;",
              "                q = (-dac_limit > q) ? -dac_limit : q;",
              f"                u[{iv} + j] = (dac_limit < q) ? dac_limit : q;",
              "            }", "        }",
              "        saturated[k] = (unsigned char)flag;"]
    lines += block_rows(plans[0], "vy", "y")
    for b, block in enumerate(plans[0].rows):
        if block == tuple(range(block[0], block[0] + WIDTH)):
            lines += [f"        *(uvec *)(y + k * {n_y} + {block[0] + p * doubles}) = y{b}_0_{p};"
                      for p in range(parts)]
        else:
            lines += [f"        y[k * {n_y} + {r}] = y{b}_0_{lane // doubles}[{lane % doubles}];"
                      for lane, r in enumerate(block)]
    lines += block_rows(plans[1], "vx", "x")
    lines += [f"        *(vec *)(u + {b * WIDTH + p * doubles}) = x{b}_0_{p};"
              for b in range(len(plans[1].rows)) for p in range(parts)]
    lines += ["    }", *[f"    xf[{r}] = u[{slot[r]}];" for r in range(n_x)],
              "    return -1;", "}", ""]
    return "\n".join(lines)


def kernel_for(packed, member: int = 0, fastmath: bool = False):
    """The straight-line run of ``packed``'s pattern (of batch member ``member``), built
    on first use and loaded from the cache afterwards; None without a C compiler (or
    with ``MESG_ENGINE=ellpack``, or when the build fails: the engine then keeps its
    ELLPACK kernel).

    Returns
    -------
    callable or None
        ``kernel(vq, vs, vy, vx, adc_step, adc_limit, dac_limit, dac_step, x0, w, y,
        saturated, xf) -> lost`` on one member's arrays, as the ELLPACK kernel's single run.
    """
    if os.environ.get("MESG_ENGINE", "").lower() == "ellpack":
        return None
    flags = FAST_FLAGS if fastmath else FLAGS
    columns = tuple(c[member] for c in packed.columns)
    counts = tuple(n[member] for n in packed.counts)
    widths = tuple(v.shape[2] for v in packed.values)
    key = hashlib.sha256(repr((GENERATOR_VERSION, flags, widths, packed.n_x,
                               packed.n_w)).encode()
                         + b"".join(a.tobytes() for a in columns + counts)).hexdigest()[:20]
    if key in _LOADED:  # a batch's members mostly share one pattern: no source to write
        return _LOADED[key]
    with _BUILD_LOCK:
        if key not in _LOADED:
            name = compiler()
            gathers = tuple(BlockPlan.of(patterns(columns[m], counts[m])).gather(
                patterns(columns[m], counts[m]), widths[m]) for m in (2, 3))
            _LOADED[key] = build(
                source(columns, counts, widths, packed.n_x, packed.n_w, fastmath,
                       native_doubles(name)), flags,
                "mesg_run", lambda function: _wrap(function, gathers),
                native_target(name) if name is not None else "",
                "this loop structure runs on the ELLPACK kernel, several times slower")
    return _LOADED[key]


def blocked(values: np.ndarray, gather: np.ndarray) -> np.ndarray:
    """One matrix's ELLPACK values in the kernel's block order (zero where a lane has no
    entry)."""
    flat = np.ascontiguousarray(values, dtype=np.float64).ravel()
    return np.where(gather >= 0, flat[np.maximum(gather, 0)], 0.0) if flat.size else \
        np.zeros(gather.shape)


def _wrap(function, gathers: tuple[np.ndarray, np.ndarray]):
    """The Python side of one loaded ``mesg_run`` (``gathers``: where the output and
    state blocks' coefficients come from, :meth:`BlockPlan.gather`)."""
    address = ctypes.c_void_p  # plain integers: ndarray.ctypes.data_as costs microseconds
    function.restype = ctypes.c_int64
    function.argtypes = [address, address, address, address, ctypes.c_double,
                         ctypes.c_double, ctypes.c_double, ctypes.c_double, address,
                         address, ctypes.c_int64, address, address, address]

    def kernel(vq, vs, vy, vx, adc_step, adc_limit, dac_limit, dac_step, x0, w, y,
               saturated, xf):
        arrays = [np.ascontiguousarray(a, dtype=np.float64) for a in (vq, vs)] + \
            [blocked(vy, gathers[0]), blocked(vx, gathers[1])] + \
            [np.ascontiguousarray(a, dtype=np.float64) for a in (x0, w)]
        if arrays[4].shape != xf.shape or y.shape != (w.shape[0], y.shape[1]) or \
                saturated.shape != (w.shape[0],):
            raise ValueError("straight-line kernel: array shapes do not fit")
        # the outputs are written in place; one that is not a C-contiguous array of its
        # type goes through a temporary
        outs = [o if o.flags.c_contiguous and o.dtype == kind else np.empty(o.shape, kind)
                for o, kind in ((y, np.float64), (saturated, np.bool_), (xf, np.float64))]

        lost = int(function(*(a.ctypes.data for a in arrays[:4]), float(adc_step),
                            float(adc_limit), float(dac_limit), float(dac_step),
                            arrays[4].ctypes.data, arrays[5].ctypes.data, int(w.shape[0]),
                            *(o.ctypes.data for o in outs)))
        for given, written in zip((y, saturated, xf), outs, strict=True):
            if given is not written:
                given[...] = written
        return lost

    return kernel
