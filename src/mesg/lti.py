"""Small linear-systems toolkit shared by the blocks, the loop and the analyses.

Pure functions on arrays, with no knowledge of gyroscopes:

* :class:`StateSpaceBlock` — a continuous-time state space with named inputs, outputs
  and states, and :func:`connect`, which closes named signal connections among blocks
  (solving the algebraic loop of their feedthroughs) into one interconnection.
* :func:`loop_at_a_time` — one axis's return ratio with the other loop closed.
* the margins (:func:`siso_margins`, :func:`disk_margin` and their results) live in
  :mod:`mesg.lti_margins` and are re-exported here.

python-control offers all of these; we keep our own because its MIMO algebra loses
accuracy at the coefficient scales of a micromachined gyro (DESIGN §5-6) and because
its margins are SISO-only or report one crossing by default. Tests cross-check ours
against it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mesg.errors import ConfigurationError


@dataclass(frozen=True)
class Zpk:
    """gain * prod(x - zeros) / prod(x - poles), x = s or z.

    Attributes
    ----------
    gain : float
        Leading coefficient ratio num[0]/den[0].
    zeros, poles : ndarray of complex
    """

    gain: float
    zeros: np.ndarray
    poles: np.ndarray

    @classmethod
    def from_polynomials(cls, num, den):
        """num(x)/den(x), coefficients highest power first (leading zeros of num dropped)."""
        num_a = np.trim_zeros(np.asarray(num, dtype=float), "f")
        den_a = np.asarray(den, dtype=float)
        return cls(float(num_a[0] / den_a[0]), np.roots(num_a).astype(complex),
                   np.roots(den_a).astype(complex))

    @property
    def num(self) -> np.ndarray:
        """Numerator coefficients, highest power first (den monic)."""
        return self.gain * np.real_if_close(np.poly(self.zeros)) if self.zeros.size \
            else np.array([self.gain])

    @property
    def den(self) -> np.ndarray:
        """Monic denominator coefficients, highest power first."""
        return np.real_if_close(np.poly(self.poles)) if self.poles.size else np.array([1.0])

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """The value at each complex ``x``."""
        x = np.asarray(x, dtype=complex)
        value = np.full(x.shape, self.gain, dtype=complex)
        for z in self.zeros:
            value = value * (x - z)
        for p in self.poles:
            value = value / (x - p)
        return value


def loop_at_a_time(L: np.ndarray, index: int) -> np.ndarray:
    """The return ratio of axis ``index`` of a 2x2 loop with the other axis closed:
    L_ii - L_ij L_ji / (1 + L_jj), for L shaped (n, 2, 2)."""
    other = 1 - index
    return (L[:, index, index] - L[:, index, other] * L[:, other, index]
            / (1.0 + L[:, other, other]))


@dataclass(frozen=True)
class StateSpaceBlock:
    """dx/dt = A x + B u, y = C x + D u, with named signals.

    Attributes
    ----------
    A, B, C, D : ndarray
        Real matrices of shapes (n, n), (n, m), (p, n), (p, m).
    inputs, outputs, states : tuple of str
        Signal and state names; ``len(inputs) == m`` etc.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    states: tuple[str, ...]

    def __post_init__(self) -> None:
        n, m, p = len(self.states), len(self.inputs), len(self.outputs)
        for name, matrix, shape in (("A", self.A, (n, n)), ("B", self.B, (n, m)),
                                    ("C", self.C, (p, n)), ("D", self.D, (p, m))):
            if np.shape(matrix) != shape:
                raise ConfigurationError(f"StateSpaceBlock.{name} has shape "
                                         f"{np.shape(matrix)}, expected {shape} from the "
                                         "signal names")

    @classmethod
    def gain(cls, matrix: np.ndarray, inputs: Sequence[str], outputs: Sequence[str]
             ) -> StateSpaceBlock:
        """A static block y = matrix u."""
        matrix = np.atleast_2d(np.asarray(matrix, dtype=float))
        return cls(np.zeros((0, 0)), np.zeros((0, len(inputs))), np.zeros((len(outputs), 0)),
                   matrix, tuple(inputs), tuple(outputs), ())

    def frequency_response(self, s: np.ndarray, singular: complex | None = None
                           ) -> np.ndarray:
        """C (sI - A)^-1 B + D at each complex ``s``, shape (len(s), p, m).

        A dense solve per point after balancing, batched over the points (in blocks, to
        bound memory).

        Parameters
        ----------
        s : array_like of complex
        singular : complex, optional
            The value given at a point that is a pole (sI - A singular); None raises.

        Raises
        ------
        numpy.linalg.LinAlgError
            A point is a pole and ``singular`` is None.
        """
        from scipy.linalg import matrix_balance

        s = np.atleast_1d(np.asarray(s, dtype=complex))
        n = self.A.shape[0]
        if n == 0:
            return np.broadcast_to(self.D, (s.size, *self.D.shape)).astype(complex)
        A_bal, (scale, perm) = matrix_balance(self.A, permute=False, separate=True)
        B_bal = self.B / scale[:, None]
        C_bal = self.C * scale[None, :]
        out = np.empty((s.size, *self.D.shape), dtype=complex)
        eye = np.eye(n)
        block = max(1, 2**20 // (n * n))
        for start in range(0, s.size, block):
            points = s[start:start + block]
            M = points[:, None, None] * eye - A_bal
            x = (np.linalg.solve(M, np.broadcast_to(B_bal, (points.size, *B_bal.shape)))
                 if singular is None else solve_each(M, B_bal, singular))
            out[start:start + points.size] = np.einsum("pn,fnm->fpm", C_bal, x) + self.D
        return out


def solve_each(M: np.ndarray, B: np.ndarray, singular: complex) -> np.ndarray:
    """M[i]^-1 B[i] for a stack of matrices M (k, n, n) and right-hand sides B (k, n, m),
    or one B (n, m) for all; where M[i] is singular (a pole on the axis, e.g. D's
    integrator at s = 0) the result is ``singular`` instead of an error.

    Parameters
    ----------
    M : ndarray, shape (k, n, n)
    B : ndarray, shape (k, n, m) or (n, m)
    singular : complex
        The value of every entry at a singular point (inf or nan).

    Returns
    -------
    ndarray of complex, shape (k, n, m)
    """
    B = np.broadcast_to(B, (M.shape[0], *B.shape[-2:])) if B.ndim == 2 else B
    try:
        return np.linalg.solve(M, B)
    except np.linalg.LinAlgError:
        out = np.empty(B.shape, dtype=complex)
        for i, (matrix, rhs) in enumerate(zip(M, B, strict=True)):
            try:
                out[i] = np.linalg.solve(matrix, rhs)
            except np.linalg.LinAlgError:
                out[i] = singular
        return out


def _block_diagonal(matrices: Sequence[np.ndarray]) -> np.ndarray:
    rows = sum(m.shape[0] for m in matrices)
    cols = sum(m.shape[1] for m in matrices)
    out = np.zeros((rows, cols))
    r = c = 0
    for m in matrices:
        out[r:r + m.shape[0], c:c + m.shape[1]] = m
        r, c = r + m.shape[0], c + m.shape[1]
    return out


def _scaled_condition(matrix: np.ndarray) -> float:
    """The condition number after scaling rows, then columns, to unit largest entry: a
    loop of feedthroughs whose gains span many decades (a controller's high-frequency
    gain times a small Kv) is not singular, only badly scaled."""
    if matrix.size == 0:
        return 1.0
    rows = np.max(np.abs(matrix), axis=1, keepdims=True)
    scaled = matrix / np.where(rows > 0, rows, 1.0)
    cols = np.max(np.abs(scaled), axis=0, keepdims=True)
    return float(np.linalg.cond(scaled / np.where(cols > 0, cols, 1.0)))


def append(blocks: Sequence[StateSpaceBlock]) -> StateSpaceBlock:
    """Stack blocks side by side (block-diagonal), keeping every name."""
    return StateSpaceBlock(
        _block_diagonal([b.A for b in blocks]),
        _block_diagonal([b.B for b in blocks]),
        _block_diagonal([b.C for b in blocks]),
        _block_diagonal([b.D for b in blocks]),
        tuple(name for b in blocks for name in b.inputs),
        tuple(name for b in blocks for name in b.outputs),
        tuple(name for b in blocks for name in b.states),
    )


def connect(blocks: Sequence[StateSpaceBlock], external_inputs: Sequence[str],
            external_outputs: Sequence[str]) -> StateSpaceBlock:
    """Interconnect blocks by signal name.

    Every block input is either an external input or the sum of the block outputs
    that share its name (a name may appear as several block inputs; it must be
    produced by exactly one block unless it is external). External outputs may be any
    block output.

    Parameters
    ----------
    blocks : sequence of StateSpaceBlock
    external_inputs : sequence of str
        Names fed from outside; each must be an input of at least one block and the
        output of none.
    external_outputs : sequence of str
        Block outputs to expose.

    Returns
    -------
    StateSpaceBlock
        The interconnection, states in block order.

    Raises
    ------
    ConfigurationError
        A block input has no source, a signal has two sources, or the algebraic loop
        of the feedthroughs is singular.
    """
    sys = append(blocks)
    out_index: dict[str, int] = {}
    for index, name in enumerate(sys.outputs):
        if name in out_index:
            raise ConfigurationError(f"signal '{name}' is produced by two blocks")
        out_index[name] = index
    ext_index = {name: i for i, name in enumerate(external_inputs)}
    for name in external_inputs:
        if name in out_index:
            raise ConfigurationError(f"external input '{name}' is also a block output")
    m_internal, p_internal = len(sys.inputs), len(sys.outputs)
    F = np.zeros((m_internal, p_internal))  # block inputs from block outputs
    G = np.zeros((m_internal, len(external_inputs)))  # block inputs from outside
    for row, name in enumerate(sys.inputs):
        if name in ext_index:
            G[row, ext_index[name]] = 1.0
        elif name in out_index:
            F[row, out_index[name]] = 1.0
        else:
            raise ConfigurationError(f"block input '{name}' is connected to nothing")
    # u = F y + G w,  y = C x + D u  =>  (I - F D) u = F C x + G w
    loop = np.eye(m_internal) - F @ sys.D
    if _scaled_condition(loop) > 1e12:
        raise ConfigurationError("the interconnection has a singular algebraic loop (the "
                                 "direct feedthroughs around a loop of blocks cancel)")
    to_u_x = np.linalg.solve(loop, F @ sys.C)
    to_u_w = np.linalg.solve(loop, G)
    A = sys.A + sys.B @ to_u_x
    B = sys.B @ to_u_w
    C_all = sys.C + sys.D @ to_u_x
    D_all = sys.D @ to_u_w
    try:
        rows = [out_index[name] for name in external_outputs]
    except KeyError as exc:
        raise ConfigurationError(f"external output {exc} is produced by no block") from None
    return StateSpaceBlock(A, B, C_all[rows], D_all[rows], tuple(external_inputs),
                           tuple(external_outputs), sys.states)


from mesg.lti_margins import (  # noqa: E402 - re-exported; they need nothing above
    Crossing,
    DiskMargin,
    SisoMargins,
    disk_margin,
    siso_margins,
)

__all__ = ["Crossing", "DiskMargin", "SisoMargins", "StateSpaceBlock", "Zpk", "append",
           "connect", "disk_margin", "loop_at_a_time", "siso_margins", "solve_each"]
