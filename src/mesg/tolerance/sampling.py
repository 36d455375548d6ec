"""Deterministic samples of a tolerance spec, block by block.

Sample i belongs to block b = i // block. Block b's draws come from its own stream, the
b-th child of the run's seed (``SeedSequence(seed, spawn_key=(b,))``, what
``SeedSequence(seed).spawn`` hands out), and a block always draws all its ``block``
rows, so that sample i's deviations depend on (seed, block, i) alone: the same on any
number of workers, any chunking, and in a run of any length that contains i.

Each row is a vector of normal scores z ~ N(0, R) (R the spec's correlation matrix,
through its Cholesky factor), mapped per dimension through the marginal's inverse CDF
(:func:`deviations`). :func:`true_plants` turns deviations into the true plant vectors
(:meth:`mesg.params.GyroParams.plant_vector` layout), the pick-off skew and the mount
misalignment of each sample.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.special import ndtr, ndtri

from mesg.params.model import (
    C_X,
    H_SPIN,
    JE_X,
    KA_X,
    KN_X,
    KS_X,
    KV_X,
    LAM_X,
    GyroParams,
)
from mesg.tolerance.spec import Distribution, ToleranceSpec

#: Where each varied parameter's x value sits in the plant vector, and which other
#: entries it scales with it (C scales lambda = C omega; spin scales H and lambda).
_VECTOR_X = {"Je": JE_X, "C": C_X, "lambda": LAM_X, "Kv": KV_X, "Ka": KA_X, "Ks": KS_X,
             "Kn": KN_X}


def block_stream(seed: int, block_index: int) -> np.random.Generator:
    """The random stream of block ``block_index`` of the run seeded ``seed``."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(
        seed, spawn_key=(int(block_index),))))


def normal_scores(spec: ToleranceSpec, block_index: int) -> np.ndarray:
    """The block's correlated normal scores, shape (spec.block, n_dimensions)."""
    z = block_stream(spec.seed, block_index).standard_normal((spec.block, len(spec.names)))
    if np.any(spec.correlation != np.eye(len(spec.names))):
        z = z @ np.linalg.cholesky(spec.correlation).T
    return z


def marginal(distribution: Distribution, z: np.ndarray) -> np.ndarray:
    """The deviations x of one dimension from its normal scores ``z``.

    Parameters
    ----------
    distribution : Distribution
    z : ndarray of float
        Standard normal scores.

    Returns
    -------
    ndarray of float, shaped like ``z``
    """
    d = distribution
    if d.kind in ("normal", "lognormal"):
        return d.mean + d.sigma * z
    if d.kind == "uniform":
        return d.low + (d.high - d.low) * ndtr(z)
    # Truncated normal by the inverse CDF: u in (Phi(a), Phi(b)) uniformly, x = Phi^-1(u).
    a, b = ndtr((d.low - d.mean) / d.sigma), ndtr((d.high - d.mean) / d.sigma)
    x = d.mean + d.sigma * ndtri(a + (b - a) * ndtr(z))
    return np.clip(x, d.low, d.high)


def deviations(spec: ToleranceSpec, block_index: int) -> np.ndarray:
    """The block's deviations x, shape (spec.block, n_dimensions), columns ``spec.names``."""
    z = normal_scores(spec, block_index)
    return np.column_stack([marginal(d.distribution, z[:, i])
                            for i, d in enumerate(spec.dimensions)])


@dataclass(frozen=True)
class Plants:
    """The true plants of a batch of samples.

    Attributes
    ----------
    vectors : ndarray, shape (n, 15)
        Plant vectors (:meth:`GyroParams.plant_vector` layout).
    skew_rad : ndarray, shape (n,)
        Pick-off non-orthogonality (the nominal set's plus the deviation).
    misalignment_rad : ndarray, shape (n,)
        Mount rotation about the spin axis.
    """

    vectors: np.ndarray
    skew_rad: np.ndarray
    misalignment_rad: np.ndarray


def true_plants(spec: ToleranceSpec, nominal: GyroParams, x: np.ndarray) -> Plants:
    """The true plants for deviations ``x`` (rows: samples, columns ``spec.names``).

    Parameters
    ----------
    spec : ToleranceSpec
    nominal : GyroParams
        The set the design is built from; every sample starts from it.
    x : ndarray, shape (n, n_dimensions)

    Returns
    -------
    Plants
    """
    n = x.shape[0]
    vectors = np.tile(nominal.plant_vector(), (n, 1))
    skew = np.full(n, nominal.electronics.pickoff_skew_rad)
    misalignment = np.zeros(n)
    for column, dim in enumerate(spec.dimensions):
        value = x[:, column]
        if dim.parameter == "pickoff_skew":
            skew = skew + value
            continue
        if dim.parameter == "misalignment":
            misalignment = misalignment + value
            continue
        for axis in dim.axes:
            for index in vector_entries(dim.parameter, axis):
                vectors[:, index] = _applied(vectors[:, index], value, dim.relative,
                                             dim.distribution.kind,
                                             entry_scale(dim.parameter, index, nominal))
    return Plants(vectors, skew, misalignment)


def vector_entries(parameter: str, axis: int) -> tuple[int, ...]:
    """The plant-vector entries a deviation of ``parameter`` on ``axis`` moves (C moves
    lambda with it, spin moves H and both lambdas)."""
    if parameter == "spin":
        return (H_SPIN, LAM_X, LAM_X + 1)
    if parameter == "H":
        return (H_SPIN,)
    if parameter == "C":
        return (C_X + axis, LAM_X + axis)
    return (_VECTOR_X[parameter] + axis,)


def entry_scale(parameter: str, index: int, nominal: GyroParams) -> float:
    """What an absolute deviation of ``parameter`` adds to vector entry ``index`` per unit:
    1 for the parameter's own entry; for the entries it scales with it (lambda with C,
    H and lambda with spin) the entry's sensitivity, so that both move together."""
    r = nominal.rotor
    if parameter == "spin" and r.spin_rpm > 0:
        return {H_SPIN: r.H, LAM_X: r.lam[0], LAM_X + 1: r.lam[1]}[index] / r.spin_rpm
    if parameter == "C" and index in (LAM_X, LAM_X + 1):
        axis = index - LAM_X
        return r.lam[axis] / r.C[axis]
    return 1.0


def _applied(values: np.ndarray, x: np.ndarray, relative: bool, kind: str, scale: float
             ) -> np.ndarray:
    if not relative:
        return values + scale * x
    if kind == "lognormal":
        return values * np.exp(x)
    return values * (1.0 + x)


#: Parameters that must stay > 0 (Kn may be 0), and the pick-off skew's range
#: (:mod:`mesg.params.loading`).
_POSITIVE = ("Je", "C", "spin", "H", "lambda", "Kv", "Ka", "Ks")
_SKEW_LIMIT = 0.5


def _reach(d) -> tuple[float, float]:
    """The lowest and highest deviation a distribution draws (8 sigma for a normal)."""
    if d.kind in ("uniform", "truncnormal"):
        return d.low, d.high
    return d.mean - 8.0 * d.sigma, d.mean + 8.0 * d.sigma


def check_physical(spec: ToleranceSpec, nominal: GyroParams) -> None:
    """Refuse a spec whose absolute deviations could leave the physical range around
    ``nominal`` (relative ones are checked with the spec): a value of Je, C, spin, H,
    lambda, Kv, Ka, Ks at or below 0, Kn below 0, a pick-off skew beyond +-0.5 rad.

    Raises
    ------
    ConfigurationError
        Naming the parameter, the reach of its distribution and the limit.
    """
    from mesg.errors import ConfigurationError

    p = nominal.plant_vector()
    for dim in spec.dimensions:
        low, high = _reach(dim.distribution)
        key = f"{spec.source}: [parameters.{dim.parameter}]"
        if dim.parameter == "pickoff_skew":
            skew = nominal.electronics.pickoff_skew_rad
            if max(abs(skew + low), abs(skew + high)) > _SKEW_LIMIT:
                raise ConfigurationError(f"{key}: the skew reaches "
                                         f"{skew + low:g} .. {skew + high:g} rad; expected "
                                         f"within +-{_SKEW_LIMIT:g} rad")
            continue
        if dim.relative or dim.parameter == "misalignment":
            continue
        for axis in dim.axes:
            for index in vector_entries(dim.parameter, axis):
                lowest = p[index] + entry_scale(dim.parameter, index, nominal) * low
                floor_ok = lowest >= 0 if dim.parameter == "Kn" else lowest > 0
                if not floor_ok:
                    raise ConfigurationError(
                        f"{key}: an absolute deviation down to {low:g} takes the nominal "
                        f"{p[index]:g} to {lowest:g}; expected a value "
                        f"{'>= 0' if dim.parameter == 'Kn' else '> 0'} (a smaller spread, "
                        "or a relative or lognormal one)")


def sample_params(spec: ToleranceSpec, nominal: GyroParams, x_row: np.ndarray,
                  source: str) -> GyroParams:
    """The true parameter set of one sample (deviations ``x_row``), as a
    :class:`GyroParams` the rest of mesg reads (worst cases are written from it).

    Spin and Jz: a spin deviation changes ``spin_rpm`` and, through it, H and lambda;
    H and lambda are stored resolved, so the set is exactly the sample's plant.
    """
    plants = true_plants(spec, nominal, np.atleast_2d(x_row))
    v = plants.vectors[0]
    r, e = nominal.rotor, nominal.electronics
    spin = r.spin_rpm
    for column, dim in enumerate(spec.dimensions):
        if dim.parameter == "spin":
            spin = float(_applied(np.array([spin]), np.array([x_row[column]]), dim.relative,
                                  dim.distribution.kind, 1.0)[0])

    def pair(index: int) -> tuple[float, float]:
        return float(v[index]), float(v[index + 1])

    rotor = replace(r, Je=pair(JE_X), C=pair(C_X), lam=pair(LAM_X), H=float(v[H_SPIN]),
                    spin_rpm=spin)
    electronics = replace(e, Kv=pair(KV_X), Ka=pair(KA_X), Ks=pair(KS_X), Kn=pair(KN_X),
                          pickoff_skew_rad=float(plants.skew_rad[0]))
    return replace(nominal, rotor=rotor, electronics=electronics, source=source)
