"""The claim rule of semiflex.reproduction against scipy's own tests on synthetic run tables."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from semiflex.errors import ConfigError
from semiflex.reproduction import evaluate, parse_claims

SERIES = ["A", "B"]


def table(values: dict, x_of_point: dict | None = None, arrays: dict | None = None) -> pd.DataFrame:
    """A catalogue-like frame: values[series][point] = list of per-seed metric values."""
    recs = []
    for s, pts in values.items():
        for pt, vals in pts.items():
            for seed, v in enumerate(vals, start=1):
                rec = {"id": f"{s}-{pt}-{seed}", "status": "done", "point.series": s, "point.seed": seed,
                       "point.p": pt, "m": v, "xm": (x_of_point or {}).get(pt, float(pt)),
                       "_arrays": (arrays or {}).get((s, pt, seed), {})}
                recs.append(rec)
    return pd.DataFrame.from_records(recs)


def claim(**kw):
    base = {"id": "c", "text": "t", "metric": "m"}
    base.update(kw)
    return parse_claims([base], "test", SERIES)[0]


rng = np.random.default_rng(3)
A = list(10 + rng.normal(0, 1, 6))
B = list(1 + rng.normal(0, 0.1, 6))


def test_greater_matches_welch_and_direction():
    df = table({"A": {2: A}, "B": {2: B}})
    v = evaluate(claim(test="greater", series=["A", "B"], x=2), df, "xm")
    p = stats.ttest_ind(A, B, equal_var=False, alternative="greater").pvalue
    assert v.verdict == "reproduced" and f"p = {p:.2g}" in v.statistic
    v2 = evaluate(claim(test="greater", series=["B", "A"], x=2), df, "xm")
    assert v2.verdict == "differs"
    p2 = stats.ttest_ind(B, A, equal_var=False, alternative="greater").pvalue
    assert f"p = {p2:.2g}" in v2.statistic
    # against a value, on logs
    v3 = evaluate(claim(test="less", series=["B"], x=2, log=True, expect={"value": 2.0}), df, "xm")
    p3 = stats.ttest_1samp(np.log(B), np.log(2.0), alternative="less").pvalue
    assert v3.verdict == "reproduced" and f"p = {p3:.2g}" in v3.statistic


def test_ratio_band():
    df = table({"A": {2: A}, "B": {2: B}})
    r = np.mean(A) / np.mean(B)
    assert 8 < r < 12
    assert evaluate(claim(test="ratio", series=["A", "B"], x=2, expect={"lo": 5, "hi": 20}), df, "xm").verdict == "reproduced"
    v = evaluate(claim(test="ratio", series=["A", "B"], x=2, expect={"lo": 50, "hi": 100}), df, "xm")
    assert v.verdict == "differs" and f"ratio {r:.3g}" in v.measured


def test_range_equal_trend():
    df = table({"A": {2: A, 5: [x * 1.02 for x in A]}, "B": {2: B, 5: B}})
    assert evaluate(claim(test="range", series=["A"], x=2, expect={"lo": 9, "hi": 11}), df, "xm").verdict == "reproduced"
    assert evaluate(claim(test="range", series=["A"], x=2, expect={"lo": 20, "hi": 30}), df, "xm").verdict == "differs"
    # A at 5 is 2 % above A at 2: equal within 10 %, not within 0.5 %
    same = claim(test="equal", series=["A", "A"], at={"p": 5}, margin=0.1)
    C = list(10 + np.random.default_rng(7).normal(0, 0.1, 6))
    df2 = table({"A": {5: [x * 1.02 for x in C]}, "B": {5: C}})
    eq = parse_claims([{"id": "e", "text": "t", "metric": "m", "test": "equal", "series": ["A", "B"],
                        "at": {"p": 5}, "margin": 0.1}], "t", SERIES)[0]
    assert evaluate(eq, df2, "xm").verdict == "reproduced"
    tight = parse_claims([{"id": "e", "text": "t", "metric": "m", "test": "equal", "series": ["A", "B"],
                           "at": {"p": 5}, "margin": 0.005}], "t", SERIES)[0]
    assert evaluate(tight, df2, "xm").verdict == "differs"
    assert same.at == ({"p": 5}, {"p": 5})
    up = table({"A": {1: [1.0, 1.1, 0.9, 1.05, 0.95], 2: [2.0, 2.1, 1.9, 2.05, 1.95], 4: [4, 4.2, 3.8, 4.1, 3.9]}})
    assert evaluate(claim(test="trend", series=["A"], expect={"sign": "+"}), up, "xm").verdict == "reproduced"
    assert evaluate(claim(test="trend", series=["A"], expect={"sign": "-"}), up, "xm").verdict == "differs"


def test_insufficient_seeds_give_no_verdict():
    df = table({"A": {2: A[:4]}, "B": {2: B}})
    v = evaluate(claim(test="greater", series=["A", "B"], x=2), df, "xm")
    assert v.verdict == "insufficient data" and "n = 4" in v.measured


def test_nearest_point_by_x_metric():
    # grid point 7 has mean x-metric 2.4, point 3 has 3.1: x = 2.5 picks point 7
    df = table({"A": {7: A, 3: [100.0] * 6}, "B": {7: B, 3: [0.0] * 6}}, x_of_point={7: 2.4, 3: 3.1})
    v = evaluate(claim(test="greater", series=["A", "B"], x=2.5), df, "xm")
    assert v.samples[0].values.tolist() == A and v.samples[0].x == pytest.approx(2.4)


def test_list_metrics_interpolated_and_slope():
    r = np.geomspace(0.1, 10, 20)
    arrays = {("A", 1, s): {"r": r.tolist(), "m": (s * r ** -1.0).tolist()} for s in range(1, 6)}
    df = table({"A": {1: [0.0] * 5}}, arrays=arrays)
    c = parse_claims([{"id": "g", "text": "t", "metric": "m", "test": "range", "series": ["A"], "x": 1,
                       "along": "r", "at_value": 2.0, "expect": {"lo": 0, "hi": 10}}], "t", SERIES)[0]
    v = evaluate(c, df, "xm")
    np.testing.assert_allclose(v.samples[0].values, np.arange(1, 6) / 2.0, rtol=1e-12)
    s = parse_claims([{"id": "s", "text": "t", "metric": "m", "test": "less", "series": ["A"], "x": 1,
                       "along": "r", "reduce": "loglog_slope", "range": [0.2, 5.0], "expect": {"value": -0.5}}],
                     "t", SERIES)[0]
    v = evaluate(s, df, "xm")
    np.testing.assert_allclose(v.samples[0].values, -1.0, atol=1e-12)


@pytest.mark.parametrize("bad, match", [
    ({"test": "ratio", "series": ["A", "B"], "x": 1}, "expect"),
    ({"test": "greater", "series": ["A", "Z"], "x": 1}, "unknown series"),
    ({"test": "nonsense", "series": ["A"], "x": 1}, "test must be one of"),
    ({"test": "trend", "series": ["A"], "expect": {"sign": "up"}}, "sign"),
    ({"test": "greater", "series": ["A", "B"], "x": 1, "colour": 1}, "unknown key"),
])
def test_bad_claims_are_refused(bad, match):
    with pytest.raises(ConfigError, match=match):
        parse_claims([{"id": "c", "text": "t", "metric": "m", **bad}], "study.toml", SERIES)


def test_two_points_of_one_series_and_two_sided():
    # series A at grid point 1 vs the same series at point 9 (e.g. n_I = 0 vs n_I = max)
    df = table({"A": {1: B, 9: A}})
    c = parse_claims([{"id": "p", "text": "t", "metric": "m", "test": "greater", "series": ["A", "A"],
                       "at": [{"p": 9}, {"p": 1}]}], "t", ["A"])[0]
    v = evaluate(c, df, "xm")
    assert v.verdict == "reproduced" and v.samples[0].values.tolist() == A and v.samples[1].values.tolist() == B
    d = parse_claims([{"id": "d", "text": "t", "metric": "m", "test": "differ", "series": ["A", "A"],
                       "at": [{"p": 1}, {"p": 9}]}], "t", ["A"])[0]
    v = evaluate(d, df, "xm")
    p = stats.ttest_ind(B, A, equal_var=False).pvalue
    assert v.verdict == "reproduced" and f"two-sided p = {p:.2g}" in v.statistic
    same = table({"A": {1: A, 9: [x + 1e-3 for x in A]}})
    assert evaluate(d, same, "xm").verdict == "differs"


def test_a_claim_must_name_its_point_when_a_series_has_several():
    df = table({"A": {1: A, 2: A}, "B": {1: B, 2: B}})
    c = claim(test="greater", series=["A", "B"])
    with pytest.raises(ConfigError, match="must name one"):
        evaluate(c, df, "xm")
    one = table({"A": {1: A}, "B": {1: B}})
    assert evaluate(c, one, "xm").verdict == "reproduced"


def test_signed_curves_keep_their_negative_values():
    """A curve that crosses zero (a correlation) is interpolated linearly in y, not dropped."""
    g = [0.01, 0.02, 0.05]
    arrays = {("A", 1, s): {"g": g, "m": [-0.2 - 0.01 * s, 0.1, -0.05 * s]} for s in range(1, 6)}
    df = table({"A": {1: [0.0] * 5}}, arrays=arrays)
    c = parse_claims([{"id": "n", "text": "t", "metric": "m", "test": "less", "series": ["A"],
                       "along": "g", "at_value": 0.05, "expect": {"value": 0.0}}], "t", ["A"])[0]
    v = evaluate(c, df, "xm")
    np.testing.assert_allclose(v.samples[0].values, [-0.05 * s for s in range(1, 6)])
    assert v.verdict == "reproduced"


@pytest.mark.slow
def test_reproduce_command_one_json_document_and_report(tmp_path, capsys):
    """`semiflex reproduce STUDY --report R --json`: runs, plots, tests the claims and prints
    exactly one JSON document; `reproduce all --no-run` plots and reports every study file
    without computing anything."""
    import json

    from semiflex.cli import main
    from test_study import write_study

    p = write_study(tmp_path, seeds="[1, 2, 3, 4, 5]", targets="[6.0]")
    p.write_text(p.read_text() + '\n[[claims]]\nid = "t1"\ntext = "rigid"\ntest = "greater"\n'
                 'metric = "G_over_G_affine"\nseries = ["tiny"]\nx = 6.0\nexpect = { value = 0.0 }\n')
    rep = tmp_path / "reproduction.md"
    res = tmp_path / "res"
    assert main(["reproduce", str(p), "--results", str(res), "--workers", "1", "--report", str(rep), "--json"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1
    d = json.loads(out[0])
    assert d["studies"][0]["done"] == 5 and d["reproduction_report"] == str(rep)
    text = rep.read_text()
    assert "| t1 |" in text and "**reproduced**" in text and "seeds 1,2,3,4,5" in text
    assert "1 reproduced, 0 differ, 0 without enough data" in text
    # every study file of the repository loads, plots (empty) and reports without running
    all_rep = tmp_path / "all.md"
    assert main(["reproduce", "all", "--preset", "full", "--no-run", "--results", str(tmp_path / "empty"),
                 "--report", str(all_rep), "--json"]) == 0
    d = json.loads(capsys.readouterr().out.strip())
    import re

    assert len(d["studies"]) >= 20 and not re.search(r"\bnan\b", all_rep.read_text(), re.I)


def test_x_far_from_every_point_gives_no_verdict():
    # the nearest point of B lies at x-metric 0.9 while the claim asks for 3.5 (a series that does not
    # reach x, or an x metric other than the claim's variable): comparing there compares unlike points
    df = table({"A": {1: A}, "B": {1: B}}, x_of_point={1: 3.5})
    df.loc[df["point.series"] == "B", "xm"] = 0.9
    v = evaluate(claim(test="greater", series=["A", "B"], x=3.5), df, "xm")
    assert v.verdict == "insufficient data" and "nearest 0.9" in v.measured
    # a series without the x metric at all says so instead of "no finished runs"
    df["xm"] = np.where(df["point.series"] == "B", np.nan, df["xm"])
    v = evaluate(claim(test="greater", series=["A", "B"], x=3.5), df, "xm")
    assert v.verdict == "insufficient data" and "no value of xm" in v.measured
    # within 15 % of x it is still that point
    df["xm"] = 3.1
    assert evaluate(claim(test="greater", series=["A", "B"], x=3.5), df, "xm").verdict == "reproduced"


def test_any_code_report_shows_runs_of_other_code_and_names_it(tmp_path, capsys):
    """Runs stored by an earlier code version are not shown by default (their ids hash that
    code). ``reproduce --no-run --any-code`` matches them by configuration, takes the one
    finished last where two versions computed the same run, and the report names each
    figure's code identities; --any-code with a run is refused."""
    import json
    import sqlite3

    from semiflex.cli import main
    from semiflex.study import load_study, study_table
    from test_study import write_study

    p = write_study(tmp_path, seeds="[1, 2, 3]", targets="[6.0]")
    p.write_text(p.read_text() + '\n[[claims]]\nid = "t1"\ntext = "rigid"\ntest = "greater"\n'
                 'metric = "G_over_G_affine"\nseries = ["tiny"]\nx = 6.0\nexpect = { value = 0.0 }\n')
    res = tmp_path / "res"
    assert main(["reproduce", str(p), "--results", str(res), "--workers", "1", "--json"]) == 0
    capsys.readouterr()
    study = load_study(p)
    con = sqlite3.connect(str(res / "tiny" / "catalogue.sqlite"))
    rows = con.execute("SELECT id, metrics, finished FROM runs").fetchall()
    assert len(rows) == 3
    # rewrite the rows as computed by two other code versions: "a…" for every run, and a later
    # "b…" recomputation of one run whose G differs (the row the table must show for that run)
    for i, (rid, metrics, fin) in enumerate(rows):
        m = json.loads(metrics)
        m["provenance"]["study_code_sha256"] = "a" * 64
        con.execute("UPDATE runs SET id = ?, metrics = ?, finished = ? WHERE id = ?",
                    ("old" + rid[3:], json.dumps(m), 1000.0 + i, rid))
        if i == 0:
            m2 = dict(m, provenance=dict(m["provenance"], study_code_sha256="b" * 64), G=m["G"] * 2)
            con.execute("INSERT INTO runs SELECT ?, study, point, params, status, reason, ?, wall_s, h5, ? "
                        "FROM runs WHERE id = ?", ("new" + rid[3:], json.dumps(m2), 2000.0, "old" + rid[3:]))
            G_new = m2["G"]
    con.commit()
    con.close()
    assert len(study_table(study, res)) == 0  # nothing of the current code
    df = study_table(study, res, any_code=True)
    assert len(df) == 3 and sorted(df["code"].str[0]) == ["a"] * 2 + ["b"]
    assert df.loc[df["code"].str.startswith("b"), "G"].item() == G_new
    rep = tmp_path / "rep.md"
    assert main(["reproduce", str(p), "--results", str(res), "--no-run", "--report", str(rep), "--json"]) == 0
    capsys.readouterr()
    assert "0 done" in rep.read_text() and "Every run shown was computed by" in rep.read_text()
    assert main(["reproduce", str(p), "--results", str(res), "--no-run", "--any-code", "--report", str(rep),
                 "--json"]) == 0
    capsys.readouterr()
    text = rep.read_text()
    assert "3 done" in text and "more than one version of the code" in text
    assert "`aaaaaaaaaaaa` (2 runs), `bbbbbbbbbbbb` (1 run)" in text
    assert "--no-run --any-code" in text
    assert main(["reproduce", str(p), "--results", str(res), "--any-code"]) != 0
    assert "needs --no-run" in capsys.readouterr().err


def _plotted_axes(monkeypatch, tmp_path, df, plot: dict):
    """The axes semiflex.viz.study.plot_study draws for a frame and a [plot] table (not saved)."""
    from types import SimpleNamespace

    import semiflex.viz.study as vs

    study = SimpleNamespace(plot=plot, figure="", title="t", preset="quick")
    seen = {}
    monkeypatch.setattr(vs, "_save", lambda fig, prefix: seen.setdefault("fig", fig) and [])
    vs.plot_study(study, df, tmp_path / "x")
    return seen["fig"].axes[0]


def test_a_log_curve_plot_breaks_at_non_positive_values_and_says_so(tmp_path, monkeypatch):
    """A differential modulus can be negative; on a log y axis such points are left out of the
    line (NaN) and counted in the legend, instead of a line dropping off the axis."""
    arrays = {("A", 1, 1): {"g": [0.1, 0.2, 0.3], "K": [1.0, -0.5, 2.0]},
              ("A", 1, 2): {"g": [0.1, 0.2, 0.3], "K": [1.0, 0.0, 3.0]}}
    df = table({"A": {1: [0.0, 0.0]}}, arrays=arrays)
    ax = _plotted_axes(monkeypatch, tmp_path, df, {"kind": "curves", "x": "g", "y": "K", "logy": True})
    ys = [line.get_ydata() for line in ax.get_lines() if len(line.get_ydata()) == 3]
    assert len(ys) == 2 and all(np.isnan(y[1]) for y in ys) and ys[1][2] == 3.0
    assert "2 points ≤ 0 not shown (log axis)" in [t.get_text() for t in ax.get_legend().get_texts()]


def test_a_log_line_plot_leaves_out_zero_means(tmp_path, monkeypatch):
    """A floppy network's G = 0 has no place on a log axis: the point is left out of its series'
    line and counted in the legend (it used to draw the line down off the axis)."""
    df = table({"A": {1: [0.0, 0.0], 2: [1.0, 1.2], 3: [2.0, 2.2]}})
    ax = _plotted_axes(monkeypatch, tmp_path, df, {"kind": "line", "x": "xm", "y": "m", "logy": True})
    line = next(ln for ln in ax.get_lines() if len(ln.get_xdata()) == 3)  # the series' line
    assert np.isnan(line.get_ydata()[0]) and list(line.get_ydata()[1:]) == [1.1, 2.1]
    assert "1 points ≤ 0 not shown (log axis)" in [t.get_text() for t in ax.get_legend().get_texts()]


def test_paired_tests_match_scipy_ttest_rel_and_see_what_welch_cannot():
    """Two series that are the same networks (same seeds) with a small, consistent difference
    and a large network-to-network scatter: Welch's test cannot see the difference, the paired
    test does (scipy.stats.ttest_rel), and the paired TOST is decided on the differences."""
    g = np.random.default_rng(7)
    base = 1.0 + 0.3 * g.normal(size=6)               # seed scatter ±30 %
    a = list(base * 1.02 + 1e-3 * g.normal(size=6))   # 2 % stiffer, seed by seed
    b = list(base)
    df = table({"A": {2: a}, "B": {2: b}})
    welch = evaluate(claim(test="greater", series=["A", "B"], x=2), df, "xm")
    assert welch.verdict == "differs"
    v = evaluate(claim(test="greater", series=["A", "B"], x=2, paired=True), df, "xm")
    p = stats.ttest_rel(a, b, alternative="greater").pvalue
    assert p < 0.05 and v.verdict == "reproduced" and f"p = {p:.2g}" in v.statistic
    assert "paired t" in v.statistic and "paired t-test" in v.rule
    assert "paired on seeds 1, 2, 3, 4, 5, 6" in v.measured
    # two-sided, on logs: ttest_rel of the logs
    v2 = evaluate(claim(test="differ", series=["B", "A"], x=2, paired=True, log=True), df, "xm")
    p2 = stats.ttest_rel(np.log(b), np.log(a)).pvalue
    assert v2.verdict == "reproduced" and f"p = {p2:.2g}" in v2.statistic
    # equal within 5 %: the unpaired interval is as wide as the seed scatter, the paired one is not
    assert evaluate(claim(test="equal", series=["A", "B"], x=2, margin=0.05), df, "xm").verdict == "differs"
    eq = evaluate(claim(test="equal", series=["A", "B"], x=2, margin=0.05, paired=True), df, "xm")
    d = np.array(a) - np.array(b)
    h = stats.t.ppf(0.95, d.size - 1) * d.std(ddof=1) / np.sqrt(d.size)
    lo, hi = (d.mean() - h) / np.mean(b), (d.mean() + h) / np.mean(b)
    assert eq.verdict == "reproduced" and f"[{lo:+.3g}, {hi:+.3g}]" in eq.statistic
    # … and a margin the 2 % difference exceeds is refused
    assert evaluate(claim(test="equal", series=["A", "B"], x=2, margin=0.01, paired=True), df,
                    "xm").verdict == "differs"


def test_paired_tests_use_only_common_seeds_and_need_enough_of_them():
    df = table({"A": {2: A}, "B": {2: B[:4]}})  # B has seeds 1-4 only
    v = evaluate(claim(test="greater", series=["A", "B"], x=2, paired=True), df, "xm", min_seeds=4)
    p = stats.ttest_rel(A[:4], B[:4], alternative="greater").pvalue
    assert v.verdict == "reproduced" and f"p = {p:.2g}" in v.statistic
    short = evaluate(claim(test="greater", series=["A", "B"], x=2, paired=True), df, "xm", min_seeds=5)
    assert short.verdict == "insufficient data"  # 4 pairs < 5 (though A alone has 6 seeds)


def test_a_paired_ratio_resamples_the_seeds_in_pairs():
    """A coarse mesh 13 % below a fine one on the same networks, with ±30 % scatter between
    networks: the unpaired bootstrap interval of the ratio of means is as wide as the scatter
    and meets almost any band; resampling the seeds in pairs gives an interval of ±1 % that can
    miss one (the mesh study's claim mesh_d had [0.46, 1.66] before)."""
    g = np.random.default_rng(3)
    base = 1.0 + 0.3 * g.normal(size=5)
    a, b = list(base * (0.87 + 0.005 * g.normal(size=5))), list(base)
    df = table({"A": {2: a}, "B": {2: b}})
    band = {"lo": 0.8, "hi": 0.85}  # excludes 0.87
    loose = evaluate(claim(test="ratio", series=["A", "B"], x=2, expect=band), df, "xm")
    assert loose.verdict == "reproduced"  # the unpaired interval cannot tell
    v = evaluate(claim(test="ratio", series=["A", "B"], x=2, expect=band, paired=True), df, "xm")
    assert v.verdict == "differs" and "resampled in pairs" in v.rule
    lo, hi = (float(t) for t in v.statistic.split("[")[1].split("]")[0].split(","))
    assert 0.85 < lo < np.mean(a) / np.mean(b) < hi < 0.89
    ok = evaluate(claim(test="ratio", series=["A", "B"], x=2, expect={"lo": 0.85, "hi": 0.9}, paired=True),
                  df, "xm")
    assert ok.verdict == "reproduced" and f"ratio {np.mean(a) / np.mean(b):.3g}" in ok.measured


@pytest.mark.parametrize("kw", [dict(test="range", series=["A"], expect={"lo": 0, "hi": 1}),
                                dict(test="greater", series=["A"], expect={"value": 1.0}),
                                dict(test="equal", series=["A", "B"], paired="yes")])
def test_paired_is_refused_where_there_is_nothing_to_pair(kw):
    kw.setdefault("paired", True)
    with pytest.raises(ConfigError, match="paired"):
        claim(**kw)


def test_zeros_on_a_log_scale_are_left_out_and_counted_never_a_nan_verdict():
    """A floppy network's G = 0 has no logarithm. Before, log(0) = −inf made the trend's slope
    NaN and its p = 1: "differs" with exit status 0 (the master curve study, claim mc_a)."""
    xs = [1.0, 2.0, 4.0, 8.0]
    vals = {x: [0.0, 0.0, 1e-4, 2e-4, 3e-4] if x == 1.0 else list(x * np.array([1.0, 1.1, 0.9, 1.05, 0.95]))
            for x in xs}
    df = table({"A": vals})
    v = evaluate(claim(test="trend", series=["A"], expect={"sign": "+"}, log=True, logx=True), df, "xm")
    keep = [(x, y) for x in xs for y in vals[x] if y > 0]
    r = stats.linregress(np.log([k[0] for k in keep]), np.log([k[1] for k in keep]))
    assert v.verdict == "reproduced" and f"slope {r.slope:.3g}" in v.measured
    assert "2 run(s) ≤ 0 left out" in v.measured and "over 18 runs" in v.measured
    # a two-sample test on logs: the zeros are left out, and then too few seeds remain
    df2 = table({"A": {2: [0.0, 0.0, 1.0, 2.0, 3.0]}, "B": {2: [1.0] * 5}})
    g = evaluate(claim(test="greater", series=["A", "B"], x=2, log=True), df2, "xm")
    assert g.verdict == "insufficient data" and "2 run(s) ≤ 0 left out" in g.measured


def test_degenerate_samples_give_no_verdict_or_the_right_one():
    same = table({"A": {2: [1.0] * 5}, "B": {2: [1.0] * 5}})
    # no scatter and no difference is no evidence of "greater" (t = inf before)
    assert evaluate(claim(test="greater", series=["A", "B"], x=2), same, "xm").verdict == "differs"
    zero = table({"A": {2: [0.0] * 5}, "B": {2: [0.0] * 5}})
    eq = evaluate(claim(test="equal", series=["A", "B"], x=2), zero, "xm")
    assert eq.verdict == "insufficient data" and "not defined" in eq.statistic
    r = evaluate(claim(test="ratio", series=["A", "B"], x=2, expect={"lo": 0.5, "hi": 2}), zero, "xm")
    assert r.verdict == "insufficient data" and "0/0" in r.statistic


def test_a_ratio_interval_does_not_depend_on_the_order_of_the_runs():
    """The bootstrap resamples by position: the same runs in another catalogue order must give
    the same interval (fcc_b's upper bound moved from 104 to 103 when the catalogue grew)."""
    import pandas as pd

    from semiflex.reproduction import Claim, evaluate

    rng = np.random.default_rng(5)
    rows = []
    for series, scale in (("a", 10.0), ("b", 0.1)):
        for seed in range(1, 8):
            rows.append({"status": "done", "point.series": series, "point.seed": seed,
                         "G": scale * (1 + 0.3 * rng.standard_normal())})
    df = pd.DataFrame(rows)
    claim = Claim(id="r", text="ratio", test="ratio", metric="G", series=("a", "b"), expect={"lo": 50.0, "hi": 200.0})
    v1 = evaluate(claim, df, "p")
    v2 = evaluate(claim, df.sample(frac=1.0, random_state=3).reset_index(drop=True), "p")
    assert "interval" in v1.statistic and all(s.n == 7 for s in v1.samples)
    assert v1.statistic == v2.statistic and v1.verdict == v2.verdict
