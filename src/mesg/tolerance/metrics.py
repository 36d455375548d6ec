"""The columns of a tolerance run: each sample's deviations, metrics and verdicts.

One row per sample (:func:`evaluate_block`), the same for a given (spec, nominal set,
sample) whatever evaluated it:

* ``sample`` — the sample's index in the run;
* ``x:<dimension>`` — its deviations (relative or absolute, as the spec says);
* frequency metrics at each requirement frequency f (the continuous loop):
  ``rate_coupling_db@f``, ``position_coupling_db@f`` (worse axis),
  ``position_attenuation_db@f`` (worse axis, loops with D), ``scale_factor_x_pct@f``,
  ``scale_factor_y_pct@f`` (a rate about x, sensed on rate_out_y, and about y: the
  deviation from the nominal design's own scale factor, %) and ``scale_factor_pct@f``
  (the axis farther from it); see :mod:`mesg.tolerance.evaluate` for the conventions,
  which are those of :mod:`mesg.response`;
* ``range_dps@f`` — the steady linear range at f (deg/s);
* with a margin requirement in a domain d: ``gain_margin_down_db_d``,
  ``gain_margin_up_db_d``, ``gain_margin_db_d`` (the smaller) and
  ``phase_margin_deg_d`` at the DAC (:mod:`mesg.tolerance.margins`);
* ``stability_continuous`` / ``stability_digital`` — 0 stable, 1 marginal, 2 unstable
  (-1: not computed, no requirement asks for it) with ``max_real`` (rad/s) and
  ``max_abs_z``;
* ``pass:<requirement column>`` per requirement and ``pass`` for all. A sample whose
  continuous loop is unstable fails every frequency requirement (its frequency metrics
  are numbers of a loop that has no steady state, kept but never counted as met), and
  a margin requirement also fails when its own domain's loop is unstable; a marginal
  loop (e.g. the undamped rigid-body O) counts, flagged by its stability column, as
  the guard has it; only ``stable`` requirements ask for a strictly stable loop;
* ``worst_margin`` — the smallest margin to a requirement, in the requirement's unit
  (dB or %), -inf for a failed stability requirement: the key that ranks the worst
  samples.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from mesg.params.model import GyroParams
from mesg.tolerance.evaluate import (
    STABLE,
    UNSTABLE,
    Design,
    frf_batch,
    position_attenuation_db,
    position_coupling_db,
    prepare,
    range_dps,
    rate_coupling_db,
    sensing_gain,
    stability_batch,
)
from mesg.tolerance.margins import margins_batch
from mesg.tolerance.sampling import Plants, deviations, true_plants
from mesg.tolerance.spec import (
    MARGIN_METRICS,
    ToleranceSpec,
    design_options,
    frequency_label,
)

NOT_COMPUTED = -1


@lru_cache(maxsize=4)
def design_for(spec: ToleranceSpec, nominal: GyroParams) -> Design:
    """The spec's design built on ``nominal`` (cached per process: every chunk a worker
    evaluates shares it)."""
    from mesg.loop.config import Loop

    loop_options, digital = design_options(spec.design)
    loop = Loop.build(nominal, loop_options)
    return prepare(loop, digital, spec.frequencies_hz)


def _nominal_scale_factor(design: Design, nominal: GyroParams) -> np.ndarray:
    """The design's scale factors on its own nominal set (:func:`sensing_gain`), shape
    (nf, 2)."""
    plants = Plants(nominal.plant_vector()[None, :],
                    np.array([nominal.electronics.pickoff_skew_rad]), np.zeros(1))
    return sensing_gain(frf_batch(design, plants).rate_out[0])


def metric_columns(spec: ToleranceSpec, design: Design, nominal: GyroParams,
                   plants: Plants) -> dict[str, np.ndarray]:
    """The metric, stability and verdict columns of a batch of true plants.

    Parameters
    ----------
    spec : ToleranceSpec
    design : Design
        ``design_for(spec, nominal)``.
    nominal : GyroParams
    plants : Plants

    Returns
    -------
    dict of str to ndarray
        Columns as the module docstring lists them (all but ``sample`` and ``x:``).
    """
    frf = frf_batch(design, plants)
    columns: dict[str, np.ndarray] = {}
    reference = _nominal_scale_factor(design, nominal)
    rate_cpl = rate_coupling_db(frf.rate_out)
    pos_cpl = position_coupling_db(frf.pos)
    attenuation = (position_attenuation_db(frf.pos_plain, frf.pos) if design.has_inner
                   else None)
    sf = sensing_gain(frf.rate_out) / reference - 1.0
    sf_pct = 100.0 * sf
    farther = np.take_along_axis(sf_pct, np.argmax(np.abs(sf_pct), -1)[..., None], -1)[..., 0]
    for j, f in enumerate(design.frequencies_hz):
        at = f"@{frequency_label(f)}"
        columns[f"rate_coupling_db{at}"] = rate_cpl[:, j]
        columns[f"position_coupling_db{at}"] = pos_cpl[:, j]
        if attenuation is not None:
            columns[f"position_attenuation_db{at}"] = attenuation[:, j]
        columns[f"scale_factor_x_pct{at}"] = sf_pct[:, j, 0]
        columns[f"scale_factor_y_pct{at}"] = sf_pct[:, j, 1]
        columns[f"scale_factor_pct{at}"] = farther[:, j]
    dac_limit = design.loop.plant.electronics.dac_limit_v
    ranges = range_dps(frf.dac, dac_limit)
    for j, f in enumerate(design.frequencies_hz):
        columns[f"range_dps@{frequency_label(f)}"] = ranges[:, j]
    margin_domains = sorted({r.domain for r in spec.requirements
                             if r.metric in MARGIN_METRICS})
    for domain in margin_domains:
        m = margins_batch(design, plants, domain)
        columns[f"gain_margin_down_db_{domain}"] = m.gain_down_db
        columns[f"gain_margin_up_db_{domain}"] = m.gain_up_db
        columns[f"gain_margin_db_{domain}"] = m.gain_db
        columns[f"phase_margin_deg_{domain}"] = m.phase_deg
    wanted = ({r.domain for r in spec.requirements if r.metric == "stable"}
              | set(margin_domains) | {"continuous"})
    stability = stability_batch(design, plants, tuple(sorted(wanted)))
    n = plants.vectors.shape[0]
    columns["stability_continuous"] = stability.continuous
    columns["max_real"] = stability.max_real
    columns["stability_digital"] = (stability.digital if "digital" in wanted
                                    else np.full(n, NOT_COMPUTED, dtype=np.int8))
    columns["max_abs_z"] = stability.max_abs_z
    # A marginal loop's numbers count, flagged by its stability column (the guard's
    # policy: only an unstable loop's steady state is refused).
    steady = stability.continuous != UNSTABLE
    passes = np.ones(n, dtype=bool)
    worst = np.full(n, np.inf)
    for requirement in spec.requirements:
        if requirement.metric == "stable":
            ok = columns[f"stability_{requirement.domain}"] == STABLE
            margin = np.where(ok, np.inf, -np.inf)
        else:
            margin = requirement.margin(columns[requirement.column])
            margin = np.where(steady, margin, -np.inf)
            if requirement.metric in MARGIN_METRICS:  # margins of a stable loop only
                stable_here = columns[f"stability_{requirement.domain}"] != UNSTABLE
                margin = np.where(stable_here, margin, -np.inf)
            ok = margin >= 0
        columns[f"pass:{requirement.column}"] = ok
        passes &= ok
        worst = np.minimum(worst, np.where(np.isnan(margin), -np.inf, margin))
    columns["pass"] = passes
    columns["worst_margin"] = worst
    return columns


def evaluate_block(spec: ToleranceSpec, nominal: GyroParams, block_index: int,
                   samples: int) -> dict[str, np.ndarray]:
    """Every column of block ``block_index``'s first ``samples`` rows (a run's last block
    may be short; its draws are the full block's first rows).

    Parameters
    ----------
    spec : ToleranceSpec
    nominal : GyroParams
    block_index : int
    samples : int
        1 to ``spec.block``.

    Returns
    -------
    dict of str to ndarray
    """
    x = deviations(spec, block_index)[:samples]
    design = design_for(spec, nominal)
    plants = true_plants(spec, nominal, x)
    start = block_index * spec.block
    columns: dict[str, np.ndarray] = {"sample": np.arange(start, start + samples,
                                                          dtype=np.int64)}
    for i, name in enumerate(spec.names):
        columns[f"x:{name}"] = np.ascontiguousarray(x[:, i])
    columns.update(metric_columns(spec, design, nominal, plants))
    return columns
