"""Straight-line kernels: the engine's single run unrolled for one loop's non-zero pattern.

The ELLPACK kernel of :mod:`mesg.digital.engine` spends its time loading each
coefficient's column index before it can load the value it multiplies. For a single
run the pattern is fixed, so :func:`kernel_for` writes the whole run out as C — one
statement per non-zero, its column a literal, its value read from the packed value
arrays at a literal offset — builds it with the system compiler and calls it through
ctypes. The arithmetic is the ELLPACK kernel's own, in the same order: each row summed
from 0.0 in its non-zeros' order, every product and sum rounded on its own
(``-ffp-contract=off``, no fast-math), the same ADC range check, quantiser (``rint``,
round half to even, as ``np.round``), DAC clamp, DAC quantiser and lost-rotor rule. So
the results are **bitwise identical** (``tests/digital/test_straight.py``); only the index loads are
gone.

The source depends on the pattern only (the coefficients stay in the value arrays), so
every loop of the same structure — configuration, formulation, options, and the same
coefficients exactly zero — shares one library, whatever its parameter values. It is
built once into the private per-user cache of :func:`mesg.native.cache_folder`
(``$MESG_CACHE_DIR``, ``$XDG_CACHE_HOME/mesg``, ``~/.cache/mesg``, or a 0700 folder in
the system's temporary folder), named by the source's hash, and loaded from there afterwards
(about 0.1-0.3 s to build; the digest also covers the compiler's target and version,
a library that fails to load is rebuilt once, and a build that fails warns once and
leaves that structure to the ELLPACK kernel). Statements of :data:`GROUP` rows are
interleaved (each row's sum is a chain of dependent additions; chains side by side keep
the pipeline full), each row still summed in its own order. A batch runs its members
in the lane blocks of :mod:`mesg.digital.lanes` where four or more fit one, the others
through this kernel, on a pool of threads (ctypes releases the GIL) when there are
2^19 steps of work in all. ``fastmath=True``
(:func:`mesg.digital.engine.run`) builds a variant the compiler may reassociate (and
contract into FMAs where the target has them; x86-64 without ``-march`` does not): not
bitwise, about 3e-13 of an output's scale on Table 1. Without a C compiler,
or with ``MESG_ENGINE=ellpack``, the engine keeps its ELLPACK kernels. Numba was tried
first for the same source: as fast, but 12 s to compile each structure.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import subprocess
import tempfile
import threading
import warnings

import numpy as np

from mesg.errors import MesgWarning
from mesg.native import cache_folder, compiler, compiler_identity

#: Bumped when the generated source changes (the hash covers it anyway).
GENERATOR_VERSION = 4
#: Rows summed side by side, their statements interleaved (measured best of 1, 2, 4,
#: 8, 12 and 18 on Table 1's full loop; see :func:`rows`).
GROUP = 8
FLAGS = ("-std=c99", "-O3", "-ffp-contract=off", "-fno-fast-math", "-fPIC", "-shared")
#: ``fastmath=True``: the compiler may reassociate the sums (and contract products into
#: them where the target has FMA); NaN and infinities keep their meaning, so a lost rotor
#: still reads NaN. Not bitwise.
FAST_FLAGS = ("-std=c99", "-O3", "-ffp-contract=fast", "-fassociative-math",
              "-fno-signed-zeros", "-fno-trapping-math", "-fPIC", "-shared")
#: Pattern key or source digest -> kernel (None: that build failed in this process).
_LOADED: dict[str, object] = {}
_BUILD_LOCK = threading.Lock()
_IDENTITY: dict[str, str] = {}


def rows(targets: list[str], values: str, width: int, numbers, columns, counts
         ) -> list[str]:
    """The statements of rows ``numbers`` of one packed matrix (``columns``, ``counts``:
    its index arrays), written to ``targets``. The rows' statements are interleaved —
    each row's sum is a chain of dependent additions, and chains side by side keep the
    pipeline full — while each row is still summed from 0.0 in its own order, so
    the arithmetic is that of a row at a time (the ELLPACK kernel's)."""
    return interleaved(targets, "0.0", [
        [f"{{a}} += {values}[{r * width + j}] * u[{int(columns[r][j])}];"
         for j in range(int(counts[r]))] for r in numbers])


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


def source(columns, counts, widths, n_x: int, n_w: int) -> str:
    """The C source of one pattern (``columns``, ``counts``: the packed system's four
    ELLPACK index arrays and row counts of member 0; ``widths``: their widths)."""
    cq, cs, cy, cx = columns
    nq, ns, ny, nx = counts
    wq, ws, wy, wx = widths
    n_u = n_x + n_w + 4
    iw, im, iv = n_x, n_x + n_w, n_x + n_w + 2
    n_y = len(ny)
    lines = ["/* Generated by mesg.digital.straight: one loop structure's run. */",
             "#include <math.h>", "",
             "#include <stdint.h>", "",
             "int64_t mesg_run(const double *vq, const double *vs, const double *vy,",
             "                 const double *vx, double adc_step, double adc_limit,",
             "                 double dac_limit, double dac_step, const double *x0,",
             "                 const double *w,",
             "                 int64_t steps, double *y, unsigned char *saturated, double *xf)",
             "{",
             f"    double u[{n_u}] = {{0}};", f"    double nxt[{max(n_x, 1)}];",
             "    double c0, c1, q, " + ", ".join(f"a{i}" for i in range(GROUP)) + ";",
             "    int64_t k, kk;", "    int j, r, flag;",
             f"    for (j = 0; j < {n_x}; ++j) u[j] = x0[j];",
             "    for (k = 0; k < steps; ++k) {",
             f"        for (j = 0; j < {n_w}; ++j) u[{iw} + j] = w[k * {n_w} + j];"]
    lines += rows([f"u[{im}]", f"u[{im + 1}]"], "vq", wq, [0, 1], cq, nq)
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
    lines += rows(["c0", "c1"], "vs", ws, [0, 1], cs, ns)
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
    for group in grouped(n_y):
        lines += rows([f"y[k * {n_y} + {r}]" for r in group], "vy", wy, group, cy, ny)
    for group in grouped(len(nx)):
        lines += rows([f"nxt[{r}]" for r in group], "vx", wx, group, cx, nx)
    lines += [f"        for (j = 0; j < {n_x}; ++j) u[j] = nxt[j];", "    }",
              f"    for (j = 0; j < {n_x}; ++j) xf[j] = u[j];", "    return -1;", "}", ""]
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
            _LOADED[key] = build(source(columns, counts, widths, packed.n_x, packed.n_w),
                                 flags, "mesg_run", _wrap)
    return _LOADED[key]


def build(text: str, flags: tuple[str, ...], symbol: str, wrap, target: str = "",
          fallback: str = "the ELLPACK kernel, about 3x slower"):
    """The kernel ``wrap(function)`` of the C function ``symbol`` of one source: loaded
    from the cache, or built into it (once more if the cached library does not load);
    None, with one warning, when that fails. ``target``: what else the build depends
    on (what ``-march=native`` resolves to), part of the library's digest; ``fallback``:
    what runs instead, for the warning."""
    name = compiler()
    folder = cache_folder("kernels") if name is not None else None
    if name is None or folder is None:
        return None
    if name not in _IDENTITY:
        _IDENTITY[name] = compiler_identity(name)
    digest = hashlib.sha256(f"{GENERATOR_VERSION}\n{_IDENTITY[name]}\n{target}\n"
                            f"{' '.join(flags)}\n{text}".encode()).hexdigest()[:20]
    library = folder / f"{symbol}_{digest}.so"
    problem = None
    for attempt in range(2):
        try:
            if attempt or not library.exists():
                _compile(name, flags, text, folder, library)
            function = getattr(ctypes.CDLL(str(library)), symbol)
            break
        except (OSError, subprocess.SubprocessError) as error:
            problem = str(error).strip().splitlines()[0] if str(error).strip() else repr(error)
            library.unlink(missing_ok=True)  # a partial or foreign file: build it again
    else:
        warnings.warn(f"the engine kernel {symbol} could not be built ({problem}); "
                      f"this loop structure runs on {fallback}",
                      MesgWarning, stacklevel=4)
        return None
    return wrap(function)


def _compile(name: str, flags, text: str, folder, library) -> None:
    handle, c_path = tempfile.mkstemp(suffix=".c", prefix=".mesg_run_", dir=folder)
    so_path = c_path[:-2] + ".so"
    try:
        with os.fdopen(handle, "w", encoding="utf-8") as stream:
            stream.write(text)
        built = subprocess.run([name, *flags, "-o", so_path, c_path, "-lm"],
                               capture_output=True, text=True, check=False, timeout=300)
        if built.returncode != 0:
            raise OSError(f"{name} failed: {built.stderr.strip()[:300]}")
        os.replace(so_path, library)
    finally:
        for leftover in (c_path, so_path):
            try:
                os.unlink(leftover)
            except OSError:
                pass


def _wrap(function):
    """The Python side of one loaded ``mesg_run``."""
    double_p = ctypes.POINTER(ctypes.c_double)
    function.restype = ctypes.c_int64
    function.argtypes = [double_p, double_p, double_p, double_p, ctypes.c_double,
                         ctypes.c_double, ctypes.c_double, ctypes.c_double, double_p,
                         double_p, ctypes.c_int64,
                         double_p, ctypes.POINTER(ctypes.c_ubyte), double_p]

    def kernel(vq, vs, vy, vx, adc_step, adc_limit, dac_limit, dac_step, x0, w, y,
               saturated, xf):
        arrays = [np.ascontiguousarray(a, dtype=np.float64) for a in (vq, vs, vy, vx, x0, w)]
        if arrays[4].shape != xf.shape or y.shape != (w.shape[0], y.shape[1]) or \
                saturated.shape != (w.shape[0],):
            raise ValueError("straight-line kernel: array shapes do not fit")
        # the outputs are written in place; one that is not a C-contiguous array of its
        # type goes through a temporary
        outs = [o if o.flags.c_contiguous and o.dtype == kind else np.empty(o.shape, kind)
                for o, kind in ((y, np.float64), (saturated, np.bool_), (xf, np.float64))]

        def p(a):
            return a.ctypes.data_as(double_p)

        lost = int(function(p(arrays[0]), p(arrays[1]), p(arrays[2]), p(arrays[3]),
                            float(adc_step), float(adc_limit), float(dac_limit),
                            float(dac_step), p(arrays[4]), p(arrays[5]), int(w.shape[0]),
                            p(outs[0]),
                            outs[1].ctypes.data_as(ctypes.POINTER(ctypes.c_ubyte)),
                            p(outs[2])))
        for given, written in zip((y, saturated, xf), outs, strict=True):
            if given is not written:
                given[...] = written
        return lost

    return kernel
