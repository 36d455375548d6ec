"""The exported C compiled with the system compiler and run in the loop.

:func:`compile_export` builds an export folder (``mesg export``) into a shared library
with ``cc`` and loads it with ctypes; :class:`CompiledDsp` is the loaded library with the
export's manifest. :meth:`CompiledDsp.runner` puts it in closed loop with a loop's sampled
plant: a compiled kernel (numba, calling the C ``mesg_host_step`` through its function
pointer once per sample) runs the analog side of the loop's Lur'e system — the sampled
plant, the DAC delay line, the ADC with its range and quantiser — and the C code is the
whole DSP, so what the bench measures is what the DSP would do.

A :class:`CompiledRunner` has the engine's contract (:func:`mesg.digital.engine.run`):
``run(w, x0, final_state) -> (y, saturated, lost)`` for a batch of one, outputs
:data:`~mesg.digital.model.Y_NAMES`. Its state vector is the analog side's states
followed by the C ``mesg_state`` (its raw bytes carried in float64 words: not numbers,
never to be computed with or tested for NaN; after a lost rotor the analog part is NaN,
the C part what the code held), so a run continued from a final state continues the C
code's memory too, and a run repeated from the same state (the analyzer's auto-level)
repeats it exactly. The kernel calls the C step through its address
(:func:`_call_step`), so it is one kernel for every library, cached on disk like the
engine's.
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import math
import os
import subprocess
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from mesg.digital.model import Y_NAMES, DigitalOptions, LureSystem
from mesg.dsp.codegen import FILES, HEADER, HOST, MANIFEST, SOURCE
from mesg.errors import ConfigurationError, ExportError
from mesg.loop.config import Loop

#: Flags of the library the runner loads (the tests also build with the strict and
#: sanitizer flags of the issue).
CFLAGS = ("-std=c99", "-O2", "-ffp-contract=off", "-fPIC", "-shared")
WARNINGS = ("-Wall", "-Wextra", "-Werror", "-pedantic")


def compiler() -> str:
    """The system C compiler (:func:`mesg.native.compiler`), or an ExportError."""
    from mesg.native import compiler as find

    name = find()
    if name is None:
        raise ExportError("no C compiler found (set CC, or install cc/gcc) to build the "
                          "exported code")
    return name


def read_manifest(folder: str | Path) -> dict:
    """The manifest of an export folder, checked."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ExportError(f"{folder}: not a folder (expected the output of mesg export)")
    missing = [name for name in FILES if not (folder / name).is_file()]
    if missing:
        raise ExportError(f"{folder}: missing {', '.join(missing)} (expected the output of "
                             "mesg export --format c)")
    try:
        data = json.loads((folder / MANIFEST).read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ExportError(f"{folder / MANIFEST}: not valid JSON ({error})") from None
    if not isinstance(data, dict) or data.get("format") != "mesg-dsp-export":
        raise ExportError(f"{folder / MANIFEST}: format is not mesg-dsp-export")
    for key in ("precision", "sample_rate_hz", "inputs", "adc", "outputs", "dac",
                "dac_limit_v"):
        if key not in data:
            raise ExportError(f"{folder / MANIFEST}: key {key!r} missing")
    return data


def build(folder: str | Path, output: str | Path, flags: tuple[str, ...] = CFLAGS + WARNINGS,
          extra: tuple[str, ...] = ()) -> Path:
    """Compile an export folder's C into the shared library ``output``.

    Raises
    ------
    ExportError
        No compiler, or it failed (its first error line is in the message).
    """
    folder = Path(folder)
    command = [compiler(), *flags, *extra, "-o", str(output), str(folder / SOURCE),
               str(folder / HOST), "-lm"]
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        first = next((line for line in done.stderr.splitlines() if "error" in line),
                     done.stderr.strip()[:300])
        raise ExportError(f"compiling {folder}: {first}")
    return Path(output)


@dataclass(frozen=True)
class CompiledDsp:
    """A loaded export: the library's host functions and the manifest."""

    folder: Path
    manifest: dict
    library: ctypes.CDLL
    state_bytes: int

    @property
    def step(self):
        return self.library.mesg_host_step

    def runner(self, system: LureSystem) -> CompiledRunner:
        """This DSP in closed loop with the analog side of ``system`` (a Lur'e system of
        the loop the DSP was exported for, or of another plant at the same sample rate).

        Raises
        ------
        ExportError
            Another sample rate, DAC limit or DSP signal set.
        """
        fs = 1.0 / system.period_s
        if not math.isclose(fs, float(self.manifest["sample_rate_hz"]), rel_tol=1e-12):
            raise ExportError(f"the compiled DSP runs at {self.manifest['sample_rate_hz']:g} "
                                     f"Hz, the loop samples at {fs:g} Hz")
        if not math.isclose(system.dac_limit, float(self.manifest["dac_limit_v"]),
                            rel_tol=1e-12):
            raise ExportError(f"the compiled DSP clamps the DAC at "
                                     f"{self.manifest['dac_limit_v']:g} V, the loop's DAC "
                                     f"limit is {system.dac_limit:g} V")
        return CompiledRunner(self, system)


def compile_export(folder: str | Path, cache: str | Path | None = None) -> CompiledDsp:
    """Build and load an export folder.

    Parameters
    ----------
    folder : str or Path
        The output of ``mesg export --format c``.
    cache : str or Path, optional
        Where the library goes (default: the private per-user cache of
        :func:`mesg.native.cache_folder`); the file name carries the hash of the sources
        and the compiler, so the same export is built once per cache.

    Returns
    -------
    CompiledDsp
    """
    folder = Path(folder)
    manifest = read_manifest(folder)
    digest = hashlib.sha256(b"".join((folder / n).read_bytes() for n in (HEADER, SOURCE, HOST))
                            + " ".join((compiler(),) + CFLAGS).encode()).hexdigest()[:16]
    if cache is None:
        from mesg.native import cache_folder

        where = cache_folder("dsp") or Path(tempfile.mkdtemp(prefix="mesg-dsp-"))
    else:
        where = Path(cache)
    where.mkdir(parents=True, exist_ok=True)
    library_path = where / f"libmesg_dsp_{digest}.so"
    if not library_path.exists():
        partial = where / f".{library_path.name}.{os.getpid()}"
        build(folder, partial)
        os.replace(partial, library_path)
    library = ctypes.CDLL(str(library_path))
    library.mesg_host_step.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
    library.mesg_host_step.restype = None
    library.mesg_host_state_size.restype = ctypes.c_size_t
    library.mesg_host_reset.argtypes = [ctypes.c_void_p]
    return CompiledDsp(folder, manifest, library, int(library.mesg_host_state_size()))


@intrinsic
def _call_step(typingctx, address, state, inputs, outputs):  # pragma: no cover - compiled
    """Call ``void mesg_host_step(void *state, const double *in, double *out)`` at the
    integer ``address`` with three arrays' data pointers. Numba calls a ctypes function
    only as a global it compiles in, which makes a kernel per library and rules out the
    on-disk cache; through the address the one kernel is cached and serves every
    library."""
    signature = types.void(address, state, inputs, outputs)

    def codegen(context, builder, sig, args):
        bytes_pointer = ir.IntType(8).as_pointer()
        pointers = [builder.bitcast(context.make_array(kind)(context, builder, value).data,
                                    bytes_pointer)
                    for kind, value in zip(sig.args[1:], args[1:], strict=True)]
        function = ir.FunctionType(ir.VoidType(), [bytes_pointer] * 3)
        builder.call(builder.inttoptr(args[0], function.as_pointer()), pointers)
        return context.get_dummy_value()

    return signature, codegen


@njit(cache=True)
def _simulate(address, A, E, Bs, Cq, Dq, Cy, Dy, from_dsp, n_out, excite_cols, dac_out, adc_step,
             adc_limit, x0, cstate0, w, y, saturated, xf, cstate_f):  # pragma: no cover
    n_a = A.shape[0]
    x = x0.copy()
    nxt = np.zeros(n_a)
    cstate = cstate0.copy()
    n_in = 2 + excite_cols.size
    inp = np.zeros(n_in)
    out = np.zeros(n_out + 1)  # the DSP's outputs, then its saturation bits
    m = np.zeros(2)
    v = np.zeros(2)
    for k in range(w.shape[0]):
        for i in range(2):
            acc = 0.0
            for j in range(n_a):
                acc += Cq[i, j] * x[j]
            for j in range(w.shape[1]):
                acc += Dq[i, j] * w[k, j]
            m[i] = acc
        if abs(m[0]) > adc_limit or abs(m[1]) > adc_limit:
            for kk in range(k, w.shape[0]):
                saturated[kk] = False
                for r in range(y.shape[1]):
                    y[kk, r] = np.nan
            for j in range(n_a):
                xf[j] = np.nan
            cstate_f[:] = cstate
            return k
        for i in range(2):
            if adc_step > 0.0:
                q = np.round(m[i] / adc_step) * adc_step
                m[i] = min(max(q, -adc_limit), adc_limit)
            inp[i] = m[i]
        for i in range(excite_cols.size):
            inp[2 + i] = w[k, excite_cols[i]]
        _call_step(address, cstate, inp, out)
        v[0] = out[dac_out[0]]
        v[1] = out[dac_out[1]]
        saturated[k] = out[n_out] != 0.0
        for r in range(y.shape[1]):
            if from_dsp[r] >= 0:
                y[k, r] = out[from_dsp[r]]
            else:
                acc = 0.0
                for j in range(n_a):
                    acc += Cy[r, j] * x[j]
                for j in range(w.shape[1]):
                    acc += Dy[r, j] * w[k, j]
                y[k, r] = acc
        for i in range(n_a):
            acc = 0.0
            for j in range(n_a):
                acc += A[i, j] * x[j]
            for j in range(w.shape[1]):
                acc += E[i, j] * w[k, j]
            acc += Bs[i, 0] * v[0] + Bs[i, 1] * v[1]
            nxt[i] = acc
        for i in range(n_a):
            x[i] = nxt[i]
    xf[:] = x
    cstate_f[:] = cstate
    return -1



class CompiledRunner:
    """The compiled DSP in closed loop with a Lur'e system's analog side (see the
    module docstring)."""

    def __init__(self, dsp: CompiledDsp, system: LureSystem):
        first, last = system.dsp_span
        keep = np.r_[0:first, last:system.A.shape[0]]
        if np.any(system.Bq[keep] != 0.0) or np.any(system.A[np.ix_(keep, range(first, last))]):
            raise ExportError("the analog side reads the DSP's states; the compiled DSP "
                              "cannot replace it")
        manifest = dsp.manifest
        outputs = list(manifest["outputs"])
        inputs = list(manifest["inputs"])
        extra = inputs[len(manifest["adc"]):]
        missing = [n for n in extra if n not in system.inputs]
        if missing:
            raise ExportError(f"the compiled DSP reads {', '.join(missing)}, which the "
                                     "loop does not provide")
        self.dsp = dsp
        self.system = system
        self._keep = keep
        self.n_analog = keep.size
        self.state_words = -(-dsp.state_bytes // 8)
        self.n_x = self.n_analog + self.state_words
        self.n_w = system.E.shape[1]
        self.n_y = len(Y_NAMES)
        self._A = np.ascontiguousarray(system.A[np.ix_(keep, keep)])
        self._E = np.ascontiguousarray(system.E[keep])
        self._Bs = np.ascontiguousarray(system.Bs[keep])
        self._Cq = np.ascontiguousarray(system.Cq[:, keep])
        self._Dq = np.ascontiguousarray(system.Dq)
        rows = [system.outputs.index(n) for n in Y_NAMES]
        self._Cy = np.ascontiguousarray(system.Cy[np.ix_(rows, keep)])
        self._Dy = np.ascontiguousarray(system.Dy[rows])
        from_dsp = np.full(len(Y_NAMES), -1, dtype=np.int64)
        for r, name in enumerate(Y_NAMES):
            if name in outputs:
                from_dsp[r] = outputs.index(name)
            elif np.any(system.Fy[rows[r]]) or np.any(system.Gy[rows[r]]) or \
                    np.any(system.Cy[rows[r], first:last]):
                raise ExportError(f"output {name!r} comes from the DSP but the compiled DSP "
                                  "does not deliver it")
        self._from_dsp = from_dsp
        self._n_out = len(outputs)
        self._excite = np.array([system.inputs.index(n) for n in extra], dtype=np.int64)
        self._dac = np.array([outputs.index(n) for n in manifest["dac"]], dtype=np.int64)
        self._address = ctypes.cast(dsp.step, ctypes.c_void_p).value

    def initial_state(self, lure_state: np.ndarray) -> np.ndarray:
        """This runner's state from a Lur'e state of ``system`` (its DSP part zero: the
        C code starts from ``mesg_reset``)."""
        lure_state = np.asarray(lure_state, dtype=np.float64)
        first, last = self.system.dsp_span
        if np.any(lure_state[first:last] != 0.0):
            raise ConfigurationError("the compiled DSP starts from reset; the initial state "
                                     "has non-zero DSP states")
        cstate = np.zeros(self.state_words)
        self.dsp.library.mesg_host_reset(cstate.ctypes.data)
        return np.concatenate([lure_state[self._keep], cstate])

    def run(self, w: np.ndarray, x0: np.ndarray | None = None,
            final_state: np.ndarray | None = None
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Like :func:`mesg.digital.engine.run` for a batch of one (shapes (1, ...))."""
        w = np.ascontiguousarray(w, dtype=np.float64)
        if w.ndim != 3 or w.shape[0] != 1 or w.shape[2] != self.n_w:
            raise ConfigurationError(f"inputs have shape {w.shape}, expected (1, steps, "
                                     f"{self.n_w})")
        if x0 is None:
            x0 = self.initial_state(np.zeros(self.system.A.shape[0]))[None]
        x0 = np.ascontiguousarray(x0, dtype=np.float64)
        if x0.shape != (1, self.n_x):
            raise ConfigurationError(f"x0 has shape {x0.shape}, expected (1, {self.n_x})")
        steps = w.shape[1]
        y = np.empty((1, steps, self.n_y))
        saturated = np.empty((1, steps), dtype=np.bool_)
        xf = np.empty((1, self.n_x)) if final_state is None else final_state
        if xf.shape != (1, self.n_x) or xf.dtype != np.float64:
            raise ConfigurationError(f"final_state must be float64 of shape (1, {self.n_x})")
        if self.system.dac_step > 0:
            raise ConfigurationError("the compiled DSP runs its own DAC word; a loop built "
                                     "with DigitalOptions.dac_bits has a second quantiser "
                                     "it does not model: build it without dac_bits")
        na = self.n_analog
        s = self.system
        xa_f, cs_f = np.empty(na), np.empty(self.state_words)
        lost = _simulate(self._address, self._A, self._E, self._Bs, self._Cq, self._Dq,
                         self._Cy, self._Dy, self._from_dsp, self._n_out, self._excite,
                         self._dac, s.adc_step, s.adc_limit, x0[0, :na].copy(),
                         x0[0, na:].copy(), w[0], y[0], saturated[0], xa_f, cs_f)
        xf[0, :na], xf[0, na:] = xa_f, cs_f
        return y, saturated, np.array([lost], dtype=np.int64)


#: The loop facts of an export's manifest that fix the DSP's blocks: they must be the
#: swept loop's (the plant, the parameters and the formulation may differ).
_CONTROLLER_FACTS = (("configuration", "loop configuration"), ("inner", "inner decoupler"),
                     ("outer", "outer decoupler"), ("outer_damping", "outer damping"),
                     ("stiffness_comp", "stiffness-compensation ratio"))


def controller_options(loop: Loop, manifest: dict, options: DigitalOptions | None = None,
                       *, where: str = "the compiled DSP") -> DigitalOptions:
    """The DSP options of the model of a compiled DSP (an export's manifest) in ``loop``:
    ``options`` with the export's discretisation (the compiled code fixes it).

    Parameters
    ----------
    loop : Loop
        The loop swept.
    manifest : dict
        The export's manifest (:func:`mesg.dsp.compiled.read_manifest`).
    options : DigitalOptions, optional
        The analog side's options (ADC, noise); their method must be the export's, and
        their prewarp frequency, when given, too. None: the export's, ideal ADC.
    where : str
        How messages name the compiled DSP.

    Returns
    -------
    DigitalOptions
        ``options`` with the export's method and prewarp frequency.

    Raises
    ------
    ExportError
        The export was made for another loop configuration (or inner or outer decoupler,
        outer damping, or stiffness-compensation ratio), from another nominal parameter
        set (the model beside it would then be another DSP), with another
        discretisation, or its DSP reads or writes other signals than the swept loop's.
        (Another sample rate or DAC limit is refused by :meth:`CompiledDsp.runner`.)
    """
    from mesg.digital.model import Method
    from mesg.dsp.network import dsp_network
    from mesg.loop.frf import loop_metadata

    facts = manifest.get("loop")
    if not isinstance(facts, dict) or "configuration" not in facts:
        raise ExportError(f"{where}: its manifest does not say which loop it was exported "
                          "for (no loop configuration); export it again with mesg export")
    swept = {**loop_metadata(loop), **outer_facts(loop)}
    for key, what in _CONTROLLER_FACTS:
        theirs, ours = facts.get(key), swept.get(key)
        numbers = all(isinstance(v, int | float) and not isinstance(v, bool)
                      for v in (theirs, ours))
        same = math.isclose(theirs, ours, rel_tol=1e-12) if numbers else theirs == ours
        if same:
            continue
        if key == "configuration":
            raise ExportError(f"{where} is the DSP of the {theirs} loop (its manifest's loop "
                              f"configuration), the loop swept is the {ours} loop: export "
                              f"the DSP of the {ours} loop (mesg export --loop {ours})")
        raise ExportError(f"{where} was exported with {what} {theirs}, the "
                          f"{loop.options.configuration.value} loop swept has {ours}: "
                          "export the DSP of the loop swept, or sweep the loop it was "
                          "exported for")
    fs = loop.plant.electronics.sample_rate_hz
    theirs_fs = float(manifest.get("sample_rate_hz", math.nan))
    if not math.isclose(fs, theirs_fs, rel_tol=1e-12):
        raise ExportError(f"{where} runs at {theirs_fs:g} Hz, the loop samples at {fs:g} Hz")
    difference = _first_difference(manifest.get("parameters"), loop.nominal.to_mapping())
    if difference is not None:
        raise ExportError(f"{where} was built from another nominal parameter set "
                          f"({difference}); give the set it was exported from as --nominal "
                          "(an empty TOML file is Table 1)")
    try:
        method = Method(manifest.get("method"))
        prewarp = float(manifest["prewarp_hz"])
    except (KeyError, TypeError, ValueError):
        raise ExportError(f"{where}: its manifest has no valid method and prewarp_hz; "
                          "export it again with mesg export") from None
    if options is None:
        options = DigitalOptions(method=method)
    elif options.method is not method:
        raise ExportError(f"{where} fixes its discretisation: method {method.value}, "
                          f"options ask for {options.method.value}")
    elif options.prewarp_hz is not None and not math.isclose(options.prewarp_hz, prewarp,
                                                             rel_tol=1e-12):
        raise ExportError(f"{where} fixes its discretisation: prewarp {prewarp:g} Hz, "
                          f"options ask for {options.prewarp_hz:g} Hz")
    model = replace(options, prewarp_hz=prewarp)
    network = dsp_network(loop, model)
    for key, ours in (("inputs", network.inputs), ("adc", network.adc),
                      ("outputs", network.outputs), ("dac", network.dac)):
        theirs = tuple(manifest.get(key, ()))
        if theirs != tuple(ours):
            raise ExportError(f"{where}'s {key} are {', '.join(theirs) or 'none'}; the DSP "
                              f"of the loop swept has {', '.join(ours) or 'none'}")
    return model


def controller_facts(controller: CompiledDsp) -> dict:
    """What the FRF metadata says of a compiled controller."""
    manifest = controller.manifest
    facts = manifest.get("loop", {})
    return {"kind": "compiled C", "precision": manifest["precision"],
            "folder": str(controller.folder), "structure": facts.get("structure"),
            "method": facts.get("method", manifest.get("method")),
            "prewarp_hz": manifest.get("prewarp_hz"),
            "configuration": facts.get("configuration"),
            "generator": manifest.get("generator")}


def outer_facts(loop: Loop) -> dict:
    """The outer decoupler's damping, for a loop that has one (what the manifest records
    beside :func:`mesg.loop.frf.loop_metadata`)."""
    return ({"outer_damping": loop.options.outer_damping}
            if loop.options.configuration.has_outer else {})


def _first_difference(theirs, ours, where: str = "") -> str | None:
    """The first key where two parameter mappings differ (numbers to 1e-12), or None."""
    if isinstance(theirs, dict) and isinstance(ours, dict):
        for key in sorted(set(theirs) | set(ours)):
            found = _first_difference(theirs.get(key), ours.get(key), f"{where}.{key}".lstrip("."))
            if found is not None:
                return found
        return None
    if isinstance(theirs, list | tuple) and isinstance(ours, list | tuple) \
            and len(theirs) == len(ours):
        for a, b in zip(theirs, ours, strict=True):
            if _first_difference(a, b, where) is not None:
                return f"{where}: {theirs} against {ours}"
        return None
    numbers = all(isinstance(v, int | float) and not isinstance(v, bool) for v in (theirs, ours))
    if numbers and math.isclose(theirs, ours, rel_tol=1e-12, abs_tol=0.0):
        return None
    return None if theirs == ours else f"{where}: {theirs} against {ours}"
