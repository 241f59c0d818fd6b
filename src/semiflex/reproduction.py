"""Claims of the dissertation as statistical tests on study results, and the reproduction report.

A study file (``src/semiflex/studies/*.toml``, shipped with the package) lists the dissertation's statements about its figure as
``[[claims]]``; each names a *test* on a *metric* at a grid point of one or two *series*::

    [[claims]]
    id = "3.4a"
    text = "at <L>/λ ≈ 2.5, ρ_l/ρ = 0.11 of long filaments (r = 5) make the network an order of
            magnitude stiffer than a monodisperse one"     # the dissertation's words and numbers
    test = "ratio"                        # ratio | greater | less | range | equal | trend
    metric = "G_over_G_affine"
    x = 2.5                               # grid point nearest this value of the plot's x metric (within 15 %)
    series = ["bidisperse r=5, ρl/ρ=0.11", "monodisperse"]
    expect = { lo = 5.0, hi = 20.0 }      # the band the words allow ("an order of magnitude")
    note = "…"                            # optional: the reason found when it differs

The samples are the per-seed values of ``metric`` at the chosen point (one network per
seed); list-valued metrics (Γ(r), G(γ)) are reduced per run first (``along`` + ``at_value``
interpolates log–log at one abscissa, ``reduce = "loglog_slope"`` over ``range`` fits a slope).
Two samples may come from different points of one series: ``at`` and ``at_value`` may be lists
with one entry per series (e.g. n_I = 0 against n_I = 240 at fixed L/λ). ``xvar`` replaces the
plot's x metric for ``x`` and ``trend``.

**The rule** (the same for every claim; :data:`RULES` states it in the report):

* fewer than :data:`MIN_SEEDS` seeds in any series → *insufficient data*, no verdict;
* ``greater``/``less`` (A vs B, or A vs ``expect.value``): one-sided Welch t-test at
  α = 0.05 (on log values with ``log = true``) → *reproduced* if significant in the
  stated direction, otherwise *differs*; ``differ``: the same, two-sided (a claimed
  dependence whose direction the text does not state);
* ``ratio``: mean(A)/mean(B) with a 95 % percentile bootstrap interval (10 000 resamples of
  the seeds, fixed RNG) → *reproduced* if the interval meets the band [lo, hi];
* ``range``: 95 % t-interval of mean(A) → *reproduced* if it meets [lo, hi];
* ``equal``: two one-sided tests: the 90 % Welch interval of (mean A − mean B)/mean B lies
  within ±``margin`` (default 0.1) → *reproduced*;
* ``paired = true`` (greater, less, differ, equal, ratio between two series that are the same
  networks, e.g. one lattice with and without bending): the series are matched seed by seed and
  the tests use the per-seed differences (a one-sample t statistic, n − 1 degrees of freedom)
  instead of Welch's two-sample statistic; the ratio's bootstrap resamples the seeds in pairs; fewer than :data:`MIN_SEEDS` common seeds →
  *insufficient data*;
* ``trend``: least-squares slope of the per-run values against the plot's x (log x with
  ``logx = true``) over the points in ``x_range`` → *reproduced* if its sign is the stated
  one with one-sided p < 0.05.

Every verdict carries the numbers it was decided on (mean, standard error, n, the seeds).
Nothing here tunes a parameter: a claim the model does not reproduce is reported as *differs*.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from semiflex.errors import ConfigError

MIN_SEEDS = 5
ALPHA = 0.05
TESTS = ("ratio", "greater", "less", "differ", "range", "equal", "trend")
REDUCTIONS = ("loglog_slope",)
_CLAIM_KEYS = {"id", "text", "test", "metric", "x", "xvar", "at", "series", "expect", "log", "logx", "x_range",
               "along", "at_value", "reduce", "range", "note", "margin", "paired"}

RULES = {
    "greater": "one-sided Welch t-test, α = 0.05",
    "less": "one-sided Welch t-test, α = 0.05",
    "differ": "two-sided Welch t-test, α = 0.05",
    "ratio": "95 % bootstrap interval of mean(A)/mean(B) meets the band",
    "range": "95 % t-interval of the mean meets the band",
    "equal": "TOST: 90 % Welch interval of the relative difference within ±margin",
    "trend": "least-squares slope has the stated sign, one-sided p < 0.05",
}

#: the rules of ``paired = true`` claims: the two series matched seed by seed (the same
#: networks), the t statistic of the per-seed differences (n − 1 degrees of freedom)
PAIRED_RULES = {
    "greater": "one-sided paired t-test (per-seed differences), α = 0.05",
    "less": "one-sided paired t-test (per-seed differences), α = 0.05",
    "differ": "two-sided paired t-test (per-seed differences), α = 0.05",
    "equal": "TOST: 90 % paired-t interval of the relative difference (per-seed differences) within ±margin",
    "ratio": "95 % bootstrap interval of mean(A)/mean(B), the seeds resampled in pairs, meets the band",
}


@dataclass(frozen=True)
class Claim:
    """One statement of the dissertation, as a test (see the module docstring)."""

    id: str
    text: str
    test: str
    metric: str
    series: tuple[str, ...] = ()
    x: float | None = None
    xvar: str | None = None
    at: tuple = ()  # one dict of exact grid values per series (the same dict for all if given once)
    expect: dict = field(default_factory=dict)
    log: bool = False
    logx: bool = False
    x_range: tuple[float, float] | None = None
    along: str | None = None
    at_value: tuple | None = None  # per series
    reduce: str | None = None
    range: tuple[float, float] | None = None
    margin: float = 0.1
    note: str = ""
    paired: bool = False


@dataclass(frozen=True)
class Sample:
    """Per-seed values of one series at one point."""

    series: str
    values: np.ndarray
    seeds: tuple
    x: float
    why: str = ""  # why there are no values, where that is not simply "no finished runs"
    left_out: int = 0  # values ≤ 0 left out of a claim on a log scale (they have no logarithm)

    @property
    def n(self) -> int:
        return int(self.values.size)

    @property
    def mean(self) -> float:
        return float(np.mean(self.values)) if self.n else float("nan")

    @property
    def sem(self) -> float:
        return float(np.std(self.values, ddof=1) / math.sqrt(self.n)) if self.n > 1 else float("nan")


@dataclass(frozen=True)
class Verdict:
    """The outcome of one claim: ``verdict`` is 'reproduced', 'differs' or 'insufficient data'."""

    claim: Claim
    verdict: str
    measured: str
    statistic: str
    samples: tuple[Sample, ...]

    @property
    def rule(self) -> str:
        return (PAIRED_RULES if self.claim.paired else RULES)[self.claim.test]


# ----------------------------------------------------------------------------- parsing
def _num(v, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ConfigError(f"{where} must be a finite number, got {v!r}")
    return float(v)


def _pair(v, where: str) -> tuple[float, float]:
    if not isinstance(v, list) or len(v) != 2:
        raise ConfigError(f"{where} must be a list [lo, hi], got {v!r}")
    lo, hi = _num(v[0], where), _num(v[1], where)
    if not lo < hi:
        raise ConfigError(f"{where} needs lo < hi, got {v!r}")
    return lo, hi


def parse_claims(raw, where: str, series_labels) -> tuple[Claim, ...]:
    """Validate the ``[[claims]]`` of a study file into :class:`Claim` objects."""
    if not isinstance(raw, list):
        raise ConfigError(f"{where}: [[claims]] must be an array of tables")
    out, ids = [], set()
    labels = set(series_labels)
    for i, c in enumerate(raw):
        w = f"{where}: claims[{i}]"
        if not isinstance(c, dict):
            raise ConfigError(f"{w} must be a table")
        bad = set(c) - _CLAIM_KEYS
        if bad:
            raise ConfigError(f"{w}: unknown key(s) {sorted(bad)}; allowed: {sorted(_CLAIM_KEYS)}")
        for k in ("id", "text", "test", "metric"):
            if not isinstance(c.get(k), str) or not c.get(k):
                raise ConfigError(f"{w}: '{k}' must be a non-empty string")
        if c["id"] in ids:
            raise ConfigError(f"{w}: duplicate claim id {c['id']!r}")
        ids.add(c["id"])
        test = c["test"]
        if test not in TESTS:
            raise ConfigError(f"{w}: test must be one of {TESTS}, got {test!r}")
        series = c.get("series", [])
        if not isinstance(series, list) or not all(isinstance(s, str) for s in series):
            raise ConfigError(f"{w}: series must be a list of series labels")
        unknown = [s for s in series if s not in labels]
        if unknown:
            raise ConfigError(f"{w}: unknown series {unknown}; the study's series are {sorted(labels)}")
        need = {"ratio": 2, "equal": 2, "range": 1, "trend": 1}.get(test)
        expect = c.get("expect", {})
        if not isinstance(expect, dict):
            raise ConfigError(f"{w}: expect must be a table")
        if test in ("greater", "less", "differ"):
            need = 1 if "value" in expect else 2
        if len(series) != need:
            raise ConfigError(f"{w}: test {test!r} needs {need} series, got {len(series)}")
        expect = {k: (_num(v, f"{w}: expect.{k}") if k != "sign" else v) for k, v in expect.items()}
        if test in ("ratio", "range") and not ({"lo", "hi"} <= set(expect) and expect["lo"] < expect["hi"]):
            raise ConfigError(f"{w}: test {test!r} needs expect = {{lo = .., hi = ..}} with lo < hi")
        if test == "trend" and expect.get("sign") not in ("+", "-"):
            raise ConfigError(f"{w}: test 'trend' needs expect = {{sign = \"+\"}} or {{sign = \"-\"}}")
        x = c.get("x")
        at = c.get("at", {})
        if isinstance(at, dict):
            at = [at] * max(len(series), 1)
        if not (isinstance(at, list) and len(at) == max(len(series), 1) and all(isinstance(a, dict) for a in at)):
            raise ConfigError(f"{w}: at must be a table of grid values, or a list of one table per series")
        av = c.get("at_value")
        if av is not None:
            av = av if isinstance(av, list) else [av] * max(len(series), 1)
            if len(av) != max(len(series), 1):
                raise ConfigError(f"{w}: at_value must be a number or a list of one number per series")
            av = tuple(_num(a, f"{w}: at_value") for a in av)
        reduce = c.get("reduce")
        if reduce is not None and reduce not in REDUCTIONS:
            raise ConfigError(f"{w}: reduce must be one of {REDUCTIONS}, got {reduce!r}")
        if (reduce or av is not None) and not isinstance(c.get("along"), str):
            raise ConfigError(f"{w}: a list-valued metric needs along = '<abscissa metric>'")
        if reduce and "range" not in c:
            raise ConfigError(f"{w}: reduce = {reduce!r} needs range = [lo, hi]")
        paired = c.get("paired", False)
        if not isinstance(paired, bool):
            raise ConfigError(f"{w}: paired must be true or false, got {paired!r}")
        if paired and (test not in ("greater", "less", "differ", "equal", "ratio") or len(series) != 2):
            raise ConfigError(f"{w}: paired = true compares two series seed by seed: it needs test greater, "
                              f"less, differ, equal or ratio and two series")
        margin = _num(c.get("margin", 0.1), f"{w}: margin")
        if not 0 < margin < 1:
            raise ConfigError(f"{w}: margin must lie in (0, 1), got {margin}")
        out.append(Claim(
            id=c["id"], text=c["text"], test=test, metric=c["metric"], series=tuple(series),
            x=None if x is None else _num(x, f"{w}: x"), xvar=c.get("xvar"), at=tuple(dict(a) for a in at),
            expect=expect,
            log=bool(c.get("log", False)), logx=bool(c.get("logx", False)),
            x_range=_pair(c["x_range"], f"{w}: x_range") if "x_range" in c else None,
            along=c.get("along"), at_value=av,
            reduce=reduce, range=_pair(c["range"], f"{w}: range") if "range" in c else None,
            margin=margin, note=str(c.get("note", "")), paired=paired))
    return tuple(out)


# ----------------------------------------------------------------------------- samples
def _run_value(row, claim: Claim, k: int = 0) -> float:
    """The claim's scalar for one run (a catalogue row as a dict) of its k-th series."""
    if claim.along is None:
        v = row.get(claim.metric)
        return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else float("nan")
    arrays = row.get("_arrays") or {}
    xs, ys = arrays.get(claim.along), arrays.get(claim.metric)
    if xs is None or ys is None:
        return float("nan")
    xs, ys = np.asarray(xs, float), np.asarray(ys, float)
    ok = np.isfinite(xs) & np.isfinite(ys) & (xs > 0)
    xs, ys = xs[ok], ys[ok]
    if claim.reduce == "loglog_slope":
        lo, hi = claim.range
        m = (xs >= lo) & (xs <= hi)
        if m.sum() < 3 or np.any(ys[m] <= 0):  # no log of a non-positive value: no slope
            return float("nan")
        return float(np.polyfit(np.log(xs[m]), np.log(ys[m]), 1)[0])
    at = claim.at_value[k]
    if xs.size < 2 or not (xs.min() <= at <= xs.max()):
        return float("nan")
    o = np.argsort(xs)
    xs, ys = xs[o], ys[o]
    if np.all(ys > 0):  # log–log interpolation for positive curves (Γ(r), moduli)
        return float(np.exp(np.interp(np.log(at), np.log(xs), np.log(ys))))
    return float(np.interp(np.log(at), np.log(xs), ys))  # signed curves (correlations): linear in y


def _point_cols(df):
    return [c for c in df.columns if c.startswith("point.") and c not in ("point.seed", "point.series")]


def pd_mean(d, col: str) -> float:
    """Mean of a scalar column (NaN if absent or empty)."""
    if col not in d.columns or not len(d):
        return float("nan")
    v = np.asarray(d[col].tolist(), dtype=object)
    v = np.array([float(a) if isinstance(a, (int, float)) else np.nan for a in v])
    return float(np.nanmean(v)) if np.isfinite(v).any() else float("nan")


def _select(d, at: dict):
    """Rows of ``d`` at the exact grid values ``at`` (keys with or without 'point.')."""
    for k, v in at.items():
        col = k if k.startswith("point.") else f"point.{k}"
        if col not in d.columns:
            return d.iloc[0:0]
        d = d[d[col].apply(lambda a, v=v: a == v if not isinstance(a, float) or not isinstance(v, (int, float))
                           else math.isclose(a, v, rel_tol=1e-12))]
    return d


#: a claim's ``x`` selects a series' nearest grid point only if its mean x metric lies within this
#: fraction of x (grid values are targets; the measured <L>/λ scatters ~2 % about them)
X_MATCH_RTOL = 0.15


def samples(df, claim: Claim, x_metric: str) -> list[Sample]:
    """Per-seed samples of each of the claim's series at its point (``x`` nearest, or ``at``)."""
    x_metric = claim.xvar or x_metric
    done = df[df["status"] == "done"] if len(df) else df
    out = []
    for j, label in enumerate(claim.series):
        d = done[done["point.series"] == label] if len(done) else done
        if len(d) == 0:
            out.append(Sample(label, np.zeros(0), (), float("nan")))
            continue
        d = _select(d, claim.at[j] if claim.at else {})
        pcols = _point_cols(d)
        if claim.x is not None and len(d):
            xcol = d[x_metric] if x_metric in d.columns else None
            xm = None if xcol is None else (d.groupby(pcols, dropna=False)[x_metric].transform("mean")
                                            if pcols else xcol)
            if xm is None or not np.isfinite(xm.astype(float)).any():
                out.append(Sample(label, np.zeros(0), (), float("nan"), f"no value of {x_metric} to place x"))
                continue
            best = (xm.astype(float) - claim.x).abs()
            near = float(xm[best == best.min()].iloc[0])
            if abs(near - claim.x) > X_MATCH_RTOL * abs(claim.x):
                # the nearest point is not at the claim's x (a series that does not reach it, or an
                # x metric other than the claim's variable): comparing there would compare unlike points
                out.append(Sample(label, np.zeros(0), (), near,
                                  f"no point near {x_metric} = {claim.x:g} (nearest {near:.3g})"))
                continue
            d = d[best == best.min()]
        elif pcols and len(d) and len(d[pcols].drop_duplicates()) > 1:
            raise ConfigError(f"claim {claim.id}: series {label!r} has {len(d[pcols].drop_duplicates())} grid "
                              f"points; the claim must name one (x = … or at = {{…}})")
        if "point.seed" in d.columns:
            # in seed order: the bootstrap resamples by position, so a verdict's interval must not
            # depend on the order in which the catalogue returns the runs (it moved 104 → 103)
            d = d.sort_values("point.seed", kind="stable")
        vals = np.array([_run_value(r, claim, j) for r in d.to_dict("records")], float)
        seeds = tuple(d["point.seed"].tolist()) if "point.seed" in d.columns else ()
        ok = np.isfinite(vals)
        xv = float(pd_mean(d, x_metric))
        out.append(Sample(label, vals[ok], tuple(s for s, k in zip(seeds, ok) if k), xv))
    return out


def trend_sample(df, claim: Claim, x_metric: str) -> tuple[np.ndarray, np.ndarray, tuple]:
    """(x, value, seeds) of every run of the claim's one series within ``x_range``."""
    x_metric = claim.xvar or x_metric
    done = df[df["status"] == "done"] if len(df) else df
    d = done[done["point.series"] == claim.series[0]] if len(done) else done
    d = _select(d, claim.at[0] if claim.at else {})
    recs = d.to_dict("records")
    x = np.array([float(r.get(x_metric, np.nan)) for r in recs])
    y = np.array([_run_value(r, claim) for r in recs])
    ok = np.isfinite(x) & np.isfinite(y)
    if claim.x_range is not None:
        ok &= (x >= claim.x_range[0]) & (x <= claim.x_range[1])
    seeds = tuple(r.get("point.seed") for r, k in zip(recs, ok) if k)
    return x[ok], y[ok], seeds


# ----------------------------------------------------------------------------- tests
def _welch(a: np.ndarray, b: np.ndarray):
    """(difference of means, its standard error, Welch–Satterthwaite degrees of freedom)."""
    va, vb = a.var(ddof=1) / a.size, b.var(ddof=1) / b.size
    se = math.sqrt(va + vb)
    df = (va + vb) ** 2 / (va**2 / (a.size - 1) + vb**2 / (b.size - 1)) if se > 0 else float("inf")
    return float(a.mean() - b.mean()), se, df


def _paired(a: Sample, b: Sample):
    """The values of two samples matched by seed: (values of a, values of b, seeds), or a
    sentence saying why they cannot be paired (a sample without seeds, or a seed twice)."""
    for s in (a, b):
        if len(s.seeds) != s.n:
            return f"{s.series}: runs without a seed cannot be paired"
        if len(set(s.seeds)) != s.n:
            return f"{s.series}: a seed occurs more than once at this point, the pairs are ambiguous"
    vb = dict(zip(b.seeds, b.values))
    common = tuple(sorted(k for k in a.seeds if k in vb))
    va = dict(zip(a.seeds, a.values))
    return (np.array([va[k] for k in common], float), np.array([vb[k] for k in common], float), common)


def _one_sample(d: np.ndarray):
    """(mean of d, its standard error, n − 1 degrees of freedom): the paired form of :func:`_welch`."""
    return float(d.mean()), float(d.std(ddof=1) / math.sqrt(d.size)), d.size - 1


def _fmt(s: Sample, log: bool = False) -> str:
    """'series: mean ± s.e. (n = …, x = …)', with words instead of NaN where there is no number."""
    if s.n == 0:
        return f"{s.series}: {s.why or 'no finished runs'}"
    sem = f"{s.sem:.2g}" if math.isfinite(s.sem) else "–"
    at = f", x = {s.x:.3g}" if math.isfinite(s.x) else ""
    return f"{s.series}: {s.mean:.3g} ± {sem} (n = {s.n}{at}{_left_out(s.left_out, ', ')})"


def _left_out(n: int, sep: str = " ") -> str:
    """What a log-scale claim says of its values ≤ 0 (none: nothing)."""
    return f"{sep}{n} run(s) ≤ 0 left out of the log scale" if n else ""


def _positive(s: Sample) -> Sample:
    """``s`` without its values ≤ 0 (counted in ``left_out``): a claim on a log scale compares
    logarithms, and a zero (a floppy network's G) or a negative value has none."""
    keep = s.values > 0
    if keep.all():
        return s
    seeds = tuple(k for k, ok in zip(s.seeds, keep) if ok) if len(s.seeds) == s.n else s.seeds
    return Sample(s.series, s.values[keep], seeds, s.x, s.why, s.left_out + int((~keep).sum()))


def evaluate(claim: Claim, df, x_metric: str, min_seeds: int = MIN_SEEDS) -> Verdict:
    """Apply the rule of the module docstring to one claim."""
    from scipy import stats

    if claim.test == "trend":
        x, y, seeds = trend_sample(df, claim, x_metric)  # (claim.xvar overrides x_metric)
        keep = (y > 0 if claim.log else np.ones(y.size, bool)) & (x > 0 if claim.logx else True)
        n_out = int((~keep).sum())
        x, y, seeds = x[keep], y[keep], tuple(k for k, ok in zip(seeds, keep) if ok)
        smp = Sample(claim.series[0], y, seeds, float("nan"), left_out=n_out)
        n_pts = len(np.unique(np.round(x, 12)))
        out = f" ({_left_out(n_out, '')})" if n_out else ""
        if y.size < min_seeds or n_pts < 3:
            return Verdict(claim, "insufficient data", f"{y.size} runs at {n_pts} points{out}", "", (smp,))
        xx = np.log(x) if claim.logx else x
        yy = np.log(y) if claim.log else y
        r = stats.linregress(xx, yy)
        t = r.slope / r.stderr if r.stderr > 0 else math.copysign(math.inf, r.slope)
        p = stats.t.sf(t if claim.expect["sign"] == "+" else -t, y.size - 2)
        ok = p < ALPHA
        if not (math.isfinite(r.slope) and math.isfinite(p)):  # no number, no verdict
            return Verdict(claim, "insufficient data", f"{y.size} runs at {n_pts} points{out}",
                           "the least-squares slope is not a number", (smp,))
        return Verdict(claim, "reproduced" if ok else "differs",
                       f"slope {r.slope:.3g} ± {r.stderr:.2g} over {y.size} runs at {n_pts} points{out}",
                       f"one-sided p = {p:.2g}", (smp,))
    smp = samples(df, claim, x_metric)
    if claim.log and claim.test in ("greater", "less", "differ"):  # the tests on logarithms
        smp = [_positive(s) for s in smp]
    if any(s.n < min_seeds for s in smp):
        return Verdict(claim, "insufficient data", "; ".join(_fmt(s) for s in smp),
                       f"needs ≥ {min_seeds} seeds per series", tuple(smp))
    tr = np.log if claim.log else (lambda v: v)
    a = tr(smp[0].values)
    measured = "; ".join(_fmt(s) for s in smp)
    pairs = None
    if claim.paired:
        pairs = _paired(smp[0], smp[1])
        if isinstance(pairs, str):
            return Verdict(claim, "insufficient data", measured, pairs, tuple(smp))
        if len(pairs[2]) < min_seeds:
            return Verdict(claim, "insufficient data", measured,
                           f"{len(pairs[2])} seeds in both series; needs ≥ {min_seeds} pairs", tuple(smp))
        measured += f"; paired on seeds {', '.join(map(str, pairs[2]))}"
    name = "paired t" if pairs is not None else "Welch t"
    if claim.test in ("greater", "less", "differ"):
        sign = -1.0 if claim.test == "less" else 1.0
        if pairs is not None:
            diff, se, dof = _one_sample(tr(pairs[0]) - tr(pairs[1]))
        elif len(smp) == 2:
            diff, se, dof = _welch(a, tr(smp[1].values))
        else:
            ref = tr(np.array(claim.expect["value"]))
            diff, se, dof = float(a.mean() - ref), float(a.std(ddof=1) / math.sqrt(a.size)), a.size - 1
        if se > 0:
            t = sign * diff / se
        else:  # no scatter: the sign of the difference decides; no difference is no evidence
            t = math.copysign(math.inf, sign * diff) if diff != 0 else 0.0
        p = float(stats.t.sf(t, dof)) if claim.test != "differ" else float(2 * stats.t.sf(abs(t), dof))
        if not math.isfinite(p):  # no number, no verdict
            return Verdict(claim, "insufficient data", measured, f"{name} statistic is not a number", tuple(smp))
        side = "two-sided" if claim.test == "differ" else "one-sided"
        return Verdict(claim, "reproduced" if p < ALPHA else "differs", measured,
                       f"{name} = {t:.2f}, {side} p = {p:.2g}", tuple(smp))
    if claim.test == "ratio":
        va, vb = (pairs[0], pairs[1]) if pairs is not None else (smp[0].values, smp[1].values)
        rng = np.random.default_rng(0)
        ia = rng.integers(0, va.size, size=(10_000, va.size))
        # paired: one draw of seeds for both series, so the network-to-network scatter they share cancels
        ib = ia if pairs is not None else rng.integers(0, vb.size, size=(10_000, vb.size))
        with np.errstate(divide="ignore", invalid="ignore"):
            boot = va[ia].mean(axis=1) / vb[ib].mean(axis=1)
            ratio = float(np.float64(va.mean()) / vb.mean())
        lo, hi = np.percentile(boot, [2.5, 97.5])
        if np.isnan([lo, hi, ratio]).any():  # 0/0: no number, no verdict
            return Verdict(claim, "insufficient data", measured, "the ratio of the means is not a number (0/0)",
                           tuple(smp))
        ok = hi >= claim.expect["lo"] and lo <= claim.expect["hi"]
        return Verdict(claim, "reproduced" if ok else "differs", measured + f"; ratio {ratio:.3g}",
                       f"95 % interval [{lo:.3g}, {hi:.3g}] vs band [{claim.expect['lo']:g}, "
                       f"{claim.expect['hi']:g}]", tuple(smp))
    if claim.test == "range":
        s0 = smp[0]
        h = float(stats.t.ppf(0.975, s0.n - 1)) * s0.sem
        lo, hi = s0.mean - h, s0.mean + h
        ok = hi >= claim.expect["lo"] and lo <= claim.expect["hi"]
        return Verdict(claim, "reproduced" if ok else "differs", measured,
                       f"95 % interval [{lo:.3g}, {hi:.3g}] vs band [{claim.expect['lo']:g}, "
                       f"{claim.expect['hi']:g}]", tuple(smp))
    # equal: TOST on the relative difference
    if pairs is not None:
        b = pairs[1]
        diff, se, dof = _one_sample(pairs[0] - b)
    else:
        b = smp[1].values
        diff, se, dof = _welch(smp[0].values, b)
    ref = float(np.mean(b))
    if not (ref != 0 and math.isfinite(ref) and math.isfinite(diff) and math.isfinite(se)):
        return Verdict(claim, "insufficient data", measured,
                       f"the relative difference is not defined (mean of {claim.series[1]} = {ref:.3g})",
                       tuple(smp))
    h = float(stats.t.ppf(0.95, dof)) * se if math.isfinite(dof) else 1.645 * se
    lo, hi = (diff - h) / ref, (diff + h) / ref
    ok = -claim.margin < lo and hi < claim.margin
    return Verdict(claim, "reproduced" if ok else "differs", measured,
                   f"relative difference {diff / ref:+.3g}, 90 % {'paired ' if pairs is not None else ''}"
                   f"interval [{lo:+.3g}, {hi:+.3g}] vs ±{claim.margin:g}", tuple(smp))


# ----------------------------------------------------------------------------- report
def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def report_rows(study, df, min_seeds: int = MIN_SEEDS) -> list[Verdict]:
    """Verdicts of every claim of ``study`` on its runs table ``df``."""
    x = study.plot.get("x", "L_over_lambda")
    return [evaluate(c, df, x, min_seeds) for c in study.claims]


def claims_markdown(verdicts) -> list[str]:
    """Markdown table rows (no header) of verdicts, one per claim."""
    lines = []
    for v in verdicts:
        seeds = sorted({s for smp in v.samples for s in smp.seeds}, key=str)
        note = f" — {v.claim.note}" if v.claim.note and v.verdict == "differs" else ""
        lines.append(f"| {v.claim.id} | {_cell(v.claim.text)} | {_cell(v.measured)} | seeds "
                     f"{','.join(map(str, seeds)) or '–'} | {_cell(v.rule)}; {_cell(v.statistic)} | "
                     f"**{v.verdict}**{_cell(note)} |")
    return lines


CLAIMS_HEADER = ["| claim | the dissertation | semiflex (mean ± s.e.) | seeds | rule; statistic | verdict |",
                 "|---|---|---|---|---|---|"]
#: the header of a study that is not a figure of the dissertation (its claims come from the literature
#: or the issue that asked for it: the study file's text says whose)
STATEMENT_HEADER = ["| claim | statement | semiflex (mean ± s.e.) | seeds | rule; statistic | verdict |",
                    "|---|---|---|---|---|---|"]


def figure_order(study) -> tuple:
    """Sort key: dissertation figure number ("3.4" → (3, 4)), then name."""
    try:
        return tuple(int(p) for p in str(study.figure).split(".")) + (study.name,)
    except ValueError:
        return (999, study.name)


def _short(code) -> str:
    return "unrecorded" if code is None else str(code)[:12]


def _code_counts(df) -> dict:
    """{code identity (None: not recorded): number of runs} of a run table, most runs first."""
    if not len(df) or "code" not in df.columns:
        return {}
    vc = df["code"].astype(object).where(df["code"].notna(), None).value_counts(dropna=False)
    return {(None if (k is None or k != k) else k): int(n) for k, n in vc.items()}


def reproduction_markdown(entries, preset: str, command: str, appendices=()) -> str:
    """The reproduction report: one row per claim of every study, grouped by figure.

    ``entries``: (study, runs DataFrame, figure paths relative to the report) per study;
    ``appendices``: (title, markdown) sections added verbatim (e.g. Chapter 6 measurements).
    """
    from semiflex.provenance import code_version, linear_solver, study_code_identity

    current = study_code_identity()
    total = {"reproduced": 0, "differs": 0, "insufficient data": 0}
    body = []
    mixed = False
    for study, df, figs in sorted(entries, key=lambda e: figure_order(e[0])):
        n_done = int((df["status"] == "done").sum()) if len(df) else 0
        n_fail = int((df["status"] == "failed").sum()) if len(df) else 0
        codes = _code_counts(df)
        mixed = mixed or any(c != current for c in codes)
        body += [f"### Fig. {study.figure}: {study.title}", "",
                 f"Study `{study.name}`, preset `{preset}`: {len(study.runs)} runs, {n_done} done, "
                 f"{n_fail} failed (not rigid or unconverged; reasons in the study report)."
                 + ("".join(f" [{p}]({p})" for p in figs) if figs else ""), ""]
        if codes and set(codes) != {current}:
            body += ["Computed by " + ", ".join(
                f"`{_short(c)}` ({n} run{'s' if n != 1 else ''})" for c, n in codes.items()) + ".", ""]
        verdicts = report_rows(study, df)
        for v in verdicts:
            total[v.verdict] += 1
        if verdicts:
            body += CLAIMS_HEADER + claims_markdown(verdicts) + [""]
        else:
            body += ["No claim of this figure is stated as a test yet.", ""]
    if mixed:
        code = (f"**Code.** The runs shown were computed by more than one version of the code "
                f"(`--any-code`: each run matched by its configuration, the one finished last where "
                f"several versions computed it); each figure names the code identities of its runs "
                f"(the first 12 hex digits of the SHA-256 of the modules a study run executes). This "
                f"report was written by `{code_version()}`, linear solver `{linear_solver()['backend']}`.")
    else:
        code = (f"**Code.** Every run shown was computed by semiflex `{code_version()}` (version + SHA-256 of "
                f"the modules a study run executes; a run of other code is not shown), linear solver "
                f"`{linear_solver()['backend']}` where this report was written.")
    head = [f"# Reproduction of the dissertation's figures (preset `{preset}`)", "",
            f"Generated by `{command}` from the results catalogue; do not edit by hand "
            f"(the `note` of a claim in its study file is where a reason found for a difference goes).", "",
            code, "",
            "**Rule.** Each claim is a test on per-seed values (one network per seed) at the stated point: "
            + "; ".join(f"*{k}*: {v}" for k, v in RULES.items())
            + "; with *paired = true* (two series that are the same networks): "
            + "; ".join(f"*{k}*: {v}" for k, v in PAIRED_RULES.items())
            + f". Fewer than {MIN_SEEDS} seeds in a series gives *insufficient data* and no verdict. "
            "A claim that does not pass is reported as *differs*, with its numbers; nothing is tuned.", "",
            f"**Summary:** {total['reproduced']} reproduced, {total['differs']} differ, "
            f"{total['insufficient data']} without enough data.", ""]
    tail = []
    for title, md in appendices:
        tail += [f"## {title}", "", md.strip(), ""]
    return "\n".join(head + ["## Figures of Chapters 3–5", ""] + body + tail) + "\n"


def appendix_from_note(path) -> tuple[str, str]:
    """(title, markdown) of a results note for the report: its title, its **Verdict.**
    paragraph and its tables of statements and verdicts (sections whose heading contains
    'verdict'), with a link to the whole note."""
    from pathlib import Path

    text = Path(path).read_text(encoding="utf-8")
    lines = text.splitlines()
    title = next((ln.lstrip("# ").strip() for ln in lines if ln.startswith("# ")), Path(path).stem)
    out, keep = [], False
    i = text.find("**Verdict.**")
    if i >= 0:  # the verdict and what follows it, up to the next section
        j = text.find("\n## ", i)
        out += [text[i:j if j >= 0 else len(text)].strip(), ""]
    for ln in lines:
        if ln.startswith("## "):
            keep = "verdict" in ln.lower()
        if keep:
            out.append(ln)
    out += ["", f"The measurements, commands and seeds behind every entry: [{Path(path).name}]({Path(path).name})."]
    return title, "\n".join(out)
