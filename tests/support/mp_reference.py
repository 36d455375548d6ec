"""An independent 50-digit reference for the loop's frequency responses.

Written from DESIGN §1 (the block equations), not from :mod:`mesg.loop.frf`: no mesg
kernel is called; only the parameters are read from a :class:`mesg.Loop` (true set
``loop.plant``, nominal set ``loop.nominal``, ``loop.design.controller`` and
``loop.options``). Every float parameter is converted to mpmath exactly, and the
frequency is turned into s = 2 pi i f with mpmath's pi.

Instead of eliminating signals by hand, the closed loop is solved as one sparse
linear system in all of the loop's internal signals, one block equation per row
(x/y pairs, 2x2 blocks)::

    e  - Ks theta                      = -phi_e       pick-off and excitation
    u  - Gc e                          = 0            controller (same on both axes)
    ud - D u                           = 0            inner decoupler (I when absent)
    Vd - Ka ud                         = 0            amplifier: the drive voltage
    Vc - Vd - k Ka Kc Ks theta         = 0            stiffness compensation
    (M - Kn) theta + Kv Vc             = N Omega      rotor + torquer (T = -Kv Vc + Kn theta)

then pos = Ks theta, drive = Vd, rate_out = O Vd (Vd when O is absent). True
parameters enter M, N, Ks, Ka, Kv, Kn; nominal ones enter D, O and Kc (the
controller is designed on the nominal set already).

The return ratio breaks the loop at the controller output: the same system with the
controller row replaced by an injected u_in, and L = -(Gc e)/u_in.

Blocks (anisotropic generalisations as documented in mesg's docstrings):

* M = [[a_x, b_x], [-b_y, a_y]], a_i = Je_i s^2 + C_i s, b_i = H s + lambda_i;
  rigid-body N = -[[Je_x s, H], [-H, Je_y s]]; paper N = -M/s.
* D = P^-1 (M + Delta I) diag(P/a) from the nominal set, P = diag(Kv Ka), Delta = 0
  for the seed's D ([[1, b/a], [-b/a, 1]]) and c_d s^2/(s + w_h) for the damped one
  when isotropic (seed Eq. 7).
* O paper = Kv^-1 B M^-1 Kv, B = off-diagonal part of M (seed Eq. 9 when isotropic);
  O rigid-body = Kv^-1 Hm N'^-1 Kv, N' = [[Je_x s + c, H], [-H, Je_y s + c]],
  Hm = [[0, H], [-H, 0]], c = zeta H / sqrt(1 - zeta^2).
* Kc_i = Kn_i / (Ks_i Kv_i Ka_i), nominal.
"""

from __future__ import annotations

import mpmath
import numpy as np

DPS = 50

# Row/column layout of the 12 unknowns.
_THETA, _E, _U, _UD, _VD, _VC = 0, 2, 4, 6, 8, 10
_N_UNKNOWNS = 12


def _mpf(x) -> mpmath.mpf:
    return mpmath.mpf(float(x))


def _mpc(z) -> mpmath.mpc:
    z = complex(z)
    return mpmath.mpc(_mpf(z.real), _mpf(z.imag))


def _diag(values) -> mpmath.matrix:
    m = mpmath.matrix(2, 2)
    m[0, 0], m[1, 1] = values
    return m


def _eye2() -> mpmath.matrix:
    return mpmath.eye(2)


class _Set:
    """A parameter set in mpmath numbers (true or nominal)."""

    def __init__(self, params) -> None:
        r, e = params.rotor, params.electronics
        self.je = [_mpf(v) for v in r.Je]
        self.c = [_mpf(v) for v in r.C]
        self.lam = [_mpf(v) for v in r.lam]
        self.h = _mpf(r.H)
        self.kv = [_mpf(v) for v in e.Kv]
        self.ka = [_mpf(v) for v in e.Ka]
        self.ks = [_mpf(v) for v in e.Ks]
        self.kn = [_mpf(v) for v in e.Kn]
        self.p = [self.kv[i] * self.ka[i] for i in range(2)]
        self.damping_ratio = _mpf(params.controller.inner_damping_ratio)
        self.damping_corner = _mpf(params.controller.inner_damping_corner)

    def a(self, s, i):
        return self.je[i] * s * s + self.c[i] * s

    def b(self, s, i):
        return self.h * s + self.lam[i]

    def mass(self, s) -> mpmath.matrix:
        return mpmath.matrix([[self.a(s, 0), self.b(s, 0)], [-self.b(s, 1), self.a(s, 1)]])

    def rate_input(self, s, formulation: str) -> mpmath.matrix:
        if formulation == "rigid-body":
            return -mpmath.matrix([[self.je[0] * s, self.h], [-self.h, self.je[1] * s]])
        if formulation == "paper":
            return -self.mass(s) / s
        raise ValueError(f"unknown formulation {formulation!r}")

    def inner(self, s, kind: str = "seed") -> mpmath.matrix:
        """D = P^-1 (M + Delta I) diag(P/a); Delta = 0 (seed) or, damped,
        c_d s^2/(s + w_h) with c_d = ratio H and w_h = corner H/sqrt(Je_x Je_y)."""
        P = _diag(self.p)
        core = self.mass(s)
        if kind == "damped":
            c_d = self.damping_ratio * self.h
            w_h = self.damping_corner * self.h / mpmath.sqrt(self.je[0] * self.je[1])
            core = core + c_d * s * s / (s + w_h) * _eye2()
        elif kind != "seed":
            raise ValueError(f"unknown inner decoupler {kind!r}")
        return mpmath.inverse(P) * core * _diag(
            [self.p[0] / self.a(s, 0), self.p[1] / self.a(s, 1)])

    def outer(self, s, kind: str, zeta) -> mpmath.matrix:
        Kv = _diag(self.kv)
        if kind == "paper":
            B = mpmath.matrix([[0, self.b(s, 0)], [-self.b(s, 1), 0]])
            core = B * mpmath.inverse(self.mass(s))
        elif kind == "rigid-body":
            zeta = _mpf(zeta)
            c = zeta * self.h / mpmath.sqrt(1 - zeta**2)
            Np = mpmath.matrix([[self.je[0] * s + c, self.h], [-self.h, self.je[1] * s + c]])
            Hm = mpmath.matrix([[0, self.h], [-self.h, 0]])
            core = Hm * mpmath.inverse(Np)
        else:
            raise ValueError(f"unknown outer decoupler {kind!r}")
        return mpmath.inverse(Kv) * core * Kv

    def kc(self) -> list:
        return [self.kn[i] / (self.ks[i] * self.kv[i] * self.ka[i]) for i in range(2)]


def _controller(loop, s):
    c = loop.design.controller
    value = mpmath.mpc(_mpf(c.gain))
    for z in np.atleast_1d(c.zeros):
        value *= s - _mpc(z)
    for p in np.atleast_1d(c.poles):
        value /= s - _mpc(p)
    return value


def _s_of(f_hz) -> mpmath.mpc:
    return mpmath.mpc(0, 2 * mpmath.pi * _mpf(f_hz))


def _put(A: mpmath.matrix, row: int, col: int, block: mpmath.matrix, sign=1) -> None:
    for i in range(2):
        for j in range(2):
            A[row + i, col + j] += sign * block[i, j]


def _loop_system(loop, s, broken: bool):
    """The 12x12 matrix of the block equations (controller row replaced by u = u_in
    when ``broken``) and what the caller needs to form outputs."""
    opts = loop.options
    true, nom = _Set(loop.plant), _Set(loop.nominal)
    cfg = opts.configuration
    gc = _controller(loop, s)
    k = _mpf(opts.k)
    I2 = _eye2()
    Ks, Ka, Kv, Kn = (_diag(true.ks), _diag(true.ka), _diag(true.kv), _diag(true.kn))
    Kc = _diag(nom.kc())
    D = nom.inner(s, loop.options.inner.value) if cfg.has_inner else I2
    A = mpmath.matrix(_N_UNKNOWNS, _N_UNKNOWNS)
    # e - Ks theta = -phi_e
    _put(A, _E, _E, I2)
    _put(A, _E, _THETA, Ks, -1)
    # u - Gc e = 0   (broken: u = u_in)
    _put(A, _U, _U, I2)
    if not broken:
        _put(A, _U, _E, gc * I2, -1)
    # ud - D u = 0
    _put(A, _UD, _UD, I2)
    _put(A, _UD, _U, D, -1)
    # Vd - Ka ud = 0
    _put(A, _VD, _VD, I2)
    _put(A, _VD, _UD, Ka, -1)
    # Vc - Vd - k Ka Kc Ks theta = 0
    _put(A, _VC, _VC, I2)
    _put(A, _VC, _VD, I2, -1)
    _put(A, _VC, _THETA, k * Ka * Kc * Ks, -1)
    # (M - Kn) theta + Kv Vc = N Omega
    _put(A, _THETA, _THETA, true.mass(s) - Kn)
    _put(A, _THETA, _VC, Kv)
    return A, true, nom, gc


def _closed_system(loop, s):
    """The closed loop's block equations A X = rhs at ``s`` (rhs: the four inputs,
    rate_x, rate_y, excite_x, excite_y, as columns) and the true and nominal sets."""
    A, true, nom, _ = _loop_system(loop, s, broken=False)
    N = true.rate_input(s, loop.options.formulation.value)
    rhs = mpmath.matrix(_N_UNKNOWNS, 4)
    for i in range(2):
        for j in range(2):
            rhs[_THETA + i, j] = N[i, j]       # rate inputs
        rhs[_E + i, 2 + i] = -1                # excitation inputs
    return A, rhs, true, nom


def mp_closed_loop_at_s(loop, s) -> mpmath.matrix:
    """The closed loop at complex ``s`` (an mpmath number): a 6x4 matrix, outputs
    (pos_x, pos_y, drive_x, drive_y, rate_out_x, rate_out_y) by inputs
    (rate_x, rate_y, excite_x, excite_y)."""
    with mpmath.workdps(DPS):
        s = mpmath.mpc(s)
        opts = loop.options
        A, rhs, true, nom = _closed_system(loop, s)
        X = mpmath.inverse(A) * rhs
        outer = (nom.outer(s, opts.outer.value, opts.outer_damping)
                 if opts.configuration.has_outer else _eye2())
        out = mpmath.matrix(6, 4)
        for col in range(4):
            theta = mpmath.matrix([X[_THETA, col], X[_THETA + 1, col]])
            vd = mpmath.matrix([X[_VD, col], X[_VD + 1, col]])
            ro = outer * vd
            out[0, col] = true.ks[0] * theta[0]
            out[1, col] = true.ks[1] * theta[1]
            out[2, col], out[3, col] = vd[0], vd[1]
            out[4, col], out[5, col] = ro[0], ro[1]
        return out


def mp_closed_loop(loop, f_hz) -> mpmath.matrix:
    """The closed loop at ``f_hz`` (s = 2 pi i f): 6x4 mpmath complex matrix."""
    with mpmath.workdps(DPS):
        return mp_closed_loop_at_s(loop, _s_of(f_hz))


def mp_return_ratio_at_s(loop, s) -> mpmath.matrix:
    """2x2 return ratio L at complex ``s``, broken at the controller output."""
    with mpmath.workdps(DPS):
        s = mpmath.mpc(s)
        A, _, _, gc = _loop_system(loop, s, broken=True)
        rhs = mpmath.matrix(_N_UNKNOWNS, 2)
        rhs[_U, 0] = rhs[_U + 1, 1] = 1          # u = u_in
        X = mpmath.inverse(A) * rhs
        L = mpmath.matrix(2, 2)
        for i in range(2):
            for j in range(2):
                L[i, j] = -gc * X[_E + i, j]     # returned controller output, negated
        return L


def mp_return_ratio(loop, f_hz) -> mpmath.matrix:
    """The return ratio at ``f_hz`` (s = 2 pi i f): 2x2 mpmath complex matrix."""
    with mpmath.workdps(DPS):
        return mp_return_ratio_at_s(loop, _s_of(f_hz))


def to_numpy(m: mpmath.matrix) -> np.ndarray:
    """An mpmath matrix as a complex128 array (rounded once per entry)."""
    return np.array([[complex(m[i, j]) for j in range(m.cols)] for i in range(m.rows)],
                    dtype=np.complex128)


def mp_outer(loop, f_hz) -> mpmath.matrix:
    """O(s) at ``f_hz`` as the loop applies it to the drive voltage (I when absent)."""
    with mpmath.workdps(DPS):
        s = _s_of(f_hz)
        opts = loop.options
        if not opts.configuration.has_outer:
            return _eye2()
        return _Set(loop.nominal).outer(s, opts.outer.value, opts.outer_damping)


def rounding_scale(reference, outer) -> np.ndarray:
    """Per-entry magnitude below which no double-precision evaluation can resolve an
    entry of the closed loop (shape (6, 4), or (n, 6, 4) with ``outer`` (n, 2, 2)).

    |reference| everywhere except the rate_out rows, which are O applied to the
    drive rows: there rounding of the drive voltage alone (half an ulp per entry)
    already gives errors of eps (|O| |drive|)_ij, which exceeds eps |rate_out_ij|
    wherever the sum cancels (the residual coupling of a nearly decoupled loop).
    """
    ref = np.asarray(reference, dtype=np.complex128)
    o = np.abs(np.asarray(outer, dtype=np.complex128))
    scale = np.abs(ref).copy()
    scale[..., 4:6, :] = np.maximum(scale[..., 4:6, :], o @ np.abs(ref[..., 2:4, :]))
    return scale


def solution_scale(loop, f_hz) -> np.ndarray:
    """Per-entry magnitude of the closed loop (6, 4) below which no backward-stable
    double-precision solve of the block equations can resolve an entry.

    The componentwise (Skeel) bound of the 12-unknown system A X = b: rounding A's and
    b's entries to half an ulp each moves X by up to eps |A^-1| (|A| |X| + |b|), which
    is far above eps |X| where a decoupler makes X cancel (a residual coupling of a
    few 1e-9 of its column is the sum of terms of the column's size). The output
    rows follow: pos = Ks theta, drive = Vd, rate_out = O Vd (adding |O| |Vd|, the
    rounding of O's own entries, as :func:`rounding_scale` does).
    """
    with mpmath.workdps(DPS):
        A, rhs, _, _ = _closed_system(loop, _s_of(f_hz))
        inverse = mpmath.inverse(A)
        X = inverse * rhs
        outer = to_numpy(mp_outer(loop, f_hz))
        a_abs, inv_abs = np.abs(to_numpy(A)), np.abs(to_numpy(inverse))
        x_abs, b_abs = np.abs(to_numpy(X)), np.abs(to_numpy(rhs))
    unknowns = inv_abs @ (a_abs @ x_abs + b_abs)
    ks = np.abs(np.asarray(loop.plant.electronics.Ks, dtype=float))
    scale = np.empty((6, 4))
    scale[0:2] = ks[:, None] * unknowns[_THETA:_THETA + 2]
    scale[2:4] = unknowns[_VD:_VD + 2]
    scale[4:6] = np.abs(outer) @ (unknowns[_VD:_VD + 2] + x_abs[_VD:_VD + 2])
    return scale


def masked_errors(actual, reference, *, rel_floor: float = 1e-9, scale=None
                  ) -> tuple[float, float]:
    """Worst errors of ``actual`` against ``reference`` (both (..., n_out, n_in)).

    Entries whose reference magnitude exceeds ``rel_floor`` times the largest entry
    of its input column (same frequency) are *significant*: their relative error
    counts. The rest are *floor* entries: their absolute error divided by the column
    maximum counts. With ``scale`` (same shape, >= |reference|, e.g.
    :func:`rounding_scale`) the denominators become max(|reference|, scale) and
    max(column maximum, scale). Returns (max significant relative error, max floor
    error).
    """
    actual = np.asarray(actual, dtype=np.complex128)
    ref = np.asarray(reference, dtype=np.complex128)
    if actual.shape != ref.shape:
        raise ValueError(f"shape mismatch: {actual.shape} vs {ref.shape}")
    mag = np.abs(ref)
    col_max = np.max(mag, axis=-2, keepdims=True)
    col_max = np.where(col_max > 0, col_max, 1.0)
    significant = mag > rel_floor * col_max
    rel_den, floor_den = mag, np.broadcast_to(col_max, mag.shape)
    if scale is not None:
        scale = np.asarray(scale, dtype=float)
        rel_den, floor_den = np.maximum(rel_den, scale), np.maximum(floor_den, scale)
    err = np.abs(actual - ref)
    rel = np.where(significant, err / np.where(significant, rel_den, 1.0), 0.0)
    floor = np.where(significant, 0.0, err / floor_den)
    return float(rel.max(initial=0.0)), float(floor.max(initial=0.0))
