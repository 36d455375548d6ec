"""How far an implementation of the DSP can be from the model, through the closed loop.

An implementation (float32, Q31, Q15...) differs from the exact DSP in two ways:

* **coefficient quantisation**: it runs the network with the coefficients it can store
  (:func:`mesg.dsp.arithmetic.quantized_network`). That is a linear system of its own;
  its closed loop driven by the same inputs gives the difference exactly
  (:func:`coefficient_error`), and its poles say whether quantisation destabilised a mode;
* **roundoff**: every row rounds its result, and the inputs are converted. Each is a
  bounded error e_r injected where the row's value is (|e_r| <= eps_r); through the
  closed loop it reaches an output as h_r * e_r, so

      |roundoff at output i| <= sum_r ||h_ir||_1 eps_r          (worst case, guaranteed)
      sigma_i^2 ~= sum_r ||h_ir||_2^2 var(e_r)                   (white-noise model)

  with h_ir the closed loop's impulse response from injection r to output i
  (:func:`roundoff_bound`). Fixed point: eps_r = half an LSB of the row plus 2^L per term
  truncated into the accumulator, var = LSB^2 / 12; floating point: eps_r = gamma_n
  sum_j |c_j| max|v_j| (n terms, gamma_n = n u / (1 - n u), the dot-product bound, with
  the largest |v_j| of the run the bound is for), var = eps_r^2 / 3.

The two add: |y_impl - y_exact| <= |coefficient error| + roundoff bound, sample by
sample, as long as no row saturates and the loop stays linear. A loop whose closed loop
is unstable has no bound; :func:`roundoff_bound` refuses it.

What ``mesg export`` reports (:func:`implementation_bound`) is the a-priori form, for
any case rate and excitation within the largest sinusoids without DAC saturation (the
envelope of :mod:`mesg.dsp.scaling`) and for constant rates up to the measuring range:
the coefficient part as the L1 norm of the difference between the exact and the
quantised closed loops, from those inputs to each output, times their amplitudes, or
the difference of their DC gains times the measuring range when larger; the roundoff
part as above, for a run of any length,
with floating point's eps taken at the row bounds (the envelope's edge). The analog side
is ideal there (no pick-off noise, no ADC quantiser of its own).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from mesg.digital.engine import pack, run
from mesg.digital.model import Y_NAMES, DigitalOptions
from mesg.dsp.arithmetic import Arithmetic, FixedDesign, quantized_network
from mesg.dsp.network import DspNetwork
from mesg.dsp.norms import impulse_norms
from mesg.dsp.scaling import closed_loop_system, rate_input
from mesg.errors import ConfigurationError
from mesg.loop.config import Loop


@dataclass(frozen=True)
class RoundoffBound:
    """Roundoff at each recorded output (:data:`Y_NAMES`).

    Attributes
    ----------
    worst_case : ndarray, shape (len(Y_NAMES),)
        Guaranteed bound on |roundoff error|, V.
    sigma : ndarray
        Its standard deviation under the white-noise model, V (at the end of a run of
        ``steps`` samples when given).
    sources : dict of str to float
        eps_r of every injection (rows and inputs).
    """

    worst_case: np.ndarray
    sigma: np.ndarray
    sources: Mapping[str, float]


def row_errors(network: DspNetwork, arith: Arithmetic, design: FixedDesign | None,
               peaks: Mapping[str, float] | None = None) -> tuple[dict[str, float],
                                                                   dict[str, float]]:
    """(eps_r, var_r) of every injection point: each input, then each row.

    Parameters
    ----------
    network : DspNetwork
        With the coefficients the implementation applies.
    arith : Arithmetic
    design : FixedDesign, optional
        Required for fixed point.
    peaks : mapping of str to float, optional
        The largest |value| of every input, node and state in the run the bound is for
        (required for floating point).
    """
    eps, var = {}, {}
    if not arith.floating:
        if design is None:
            raise ConfigurationError("row_errors: fixed point needs its FixedDesign")
        for name in network.inputs:
            eps[name] = design.input_lsb / 2.0
            var[name] = design.input_lsb**2 / 12.0
        for row in design.rows:
            eps[row.target] = row.error_bound()
            q = 2.0**row.exponent if row.output_shift > 0 else 0.0
            var[row.target] = (q**2 + row.truncated_terms * 4.0**row.accumulator_exponent) / 12.0
        return eps, var
    if peaks is None:
        raise ConfigurationError("row_errors: floating point needs the run's peak values")
    u = arith.unit_roundoff
    for name in network.inputs:  # double -> float conversion (exact for float64)
        eps[name] = 0.0 if arith.bits == 53 else u * peaks[name]
        var[name] = eps[name] ** 2 / 3.0
    for row in network.rows:
        n = len(row.sources)
        gamma = n * u / (1.0 - n * u)
        eps[row.target] = gamma * sum(abs(c) * peaks[s] for s, c in
                                      zip(row.sources, row.coefficients, strict=True))
        var[row.target] = eps[row.target] ** 2 / 3.0
    return eps, var


def roundoff_bound(loop: Loop, network: DspNetwork, eps: Mapping[str, float],
                   var: Mapping[str, float], steps: int | None = None,
                   options: DigitalOptions | None = None) -> RoundoffBound:
    """Roundoff through the closed loop to every recorded output (module docstring).

    Parameters
    ----------
    steps : int, optional
        The bound for a run of this many samples from rest (the error at sample k only
        holds what h[0..k] carried; a slow closed-loop mode has not built up in a short
        run). Without it, for a run of any length (the stationary noise).

    Raises
    ------
    ConfigurationError
        The closed digital loop with ``network`` is unstable: its roundoff grows without
        bound.
    """
    lure = closed_loop_system(loop, network, injections=True, options=options)
    lin = lure.linear()
    radius = float(np.max(np.abs(np.linalg.eigvals(lin.A))))
    if radius >= 1.0:
        raise ConfigurationError(f"the closed digital loop is unstable (largest |z| = "
                                 f"{radius:.6f}); its roundoff has no bound")
    names = [n for n in eps]
    cols = [lure.inputs.index(f"inject:{n}") for n in names]
    rows = [lure.outputs.index(n) for n in Y_NAMES]
    norms = impulse_norms(lin.A, lin.B[:, cols], lin.C[rows], lin.D[np.ix_(rows, cols)],
                          horizon=steps)
    e = np.array([eps[n] for n in names])
    v = np.array([var[n] for n in names])
    worst = norms.l1_horizon @ e
    sigma = np.sqrt((norms.l2_horizon**2) @ v)
    return RoundoffBound(worst, sigma, dict(eps))


@dataclass(frozen=True)
class ImplementationBound:
    """The reported bound of an implementation against the exact DSP, per recorded
    output (:data:`Y_NAMES`), V, for inputs within the envelope (module docstring).

    Attributes
    ----------
    coefficient : ndarray
        Largest |coefficient-quantisation error| for any case rate within
        ``rate_range`` and excitation within ``excite_range_v``.
    roundoff : RoundoffBound
    rate_range : float
        rad/s.
    excite_range_v : float
    measuring_range_rad_s : tuple of float
        The constant rates about x and y the coefficient part also covers, rad/s (nan:
        none).
    """

    coefficient: np.ndarray
    roundoff: RoundoffBound
    rate_range: float
    excite_range_v: float
    measuring_range_rad_s: tuple[float, float] = (float("nan"), float("nan"))

    @property
    def total(self) -> np.ndarray:
        """coefficient + guaranteed roundoff."""
        return self.coefficient + self.roundoff.worst_case


def _difference_norms(loop: Loop, exact: DspNetwork, quantized: DspNetwork,
                      options: DigitalOptions | None) -> tuple[np.ndarray, np.ndarray | None]:
    """L1 norms (outputs x [rate_x, rate_y, excite_x, excite_y]) of the closed loop with
    ``exact`` minus the closed loop with ``quantized``, and |G_exact(1) - G_quantized(1)|
    (outputs x [rate_x, rate_y]) of the two from a constant rate (None when either has a
    pole at z = 1)."""
    parts, dc = [], []
    for net in (exact, quantized):
        lure = closed_loop_system(loop, net, options=options)
        lin = lure.linear()
        rows = [lure.outputs.index(n) for n in Y_NAMES]
        names = [n for n in ("rate_x", "rate_y", "excite_x", "excite_y") if n in lure.inputs]
        columns = [rate_input(lin, n, lure.inputs) for n in names]
        parts.append((lin.A, np.column_stack([b for b, _ in columns]), lin.C[rows],
                      np.column_stack([d for _, d in columns])[rows]))
        A, B, C, D = parts[-1]
        eye = np.eye(A.shape[0])
        if names[:2] == ["rate_x", "rate_y"] and np.min(np.abs(np.linalg.eigvals(A) - 1.0)) >= 1e-9:
            dc.append(C @ np.linalg.solve(eye - A, B[:, :2]) + D[:, :2])
    (A1, B1, C1, D1), (A2, B2, C2, D2) = parts
    n1, n2 = A1.shape[0], A2.shape[0]
    A = np.zeros((n1 + n2, n1 + n2))
    A[:n1, :n1], A[n1:, n1:] = A1, A2
    norms = impulse_norms(A, np.vstack([B1, B2]), np.hstack([C1, -C2]), D1 - D2).l1
    return norms, (np.abs(dc[0] - dc[1]) if len(dc) == 2 else None)


def implementation_bound(loop: Loop, network: DspNetwork, arith: Arithmetic,
                         design: FixedDesign | None, bounds: Mapping[str, float],
                         rate_range: float, excite_range_v: float, input_range_v: float,
                         options: DigitalOptions | None = None,
                         measuring_range_rad_s: tuple[float, float] | None = None
                         ) -> ImplementationBound:
    """The a-priori bound ``mesg export`` reports (module docstring).

    Parameters
    ----------
    loop : Loop
    network : DspNetwork
        The exact network.
    arith : Arithmetic
    design : FixedDesign, optional
        Required for fixed point.
    bounds : mapping of str to float
        Every row's bound (:func:`mesg.dsp.scaling.row_bounds`): floating point's eps
        are taken there.
    rate_range, excite_range_v : float
        The envelope of the inputs.
    input_range_v : float
        The DSP inputs' bound.
    options : DigitalOptions, optional
    measuring_range_rad_s : tuple of float, optional
        The constant rates about x and y the bound also holds for (the measuring range,
        :attr:`mesg.dsp.scaling.Scaling.measuring_range_rad_s`): the coefficient part is
        then the larger of the envelope's and |G_exact(1) - G_quantized(1)| times them.
    """
    quantized = quantized_network(network, arith, design)
    norms, dc = _difference_norms(loop, network, quantized, options)
    feeds = np.array([rate_range, rate_range, excite_range_v, excite_range_v])[:norms.shape[1]]
    coefficient = norms @ feeds
    covered = (float("nan"), float("nan"))
    if (measuring_range_rad_s is not None and dc is not None
            and all(np.isfinite(measuring_range_rad_s))):
        coefficient = np.maximum(coefficient, dc @ np.asarray(measuring_range_rad_s))
        covered = (float(measuring_range_rad_s[0]), float(measuring_range_rad_s[1]))
    peaks = {**bounds, **dict.fromkeys(network.inputs, input_range_v)}
    eps, var = row_errors(quantized, arith, design, peaks)
    return ImplementationBound(coefficient, roundoff_bound(loop, quantized, eps, var,
                                                             options=options),
                               rate_range, excite_range_v, covered)


def coefficient_error(loop: Loop, exact: DspNetwork, quantized: DspNetwork, w: np.ndarray,
                      options: DigitalOptions | None = None
                      ) -> tuple[np.ndarray, np.ndarray, dict[str, float]]:
    """The closed loop run with the exact and with the quantised network.

    Parameters
    ----------
    w : ndarray, shape (steps, n_w)
        The loop's inputs (:data:`~mesg.digital.model.W_NAMES` layout).

    Returns
    -------
    (y_exact, y_quantized, peaks)
        Outputs :data:`Y_NAMES` per sample of both, and the largest |value| of every
        input, node and state of the quantised network's run (for :func:`row_errors`).
    """
    results = []
    for net in (exact, quantized):
        lure = closed_loop_system(loop, net, options=options)
        y, _, lost = run(pack([lure]), np.ascontiguousarray(w)[None])
        if lost[0] >= 0:
            raise ConfigurationError("the rotor was lost during the run; the error bounds "
                                     "hold for a loop that stays in range")
        results.append((y[0], lure))
    (y_exact, _), (y_quant, lure) = results
    peaks = {}
    for name in quantized.node_names:
        peaks[name] = float(np.max(np.abs(y_quant[:, lure.outputs.index(name)])))
    for name in quantized.states:
        peaks[name] = float(np.max(np.abs(y_quant[:, lure.outputs.index(f"state:{name}")])))
    for name in quantized.inputs:
        peaks[name] = float(np.max(np.abs(y_quant[:, lure.outputs.index(name)]))) \
            if name in lure.outputs else float(np.max(np.abs(w[:, lure.inputs.index(name)])))
    n = len(Y_NAMES)
    return y_exact[:, :n], y_quant[:, :n], peaks

