"""What a tolerance run says: yield with its interval, what drives it, the worst samples.

* :func:`binomial_interval` — a yield's confidence interval: Wilson's score interval
  (the default: close to nominal coverage at any yield) or Clopper-Pearson's exact
  interval (never below nominal coverage, wider), both exact at 0 and N passes.
* :func:`yield_table` — the overall yield and each requirement's.
* :func:`sensitivity_ranking` — per dimension and requirement: Spearman's rank
  correlation of the deviation with the requirement's margin, and a first-order
  variance-based index, the correlation ratio eta^2 = Var(E[margin | x_i]) / Var(margin)
  estimated from the same samples by equal-count bins of x_i and corrected for its
  bias ((bins - 1) / (n - 1) for an uninformative x). No extra evaluations: it reads
  the run's own samples. The ranking puts first the dimension with the largest index on
  the requirement with the lowest yield: the spread to tighten first.
* :func:`worst_samples` — the samples with the smallest margin to any requirement.

Margins of frequency requirements come from samples whose continuous loop is stable
(and, for a gain or phase margin, whose loop in the margin's own domain is too);
the others are counted as failures (as in the run) and left out of the sensitivity
estimates, which say how many they left out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.special import betaincinv, ndtri

from mesg.errors import ConfigurationError
from mesg.tolerance.evaluate import UNSTABLE
from mesg.tolerance.spec import MARGIN_METRICS, ToleranceSpec

INTERVAL_METHODS = ("wilson", "clopper-pearson")
#: At most this many equal-count bins for the correlation ratio, with at least 50
#: samples each: fine bins keep a skewed margin's index close to its value (y = exp(x)
#: of a normal x: 0.95 at 20,000 samples with 200 bins, 0.77 with 20), and the bias
#: correction keeps an uninformative x at 0.
RATIO_BINS = 200


def binomial_interval(passes: int, n: int, confidence: float = 0.95,
                      method: str = "wilson") -> tuple[float, float]:
    """The confidence interval of a proportion ``passes / n``.

    Parameters
    ----------
    passes, n : int
        0 <= passes <= n, n >= 1.
    confidence : float
        In (0, 1).
    method : {"wilson", "clopper-pearson"}

    Returns
    -------
    (low, high) : (float, float)

    Raises
    ------
    ConfigurationError
        Counts or confidence out of range, an unknown method.
    """
    if not (isinstance(n, int | np.integer) and isinstance(passes, int | np.integer)
            and not isinstance(n, bool) and not isinstance(passes, bool)
            and n >= 1 and 0 <= passes <= n):
        raise ConfigurationError(f"passes = {passes!r}, n = {n!r}: expected 0 <= passes <= n,"
                                 " n >= 1")
    if not 0.0 < confidence < 1.0:
        raise ConfigurationError(f"confidence = {confidence!r}: expected 0 < confidence < 1")
    alpha = 1.0 - confidence
    k, n = int(passes), int(n)
    if method == "wilson":
        z = float(ndtri(1.0 - alpha / 2.0))
        p = k / n
        denominator = 1.0 + z * z / n
        centre = (p + z * z / (2 * n)) / denominator
        half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denominator
        low, high = max(0.0, centre - half), min(1.0, centre + half)
        return (0.0 if k == 0 else low), (1.0 if k == n else high)
    if method == "clopper-pearson":
        low = 0.0 if k == 0 else float(betaincinv(k, n - k + 1, alpha / 2.0))
        high = 1.0 if k == n else float(betaincinv(k + 1, n - k, 1.0 - alpha / 2.0))
        return low, high
    raise ConfigurationError(f"method = {method!r}: expected one of "
                             f"{', '.join(INTERVAL_METHODS)}")


@dataclass(frozen=True)
class YieldRow:
    """The yield of one requirement (or of all: ``requirement`` = "all")."""

    requirement: str
    column: str
    passes: int
    samples: int
    wilson: tuple[float, float]
    clopper_pearson: tuple[float, float]

    @property
    def fraction(self) -> float:
        """passes / samples."""
        return self.passes / self.samples

    def to_dict(self) -> dict:
        """JSON-ready."""
        return {"requirement": self.requirement, "column": self.column,
                "passes": self.passes, "samples": self.samples, "yield": self.fraction,
                "wilson_95": list(self.wilson), "clopper_pearson_95": list(self.clopper_pearson)}


def _row(label: str, column: str, ok: np.ndarray) -> YieldRow:
    k, n = int(np.count_nonzero(ok)), int(ok.size)
    return YieldRow(label, column, k, n, binomial_interval(k, n, method="wilson"),
                    binomial_interval(k, n, method="clopper-pearson"))


def yield_table(spec: ToleranceSpec, data: dict[str, np.ndarray]) -> list[YieldRow]:
    """The overall yield (first) and each requirement's, with 95 % intervals."""
    rows = [_row("all requirements", "pass", data["pass"])]
    for r in spec.requirements:
        rows.append(_row(r.label, f"pass:{r.column}", data[f"pass:{r.column}"]))
    return rows


def spearman(x: np.ndarray, y: np.ndarray) -> float:
    """Spearman's rank correlation (average ranks for ties); NaN for a constant input."""
    from scipy.stats import rankdata

    rx, ry = rankdata(x), rankdata(y)
    if rx.std() == 0 or ry.std() == 0:
        return float("nan")
    return float(np.corrcoef(rx, ry)[0, 1])


def correlation_ratio(x: np.ndarray, y: np.ndarray, bins: int = RATIO_BINS) -> float:
    """First-order variance-based index of ``y`` on ``x``: the bias-corrected correlation
    ratio over equal-count bins of ``x``, clipped to [0, 1]; NaN when ``y`` is constant
    or there are fewer than 2 bins of 50 samples."""
    n = x.size
    bins = min(bins, n // 50)
    if bins < 2 or np.var(y) == 0:
        return float("nan")
    order = np.argsort(x, kind="stable")
    groups = np.array_split(y[order], bins)
    means = np.array([g.mean() for g in groups])
    sizes = np.array([g.size for g in groups])
    between = np.sum(sizes * (means - y.mean()) ** 2) / n
    eta2 = between / np.var(y)
    bias = (bins - 1) / (n - 1)
    return float(np.clip((eta2 - bias) / (1.0 - bias), 0.0, 1.0))


@dataclass(frozen=True)
class Sensitivity:
    """How one dimension drives one requirement's margin."""

    dimension: str
    requirement: str
    spearman: float
    first_order: float
    samples: int

    def to_dict(self) -> dict:
        """JSON-ready (NaN as None)."""
        def clean(v: float):
            return None if math.isnan(v) else v

        return {"dimension": self.dimension, "requirement": self.requirement,
                "spearman": clean(self.spearman), "first_order_index": clean(self.first_order),
                "samples": self.samples}


def requirement_margin(spec: ToleranceSpec, data: dict[str, np.ndarray], index: int
                       ) -> tuple[np.ndarray, np.ndarray]:
    """(margin, usable) of requirement ``index``: its margin in its unit and which
    samples give a meaningful one (frequency requirements: a stable continuous loop;
    stability: the measure max_real or 1 - max|z|, negated so larger is better); a
    margin of +inf (no crossing at all) is usable."""
    r = spec.requirements[index]
    if r.metric == "stable":
        if r.domain == "continuous":
            margin = -data["max_real"]
        else:
            margin = 1.0 - data["max_abs_z"]
        return margin, np.isfinite(margin)
    margin = r.margin(data[r.column])
    # +inf is a margin too (a gain margin with no phase crossing: the best there is).
    usable = (data["stability_continuous"] != UNSTABLE) & ~np.isnan(margin) \
        & (margin != -np.inf)
    if r.metric in MARGIN_METRICS:  # a margin needs its own domain's loop stable too
        usable &= data[f"stability_{r.domain}"] != UNSTABLE
    return margin, usable


#: The label of the sensitivities on the overall verdict (pass every requirement).
YIELD = "all requirements"
#: First-order indices below this are taken as noise when ranking (the estimator's
#: spread for an uninformative deviation is ~0.002 at 10^4 samples).
NOISE_INDEX = 0.01


def sensitivity_ranking(spec: ToleranceSpec, data: dict[str, np.ndarray]
                        ) -> tuple[list[str], list[Sensitivity]]:
    """Each dimension's Spearman correlation and first-order index on the overall verdict
    (:data:`YIELD`: the 0/1 pass of every requirement, whose index says how much of the
    yield's variance a spread explains) and on each requirement's margin; the dimensions
    ranked (the spread to tighten first is first).

    A margin of +inf (no crossing) enters the ranks as the largest and the index as the
    largest finite margin.

    Returns
    -------
    ranking : list of str
        Dimension names by their index on the yield, then on the least-met requirement,
        the next, ... (indices below :data:`NOISE_INDEX` count as 0), then by |Spearman|.
    sensitivities : list of Sensitivity
        One per (dimension, requirement), requirement by requirement, then one per
        dimension on the overall verdict (:data:`YIELD`).
    """
    rows: list[Sensitivity] = []
    passed = data["pass"].astype(float)
    targets = []
    for index, r in enumerate(spec.requirements):
        margin, usable = requirement_margin(spec, data, index)
        y = margin[usable]
        finite = y[np.isfinite(y)]
        if finite.size:
            y = np.where(np.isposinf(y), finite.max(), y)
        targets.append((r.label, y, usable))
    targets.append((YIELD, passed, np.ones(passed.size, dtype=bool)))
    for label, y, usable in targets:
        for name in spec.names:
            x = data[f"x:{name}"][usable]
            rows.append(Sensitivity(name, label, spearman(x, y) if x.size > 2 else math.nan,
                                    correlation_ratio(x, y), int(x.size)))
    yields = {r.label: float(np.mean(data[f"pass:{r.column}"])) for r in spec.requirements}
    order = [YIELD] + [r.label for r in sorted(spec.requirements,
                                               key=lambda r: yields[r.label])]
    table = {(row.dimension, row.requirement): row for row in rows}

    def key(name: str) -> tuple:
        # An index below NOISE_INDEX is sampling noise: it does not order the dimensions,
        # the next requirement does.
        out = []
        for label in order:
            value = table[name, label].first_order
            out.append(-(value if value >= NOISE_INDEX else 0.0))
        return (*out, *(-abs(table[name, label].spearman)
                        if not math.isnan(table[name, label].spearman) else 0.0
                        for label in order))

    return sorted(spec.names, key=key), rows


def tighten_first(spec: ToleranceSpec, ranking: list[str], rows: list[Sensitivity]
                  ) -> str:
    """One sentence: the spread to tighten first and what each requirement is driven by."""
    table = {(row.dimension, row.requirement): row for row in rows}

    def index(name: str, label: str) -> float:
        value = table[name, label].first_order
        return 0.0 if math.isnan(value) else value

    first = ranking[0]
    head = (f"Tighten {first} first: it explains {index(first, YIELD):.0%} of the yield's "
            "variance." if index(first, YIELD) > 0 else
            "No single spread explains the yield (it is 0 or 1, or the verdict is noise).")
    drivers = []
    for r in spec.requirements:
        top = max(spec.names, key=lambda n: index(n, r.label))
        if index(top, r.label) > 0.05:
            drivers.append(f"{r.label}: {top} ({index(top, r.label):.2f})")
    return head + (" Each requirement's main driver: " + "; ".join(drivers) + "."
                   if drivers else "")


def worst_samples(data: dict[str, np.ndarray], count: int = 5) -> np.ndarray:
    """The indices (into the run's rows) of the ``count`` samples with the smallest
    ``worst_margin``, smallest first (ties by how unstable, then by sample index)."""
    margin = data["worst_margin"]
    # Among equal margins (-inf: unstable), the more unstable first: the larger
    # continuous growth, then the larger |z|.
    n = margin.size
    growth = np.nan_to_num(data.get("max_real", np.zeros(n)), nan=-np.inf)
    radius = np.nan_to_num(data.get("max_abs_z", np.zeros(n)), nan=-np.inf)
    order = np.lexsort((data["sample"], -radius, -growth, margin))
    return order[:count]
