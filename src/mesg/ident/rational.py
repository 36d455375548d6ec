"""A stable rational model of one measured frequency response: relaxed vector fitting.

The model, with real coefficients (real poles and complex-conjugate pairs)::

    H(s) = sum_k r_k / (s - p_k) + d + e s,        s = j 2 pi f,

is fitted to a complex FRF sampled on any frequency grid (log-spaced, non-uniform) by
relaxed vector fitting (B. Gustavsen, "Improving the pole relocating properties of
vector fitting", IEEE Trans. Power Delivery 21(3), 2006; the method of Gustavsen and
Semlyen 1999):

1. Start from complex pairs log-spaced across the band with damping 0.01 (the standard
   choice; one real pole at the band's geometric centre when the order is odd).
2. Pole relocation: with the current poles ``a_k``, solve the linear least-squares
   problem ``(sigma H)(s) ~ sigma(s) H(s)`` for ``sigma(s) = sum c_k/(s - a_k) + d_s`` and
   ``(sigma H)(s) = sum b_k/(s - a_k) + d + e s``, with the relaxation (non-triviality)
   constraint ``Re sum_i sigma(s_i) = M`` in place of ``d_s = 1``. The zeros of ``sigma``
   (the eigenvalues of ``A - b c^T / d_s`` in a real block-diagonal realisation) are the
   new poles. Poles in the right half plane are flipped into the left (``Re p -> -|Re p|``),
   so the model is always stable. Repeat until no pole moves by more than ``tolerance``
   relative to its modulus (the Hausdorff distance of the two sets), or ``max_iterations``.
3. Residues, ``d`` and ``e`` by a final weighted linear least squares on the last poles.

Frequencies are normalised by the band's geometric centre ``2 pi sqrt(f_min f_max)``
and every least-squares column is scaled to unit norm, for conditioning over decades.

Order selection (:func:`auto_fit`) fits the orders N = 1, 2, ... (each from the standard
starting poles) and keeps the smallest N whose weighted rms residual is within ``factor``
(default 2) of the best residual of the orders fitted. The search stops at the first order
whose residual reaches the target (the noise level when an uncertainty is given — a
weighted rms of 1 with weights 1/sigma — otherwise 1e-10 of the weighted data's rms, the
numerical floor), or when ``lookahead`` (default 4: two more pole pairs) orders above the
current choice have not beaten it by the factor, or at ``max_order`` (default 20, and at
most (M - 1)/2 for M points with d: no more real unknowns than complex points). An order
whose poles did not converge is not chosen while a converged one exists. The
justification: once the model has the poles the data support, further poles fit noise or
rounding, which lowers the residual by a few per cent (about sqrt(1 - P/2M) for P more
real unknowns), never by a factor of 2, while a missing pole or pair costs more than that;
the lookahead of two pairs lets a pair that resolves two poles only together (an odd order
between them may not help) still count.

Pure functions on arrays; :class:`RationalFit` is the frozen result.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from mesg.errors import ConfigurationError, MeasuredDataError
from mesg.response import check_frequency_axis, db

__all__ = ["DEFAULT_FACTOR", "DEFAULT_LOOKAHEAD", "DEFAULT_MAX_ORDER", "NUMERICAL_FLOOR",
           "RationalFit", "auto_fit", "data_order_cap", "evaluate_rational", "relative_weights",
           "resonances_between_points", "starting_poles",
           "vector_fit"]

#: Extra complex points a model of N poles needs beyond N (2N + 3 real unknowns in the
#: relocation against 2M + 1 real equations).
EXTRA_POINTS = 2
#: Default cap of :func:`auto_fit`.
DEFAULT_MAX_ORDER = 20
#: Default ``factor`` of :func:`auto_fit`: the chosen order's residual is within this
#: factor of the best one.
DEFAULT_FACTOR = 2.0
#: Default ``lookahead`` of :func:`auto_fit`: orders tried above the current choice (two
#: more pole pairs) before the search stops.
DEFAULT_LOOKAHEAD = 4
#: Without an uncertainty, the residual (relative to the weighted data's rms) that counts
#: as an exact fit.
NUMERICAL_FLOOR = 1e-10
#: Damping ratio of the starting pairs.
STARTING_DAMPING = 0.01
#: Bounds of the relaxed d_sigma: outside them it is fixed and the constraint dropped.
_D_SIGMA_LOW, _D_SIGMA_HIGH = 1e-8, 1e8


# --------------------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------------------

def _check_data(frequency_hz, response) -> tuple[np.ndarray, np.ndarray]:
    f = check_frequency_axis(frequency_hz, "frequency_hz", MeasuredDataError)
    try:
        h = np.asarray(response, dtype=complex)
    except (TypeError, ValueError):
        raise MeasuredDataError("response: expected complex numbers, one per "
                                "frequency") from None
    if h.shape != f.shape:
        raise MeasuredDataError(f"response: shape {h.shape} for {f.size} frequencies; "
                                f"expected shape ({f.size},)")
    bad = np.flatnonzero(~np.isfinite(h))
    if bad.size:
        i = int(bad[0])
        raise MeasuredDataError(f"response[{i}] = {h[i]!r} at {f[i]:g} Hz: every value "
                                "must be finite")
    zero = np.flatnonzero(h == 0)
    if zero.size:
        i = int(zero[0])
        raise MeasuredDataError(f"response[{i}] = 0 at {f[i]:g} Hz: the residual in dB "
                                "and relative to the data is undefined at an exact 0; "
                                "leave the point out")
    return f, h


def _check_order(order, points: int, name: str = "order") -> int:
    if isinstance(order, bool) or not isinstance(order, int | np.integer):
        raise ConfigurationError(f"{name} = {order!r}: expected a whole number of poles >= 1")
    if order < 1:
        raise ConfigurationError(f"{name} = {order}: expected a whole number of poles >= 1")
    if points < order + EXTRA_POINTS:
        raise MeasuredDataError(f"{points} frequency point{'s' * (points != 1)} for {name} "
                                f"{order}: a model "
                                f"with {order} poles needs at least {order + EXTRA_POINTS} "
                                "points; lower the order or give more points")
    return int(order)


def _check_weights(weights, points: int, name: str = "weights") -> np.ndarray:
    if weights is None:
        return np.ones(points)
    try:
        w = np.asarray(weights, dtype=float)
    except (TypeError, ValueError):
        raise ConfigurationError(f"{name}: expected real numbers > 0, one per "
                                 "frequency") from None
    if w.ndim == 0:
        w = np.full(points, float(w))
    if w.shape != (points,):
        raise ConfigurationError(f"{name}: shape {w.shape} for {points} frequencies; "
                                 f"expected ({points},)")
    bad = np.flatnonzero(~(np.isfinite(w) & (w > 0)))
    if bad.size:
        i = int(bad[0])
        raise ConfigurationError(f"{name}[{i}] = {float(w[i])!r}: expected a finite "
                                 "number > 0")
    return w


def _check_positive(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.number) or \
            not (math.isfinite(value) and value > 0):
        raise ConfigurationError(f"{name} = {value!r}: expected a finite number > 0")
    return float(value)


def _check_count(value, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ConfigurationError(f"{name} = {value!r}: expected a whole number >= 1")
    return int(value)


def relative_weights(response) -> np.ndarray:
    """Weights ``1/|H|``: a fit of the relative (complex) error, even over decades of
    magnitude.

    Raises
    ------
    MeasuredDataError
        A value is 0 or not finite.
    """
    h = np.asarray(response, dtype=complex)
    magnitude = np.abs(h)
    bad = np.flatnonzero(~(np.isfinite(magnitude) & (magnitude > 0)))
    if bad.size:
        i = int(bad[0])
        raise MeasuredDataError(f"response[{i}] = {h.flat[i]!r}: relative weights need "
                                "finite, nonzero values")
    return 1.0 / magnitude


# --------------------------------------------------------------------------------------
# Poles: real block form, starting set, stabilisation
# --------------------------------------------------------------------------------------

def starting_poles(order: int, f_min_hz: float, f_max_hz: float,
                   damping: float = STARTING_DAMPING) -> np.ndarray:
    """The standard starting poles of vector fitting, rad/s.

    Parameters
    ----------
    order : int
        Number of poles (>= 1).
    f_min_hz, f_max_hz : float
        The band (> 0, ``f_min_hz <= f_max_hz``).
    damping : float
        Damping ratio of each pair (``Re p = -damping |Im p|``).

    Returns
    -------
    ndarray of complex, shape (order,)
        ``order // 2`` pairs with imaginary parts log-spaced over the band (each pair as
        p, conj(p)), then one real pole at ``-2 pi sqrt(f_min f_max)`` when ``order`` is odd.
    """
    order = _check_count(order, "order")
    lo, hi = _check_positive(f_min_hz, "f_min_hz"), _check_positive(f_max_hz, "f_max_hz")
    if hi < lo:
        raise ConfigurationError(f"f_max_hz = {hi!r} is below f_min_hz = {lo!r}")
    beta = 2 * np.pi * np.geomspace(lo, hi, order // 2)
    upper = -damping * beta + 1j * beta
    poles = np.column_stack([upper, upper.conj()]).ravel()
    if order % 2:
        poles = np.append(poles, -2 * np.pi * math.sqrt(lo * hi) + 0j)
    return poles


def _split(poles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(real poles, the upper member of each pair) of a conjugate-closed set."""
    poles = np.asarray(poles, dtype=complex)
    real = poles[poles.imag == 0].real
    upper = poles[poles.imag > 0]
    lower = poles[poles.imag < 0]
    if lower.size != upper.size or not np.allclose(np.sort_complex(upper),
                                                   np.sort_complex(lower.conj()),
                                                   rtol=1e-12, atol=0):
        raise ConfigurationError("poles: complex poles must come in conjugate pairs "
                                 "(real coefficients)")
    return real, np.sort_complex(upper)


def _stabilise(real: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Flip poles of the right half plane (and the imaginary axis) into the left."""
    real = -np.abs(real)
    real[real == 0] = -1e-9  # normalised units: far below any band of interest
    re = -np.abs(upper.real)
    re = np.where(re == 0, -1e-9 * np.abs(upper), re)
    return real, re + 1j * upper.imag


def _basis(s: np.ndarray, real: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """The real-coefficient partial fractions at ``s``, shape (M, N): 1/(s - a) per real
    pole; 1/(s - a) + 1/(s - a*) and j/(s - a) - j/(s - a*) per pair."""
    columns = [1.0 / (s[:, None] - real[None, :])]
    if upper.size:
        g = 1.0 / (s[:, None] - upper[None, :])
        gc = 1.0 / (s[:, None] - upper.conj()[None, :])
        pair = np.empty((s.size, 2 * upper.size), dtype=complex)
        pair[:, 0::2] = g + gc
        pair[:, 1::2] = 1j * g - 1j * gc
        columns.append(pair)
    return np.hstack(columns)


def _block_realisation(real: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(A, b) real: sum c_k phi_k(s) = c^T (sI - A)^-1 b for the basis of :func:`_basis`."""
    n = real.size + 2 * upper.size
    a = np.zeros((n, n))
    b = np.zeros(n)
    k = real.size
    a[np.arange(k), np.arange(k)] = real
    b[:k] = 1.0
    for i, p in enumerate(upper):
        j = k + 2 * i
        a[j:j + 2, j:j + 2] = [[p.real, p.imag], [-p.imag, p.real]]
        b[j] = 2.0
    return a, b


def _classify(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues of a real matrix as (real, upper members of pairs)."""
    upper = values[values.imag > 0]
    lower = values[values.imag < 0]
    if upper.size != lower.size:  # not from LAPACK's real routine: pair them by tolerance
        tol = 1e-12 * np.abs(values)
        upper = values[values.imag > tol]
        real = values[np.abs(values.imag) <= tol].real
        return real, upper
    return values[values.imag == 0].real, upper


# --------------------------------------------------------------------------------------
# Least squares
# --------------------------------------------------------------------------------------

def _solve(a: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Least squares with every column scaled to unit norm."""
    norms = np.linalg.norm(a, axis=0)
    norms[norms == 0] = 1.0
    x = np.linalg.lstsq(a / norms, rhs, rcond=None)[0]
    return x / norms


def _stack(rows: np.ndarray) -> np.ndarray:
    """Real and imaginary parts one above the other (rows of a real system)."""
    return np.concatenate([rows.real, rows.imag], axis=0)


def _fixed_columns(s: np.ndarray, constant: bool, proportional: bool) -> list[np.ndarray]:
    columns = []
    if constant:
        columns.append(np.ones((s.size, 1), dtype=complex))
    if proportional:
        columns.append(s[:, None])
    return columns


def _relocate(s, h, w, real, upper, constant, proportional):
    """One relaxed pole relocation: the zeros of sigma, stabilised."""
    phi = _basis(s, real, upper)
    n = phi.shape[1]
    left = np.hstack([phi, *_fixed_columns(s, constant, proportional)])
    sigma = np.hstack([phi, np.ones((s.size, 1))])
    system = _stack(w[:, None] * np.hstack([left, -h[:, None] * sigma]))
    m = s.size
    scale = np.linalg.norm(w * h) / m
    row = np.zeros(system.shape[1])
    row[left.shape[1]:] = scale * np.append(phi.real.sum(axis=0), m)
    rhs = np.zeros(system.shape[0] + 1)
    rhs[-1] = scale * m
    x = _solve(np.vstack([system, row]), rhs)
    d_sigma = x[-1]
    if not _D_SIGMA_LOW <= abs(d_sigma) <= _D_SIGMA_HIGH:
        # the relaxed d_sigma degenerates: fix it (Gustavsen 2006) and drop the constraint
        d_sigma = math.copysign(_D_SIGMA_LOW if abs(d_sigma) < _D_SIGMA_LOW else _D_SIGMA_HIGH,
                                d_sigma if d_sigma != 0 else 1.0)
        x = _solve(system[:, :-1], -system[:, -1] * d_sigma)
    c_sigma = x[left.shape[1]:left.shape[1] + n]
    a, b = _block_realisation(real, upper)
    zeros = np.linalg.eigvals(a - np.outer(b, c_sigma) / d_sigma)
    return _stabilise(*_classify(zeros))


def _residues(s, h, w, real, upper, constant, proportional):
    """Final linear least squares: (complex residues per pole in :func:`_full` order, d, e)."""
    phi = _basis(s, real, upper)
    columns = np.hstack([phi, *_fixed_columns(s, constant, proportional)])
    x = _solve(_stack(w[:, None] * columns), _stack(w * h))
    k, n = real.size, phi.shape[1]
    pairs = x[k:n:2] + 1j * x[k + 1:n:2]
    residues = np.concatenate([x[:k] + 0j, np.column_stack([pairs, pairs.conj()]).ravel()])
    rest = list(x[n:])
    d = rest.pop(0) if constant else 0.0
    e = rest.pop(0) if proportional else 0.0
    return residues, float(d), float(e)


def _full(real: np.ndarray, upper: np.ndarray) -> np.ndarray:
    return np.concatenate([real + 0j, np.column_stack([upper, upper.conj()]).ravel()])


def _pole_change(old: np.ndarray, new: np.ndarray) -> float:
    """How far the poles moved: the Hausdorff distance between the two sets, each
    distance relative to the modulus of the pole it is measured from."""
    if old.size != new.size:
        return math.inf
    gap = np.abs(new[:, None] - old[None, :])
    return float(max((gap.min(axis=1) / np.abs(new)).max(),
                     (gap.min(axis=0) / np.abs(old)).max()))


# --------------------------------------------------------------------------------------
# The model
# --------------------------------------------------------------------------------------

def evaluate_rational(poles, residues, d: float, e: float, frequency_hz) -> np.ndarray:
    """``sum r_k/(s - p_k) + d + e s`` at ``s = j 2 pi f``.

    Parameters
    ----------
    poles, residues : array_like of complex, shape (N,)
        Rad/s; every pair given by both members.
    d : float
    e : float
        Seconds.
    frequency_hz : array_like of float

    Returns
    -------
    ndarray of complex, the shape of ``frequency_hz``
    """
    f = np.asarray(frequency_hz, dtype=float)
    s = 2j * np.pi * f
    p = np.asarray(poles, dtype=complex)
    r = np.asarray(residues, dtype=complex)
    return (r / (s[..., None] - p)).sum(axis=-1) + d + e * s


def _statistics(f: np.ndarray, h: np.ndarray, model: np.ndarray) -> dict:
    ratio = model / h
    e_db, e_deg = db(ratio), np.degrees(np.angle(ratio))
    relative = np.abs(model - h) / np.abs(h)
    worst = int(np.argmax(relative))
    return {"rms_db": float(np.sqrt(np.mean(e_db ** 2))), "max_db": float(np.abs(e_db).max()),
            "rms_deg": float(np.sqrt(np.mean(e_deg ** 2))),
            "max_deg": float(np.abs(e_deg).max()),
            "rms_relative": float(np.sqrt(np.mean(relative ** 2))),
            "max_relative": float(relative[worst]), "worst_hz": float(f[worst])}


@dataclass(frozen=True, eq=False)
class RationalFit:
    """A stable rational model ``H(s) = sum r_k/(s - p_k) + d + e s`` and its fit.

    Attributes
    ----------
    poles, residues : ndarray of complex, shape (order,)
        Rad/s; real poles first, then each pair as p, conj(p) (Im p > 0), by frequency.
    d : float
        Constant term (0 when not fitted).
    e : float
        Proportional term, seconds (0 when not fitted).
    order : int
        Number of poles.
    iterations : int
        Pole relocations done.
    converged : bool
        The poles stopped moving (relative change below the tolerance).
    weighted_rms : float
        ``sqrt(mean |w (model - H)|^2)``, the criterion fitted.
    rms_db, max_db, rms_deg, max_deg : float
        Magnitude (dB) and phase (degrees) of model/data over the points fitted.
    rms_relative, max_relative : float
        ``|model - H| / |H|``.
    worst_hz : float
        Where the relative error is largest.
    f_min_hz, f_max_hz : float
        The band fitted.
    points : int
    order_rule : str
        How the order was chosen.
    candidates : tuple of (int, float)
        :func:`auto_fit`: each order fitted and its weighted rms residual.
    between_points : tuple of (float, float, float, float)
        Resonances the data do not resolve (:func:`resonances_between_points`): per
        pole pair (frequency Hz, damping ratio, half-power width Hz, gap Hz between the
        measured points around it).
    """

    poles: np.ndarray
    residues: np.ndarray
    d: float
    e: float
    order: int
    iterations: int
    converged: bool
    weighted_rms: float
    rms_db: float
    max_db: float
    rms_deg: float
    max_deg: float
    rms_relative: float
    max_relative: float
    worst_hz: float
    f_min_hz: float
    f_max_hz: float
    points: int
    order_rule: str = "given"
    candidates: tuple[tuple[int, float], ...] = field(default=())
    between_points: tuple[tuple[float, float, float, float], ...] = field(default=())

    @property
    def stable(self) -> bool:
        """Every pole strictly in the left half plane."""
        return bool(np.all(self.poles.real < 0))

    @property
    def pole_frequency_hz(self) -> np.ndarray:
        """``|p| / 2 pi`` per pole."""
        return np.abs(self.poles) / (2 * np.pi)

    @property
    def damping_ratio(self) -> np.ndarray:
        """``-Re p / |p|`` per pole (1 for a real pole in the left half plane)."""
        return -self.poles.real / np.abs(self.poles)

    def evaluate(self, frequency_hz) -> np.ndarray:
        """The model at ``frequency_hz`` (Hz), complex, the shape of the input."""
        return evaluate_rational(self.poles, self.residues, self.d, self.e, frequency_hz)

    def to_state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """A real realisation ``(A, B, C, D)`` (block diagonal A, rad/s).

        Raises
        ------
        ConfigurationError
            The model has a proportional term ``e s`` (improper: no state-space form).
        """
        if self.e != 0:
            raise ConfigurationError(f"the model has a proportional term e = {self.e:g} s "
                                     "(improper): no state-space form; use to_zpk()")
        real, upper = self.poles[self.poles.imag == 0].real, self.poles[self.poles.imag > 0]
        a, b = _block_realisation(real, upper)
        r_real = self.residues[self.poles.imag == 0].real
        r_upper = self.residues[self.poles.imag > 0]
        c = np.concatenate([r_real, np.column_stack([r_upper.real, r_upper.imag]).ravel()])
        return a, b[:, None], c[None, :], np.array([[self.d]])

    def to_zpk(self) -> tuple[np.ndarray, np.ndarray, float]:
        """``(zeros, poles, gain)``: ``H(s) = gain prod(s - z) / prod(s - p)``, rad/s.

        The zeros are the finite generalised eigenvalues of the system pencil of a real
        (descriptor, when ``e != 0``) realisation, computed in band-normalised units; the
        gain matches the model at the band's geometric centre.
        """
        from scipy.linalg import eig

        w0 = 2 * np.pi * math.sqrt(self.f_min_hz * self.f_max_hz)
        poles_n, residues_n = self.poles / w0, self.residues / w0
        real, upper = poles_n[poles_n.imag == 0].real, poles_n[poles_n.imag > 0]
        a, b = _block_realisation(real, upper)
        r_upper = residues_n[poles_n.imag > 0]
        c = np.concatenate([residues_n[poles_n.imag == 0].real,
                            np.column_stack([r_upper.real, r_upper.imag]).ravel()])
        n = a.shape[0]
        big_e = np.eye(n)
        if self.e != 0:  # two descriptor states: xi1 = u, xi2 = s xi1, y += e w0 xi2
            a = np.block([[a, np.zeros((n, 2))], [np.zeros((2, n)), np.eye(2)]])
            big_e = np.block([[big_e, np.zeros((n, 2))],
                              [np.zeros((2, n)), np.array([[0.0, 0.0], [1.0, 0.0]])]])
            b = np.append(b, [-1.0, 0.0])
            c = np.append(c, [0.0, self.e * w0])
            n += 2
        pencil = np.block([[a, b[:, None]], [c[None, :], np.array([[self.d]])]])
        mass = np.zeros((n + 1, n + 1))
        mass[:n, :n] = big_e
        alpha, beta = eig(pencil, mass, right=False, homogeneous_eigvals=True)
        finite = np.abs(beta) > 1e-9 * np.abs(alpha)
        zeros = alpha[finite] / beta[finite]
        s0 = 1j * w0
        h0 = self.evaluate(w0 / (2 * np.pi))
        gain = h0 * np.prod(s0 - self.poles) / np.prod(s0 - zeros * w0)
        return zeros * w0, self.poles.copy(), float(gain.real)

    def to_dict(self) -> dict:
        """A JSON-ready record: poles and residues as [re, im] (rad/s), d, e, the pole
        frequencies (Hz) and damping ratios, the residuals, the band."""
        pair = [[float(v.real), float(v.imag)] for v in self.poles]
        return {"model": "H(s) = sum r_k/(s - p_k) + d + e s, s = j 2 pi f (rad/s)",
                "order": self.order, "order_rule": self.order_rule,
                "poles_rad_s": pair,
                "residues_rad_s": [[float(v.real), float(v.imag)] for v in self.residues],
                "d": self.d, "e_s": self.e,
                "pole_frequency_hz": self.pole_frequency_hz.tolist(),
                "damping_ratio": self.damping_ratio.tolist(), "stable": self.stable,
                "iterations": self.iterations, "converged": self.converged,
                "residual": {"weighted_rms": self.weighted_rms, "rms_db": self.rms_db,
                             "max_db": self.max_db, "rms_deg": self.rms_deg,
                             "max_deg": self.max_deg, "rms_relative": self.rms_relative,
                             "max_relative": self.max_relative, "worst_hz": self.worst_hz},
                "band": {"f_min_hz": self.f_min_hz, "f_max_hz": self.f_max_hz,
                         "points": self.points},
                "candidates": [{"order": n, "weighted_rms": r} for n, r in self.candidates],
                "resonances_between_points": [
                    {"frequency_hz": fr, "damping_ratio": z, "width_hz": w, "gap_hz": g}
                    for fr, z, w, g in self.between_points]}


def _ordered(poles: np.ndarray, residues: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Real poles by modulus, then the pairs (p, conj p) by modulus."""
    is_real = poles.imag == 0
    idx_real = np.flatnonzero(is_real)[np.argsort(np.abs(poles[is_real]))]
    up = np.flatnonzero(poles.imag > 0)
    up = up[np.argsort(np.abs(poles[up]))]
    idx = list(idx_real)
    for i in up:  # each pair is stored (p, conj p) by _full
        idx += [int(i), int(i) + 1]
    idx = np.asarray(idx, dtype=int)
    return poles[idx], residues[idx]


def vector_fit(frequency_hz, response, order: int, *, weights=None, constant: bool = True,
               proportional: bool = False, initial_poles=None, max_iterations: int = 100,
               tolerance: float = 1e-10) -> RationalFit:
    """Fit a stable rational model of ``order`` poles by relaxed vector fitting.

    Parameters
    ----------
    frequency_hz : array_like of float, shape (M,)
        Strictly increasing, > 0 (any spacing).
    response : array_like of complex, shape (M,)
        Finite and nonzero.
    order : int
        Number of poles N (>= 1); needs M >= N + 2.
    weights : array_like of float, shape (M,), optional
        Weights of the complex residual (e.g. :func:`relative_weights`, or 1/sigma for a
        measurement uncertainty sigma); default uniform.
    constant, proportional : bool
        Fit the constant d (default) and the proportional term e s (default not).
    initial_poles : array_like of complex, shape (N,), optional
        Starting poles, rad/s, conjugate-closed (default :func:`starting_poles`). Poles in
        the right half plane are flipped before the first relocation.
    max_iterations : int
        Cap on the pole relocations.
    tolerance : float
        Converged when no pole moves by more than this, relative to its modulus.

    Returns
    -------
    RationalFit

    Raises
    ------
    MeasuredDataError
        Bad frequencies or response, or fewer than N + 2 points.
    ConfigurationError
        A bad order, weight or setting.
    """
    f, h = _check_data(frequency_hz, response)
    order = _check_order(order, f.size)
    w = _check_weights(weights, f.size)
    max_iterations = _check_count(max_iterations, "max_iterations")
    tolerance = _check_positive(tolerance, "tolerance")
    w0 = 2 * np.pi * math.sqrt(f[0] * f[-1])
    if initial_poles is None:
        start = starting_poles(order, f[0], f[-1])
    else:
        try:
            start = np.asarray(initial_poles, dtype=complex).ravel()
        except (TypeError, ValueError):
            raise ConfigurationError("initial_poles: expected complex numbers") from None
        if start.size != order or not np.all(np.isfinite(start)):
            raise ConfigurationError(f"initial_poles: {start.size} values for order {order}; "
                                     f"expected {order} finite poles (rad/s)")
    real, upper = _stabilise(*_split(start / w0))
    s = 1j * f / (w0 / (2 * np.pi))
    converged, iterations = False, 0
    current = _full(real, upper)
    for iterations in range(1, max_iterations + 1):  # noqa: B007 - reported below
        real, upper = _relocate(s, h, w, real, upper, constant, proportional)
        moved = _full(real, upper)
        change = _pole_change(current, moved)
        current = moved
        if change < tolerance:
            converged = True
            break
    residues, d, e = _residues(s, h, w, real, upper, constant, proportional)
    poles, residues = _ordered(current * w0, residues * w0)
    model = evaluate_rational(poles, residues, d, e / w0, f)
    return RationalFit(poles=poles, residues=residues, d=d, e=e / w0, order=order,
                       iterations=iterations, converged=converged,
                       weighted_rms=float(np.sqrt(np.mean(np.abs(w * (model - h)) ** 2))),
                       **_statistics(f, h, model), f_min_hz=float(f[0]),
                       f_max_hz=float(f[-1]), points=int(f.size),
                       between_points=resonances_between_points(poles, f))


def resonances_between_points(poles, frequency_hz) -> tuple[tuple[float, float, float,
                                                                       float], ...]:
    """The pole pairs whose resonance falls between the measured frequencies.

    A pair at f_p with damping ratio zeta has a half-power width of about 2 zeta f_p;
    where that is under half the gap between the two measured frequencies around f_p,
    no point sits on the resonance, and its height and damping are the model's guess,
    not the data's. Pairs outside the measured band are not judged (the band's edges
    say nothing of them either way).

    Returns
    -------
    tuple of (frequency Hz, damping ratio, width Hz, gap Hz), by frequency
    """
    p = np.asarray(poles, dtype=complex)
    f = np.sort(np.asarray(frequency_hz, dtype=float))
    found = []
    for pole in p[p.imag > 0]:
        f_p = abs(pole) / (2 * np.pi)
        if not f[0] < f_p < f[-1]:
            continue
        i = int(np.searchsorted(f, f_p))
        gap = float(f[i] - f[i - 1])
        damping = float(-pole.real / abs(pole))
        width = 2 * damping * f_p
        if width < 0.5 * gap:
            found.append((float(f_p), damping, float(width), gap))
    return tuple(sorted(found))


def _choice(fits: list[RationalFit], target: float, factor: float) -> RationalFit:
    """The smallest order fitted whose residual is at most max(target, factor * best),
    among the orders whose pole relocation converged (all of them if none did): a model
    whose poles still move is not a fit of its order."""
    pool = [fit for fit in fits if fit.converged] or fits
    bound = max(target, factor * min(fit.weighted_rms for fit in pool))
    return next(fit for fit in pool if fit.weighted_rms <= bound)


def data_order_cap(points: int, constant: bool = True, proportional: bool = False) -> int:
    """The largest order :func:`auto_fit` tries on ``points`` complex values: a model
    of N poles has 2N real unknowns (poles and residues) plus d and e; at most as many
    as the complex points, i.e. at least two real data per unknown."""
    return (points - int(constant) - int(proportional)) // 2


def auto_fit(frequency_hz, response, *, max_order: int = DEFAULT_MAX_ORDER, weights=None,
             sigma=None, factor: float = DEFAULT_FACTOR, floor: float = NUMERICAL_FLOOR,
             lookahead: int = DEFAULT_LOOKAHEAD, constant: bool = True,
             proportional: bool = False, max_iterations: int = 100,
             tolerance: float = 1e-10) -> RationalFit:
    """Vector fitting with the order chosen from the data (the rule of the module
    docstring).

    Orders N = 1, 2, ... are fitted (:func:`vector_fit`); the result is the smallest N
    fitted whose weighted rms residual is at most ``max(target, factor * best)``. The
    search stops when a residual reaches the target (1 with ``sigma``: the noise level;
    else ``floor`` times the weighted data's rms), when ``lookahead`` orders above the
    current choice have not improved on it by ``factor``, or at ``max_order`` (or
    :func:`data_order_cap`). Orders whose poles did not converge are not chosen while
    a converged one exists.

    Parameters
    ----------
    frequency_hz, response : array_like
        As :func:`vector_fit`.
    max_order : int
        Largest order tried.
    weights : array_like, optional
        As :func:`vector_fit` (not with ``sigma``).
    sigma : array_like of float, shape (M,), optional
        The standard deviation of each complex measured value (absolute): weights
        1/sigma, and the search stops at the noise level.
    factor : float
        > 1: how close to the best residual the chosen order must come.
    floor : float
        Without ``sigma``: the relative residual counted as exact.
    lookahead : int
        Orders tried above the current choice before giving up on a better one.
    constant, proportional, max_iterations, tolerance
        As :func:`vector_fit`.

    Returns
    -------
    RationalFit
        With ``order_rule`` stating the choice and ``candidates`` every order tried.
    """
    f, h = _check_data(frequency_hz, response)
    max_order = _check_count(max_order, "max_order")
    factor = _check_positive(factor, "factor")
    if factor <= 1:
        raise ConfigurationError(f"factor = {factor!r}: expected a number > 1")
    floor = _check_positive(floor, "floor")
    lookahead = _check_count(lookahead, "lookahead")
    if sigma is not None and weights is not None:
        raise ConfigurationError("weights and sigma: give one (sigma sets weights 1/sigma)")
    if sigma is not None:
        w = 1.0 / _check_weights(sigma, f.size, "sigma")
        target, why = 1.0, "the noise level (weighted rms 1 with weights 1/sigma)"
    else:
        w = _check_weights(weights, f.size)
        target = floor * float(np.sqrt(np.mean(np.abs(w * h) ** 2)))
        why = f"the numerical floor ({floor:g} of the weighted data's rms)"
    data_cap = min(f.size - EXTRA_POINTS, data_order_cap(f.size, constant, proportional))
    cap = min(max_order, data_cap)
    if cap < 1:
        _check_order(1, f.size)
        raise MeasuredDataError(f"{f.size} frequency points: too few for a model with "
                                "both poles and residues fitted (at least two real data "
                                "per unknown); give more points")
    fits: list[RationalFit] = []
    stop = ""
    for n in range(1, cap + 1):
        fits.append(vector_fit(f, h, n, weights=w, constant=constant,
                               proportional=proportional, max_iterations=max_iterations,
                               tolerance=tolerance))
        chosen = _choice(fits, target, factor)
        if fits[-1].converged and fits[-1].weighted_rms <= target:
            stop = f"order {n} reached {why}"
            break
        if n >= chosen.order + lookahead:
            stop = (f"{lookahead} orders above {chosen.order} without a {factor:g}x "
                    "improvement on it")
            break
    else:
        stop = f"order {cap} is the cap" + (
            f" (max_order {max_order} above what {f.size} points determine: 2N + "
            f"{int(constant) + int(proportional)} real unknowns at most {f.size})"
            if cap < max_order else "")
    best = min([fit for fit in fits if fit.converged] or fits,
               key=lambda fit: fit.weighted_rms)  # the pool _choice picks from
    chosen = _choice(fits, target, factor)
    how = (f"the smallest order at {why}" if chosen.weighted_rms <= target else
           f"the smallest order within {factor:g}x of the best weighted rms residual "
           f"({best.weighted_rms:.3g} at order {best.order})")
    unconverged = [fit.order for fit in fits if not fit.converged]
    if unconverged and chosen.converged:
        how += (f"; order{'s' * (len(unconverged) > 1)} "
                f"{', '.join(map(str, unconverged))} left out: the poles did not converge")
    rule = f"auto: {how}; orders 1-{fits[-1].order} tried, stopped as {stop}"
    candidates = tuple((fit.order, fit.weighted_rms) for fit in fits)
    return replace(chosen, order_rule=rule, candidates=candidates)
