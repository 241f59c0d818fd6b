"""Figures and markdown reports of studies (dissertation style: axes with units, legends)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from semiflex.atomic import atomic_write_text
from semiflex.units import modulus_unit

LABELS = {
    "L_over_lambda": r"$\langle L\rangle/\lambda$",
    "G_over_G_affine": r"$G/G_{\rm affine}$",
    "G_over_G_born": r"$G/G_{\rm Born}$ (exact affine)",
    "G_over_G_born_stretch": r"$G/G_{\rm Born,stretch}$ (exact affine, stretching)",
    "stretch_fraction": r"$E_{\rm stretch}/E$",
    "bend_fraction": r"$E_{\rm bend}/E$",
    "rho_long_Ls": r"$\rho_l L_s$",
    "rho_short_Ls": r"$\rho_s L_s$",
    "impurity_density": r"impurity density $n_I$ (1/μm²)",
    "G": r"$G$ (pN/μm)",
    "L_over_l_c": r"$\langle L\rangle/\ell_c$ (measured)",
    "rigid": "fraction of rigid networks",
    "p": "bond occupation probability $p$",
}


def _value(row, key):
    if key.startswith("point."):
        return row.get(key)
    return row.get(key)


def aggregate(df, x: str, y: str, by=("series",)):
    """Mean ± std of y (and mean x) over seeds for each series and grid point."""
    import pandas as pd

    if df is None or len(df) == 0:
        return pd.DataFrame()
    d = df.copy()
    pcols = [c for c in d.columns if c.startswith("point.") and c not in ("point.seed", "point.series")]
    keys = ["point.series"] + pcols
    for c in (x, y):
        if c not in d.columns:
            d[c] = np.nan
    g = d.groupby(keys, dropna=False)
    out = g.agg(x=(x, "mean"), y=(y, "mean"), y_std=(y, "std"), n=(y, "count")).reset_index()
    # a point whose runs have no value of x or y (a metric a series does not define, e.g. the
    # long/short split of a monodisperse series) is not a row of the table: no NaN cells
    out = out[out["x"].notna() & out["y"].notna() & (out["n"] > 0)]
    return out.rename(columns={"point.series": "series"})


def output_paths(study, out_dir: str | Path) -> tuple[Path, Path]:
    """(figure prefix, report path) of ``study`` in ``out_dir``: ``<name>_<preset>`` and
    ``<name>_<preset>.md``. Both must lie directly in ``out_dir`` (InputError otherwise):
    study and preset names are plain names, and this check keeps any future name rule
    from writing outside the folder the user chose."""
    from semiflex.errors import InputError

    root = Path(out_dir).resolve()
    stem = f"{study.name}_{study.preset}"
    prefix, report = root / stem, root / f"{stem}.md"
    for p in (prefix, report, root / f"{stem}.png", root / f"{stem}.svg"):
        if p.parent != root or p.name in ("", ".", "..") or not p.resolve().is_relative_to(root):
            raise InputError(f"study {study.name!r}, preset {study.preset!r}: the output {p} would lie "
                             f"outside {root}")
    return prefix, report


def _for_log_axis(values, logy) -> tuple[np.ndarray, int]:
    """(values with every entry ≤ 0 set to NaN on a log axis, how many): such a value (a negative
    differential modulus, a floppy network's G = 0) breaks the line instead of drawing it down
    off the axis as if to zero."""
    v = np.asarray(values, float)
    if not logy:
        return v, 0
    bad = v <= 0
    return np.where(bad, np.nan, v), int(bad.sum())


def _note_hidden(ax, hidden: int) -> None:
    """A legend entry counting the points a log axis left out (:func:`_for_log_axis`)."""
    if hidden:
        ax.plot([], [], " ", label=f"{hidden} points ≤ 0 not shown (log axis)")


def plot_study(study, df, out_prefix: str | Path) -> list[str]:
    """Write ``<out_prefix>.png`` and ``.svg``; returns the paths."""
    import matplotlib.pyplot as plt

    spec = study.plot
    kind = spec.get("kind", "line")
    x, y = spec.get("x", "L_over_lambda"), spec.get("y", "G_over_G_affine")
    done = df[df["status"] == "done"] if len(df) else df
    if kind == "field":
        fig = _field_panels(study, done)
        return _save(fig, out_prefix)
    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    cols = (x, y) + ((spec.get("z", "G_over_G_affine"),) if kind == "contour" else ())
    if not len(done) or (kind != "curves" and any(c not in done.columns for c in cols)):
        ax.text(0.5, 0.5, "no runs done yet", ha="center", va="center", transform=ax.transAxes)
    elif kind == "curves":
        # array metrics: one curve per run (x and y are list-valued metrics, e.g. gammas)
        hidden = 0
        for series, grp in done.groupby("point.series", sort=False) if len(done) else []:
            for i, (_, r) in enumerate(grp.iterrows()):
                xs, ys = r.get("_arrays", {}).get(x), r.get("_arrays", {}).get(y)
                if xs is None or ys is None:
                    continue
                ys, n = _for_log_axis(ys, spec.get("logy"))
                hidden += n
                ax.plot(xs, ys, marker=".", color=f"C{list(done['point.series'].unique()).index(series) % 10}",
                        label=str(series) if i == 0 else None, alpha=0.8)
        _note_hidden(ax, hidden)
        ax.legend(fontsize=8)
    elif kind == "contour":
        z = spec.get("z", "G_over_G_affine")
        xs, ys, zs = (done[c].to_numpy(float) for c in (x, y, z))
        ok = np.isfinite(xs) & np.isfinite(ys) & np.isfinite(zs)
        xs, ys, zs = xs[ok], ys[ok], zs[ok]
        if xs.size >= 4:
            from scipy.interpolate import griddata

            gx, gy = np.meshgrid(np.linspace(xs.min(), xs.max(), 80), np.linspace(ys.min(), ys.max(), 80))
            gz = griddata((xs, ys), zs, (gx, gy), method="cubic")
            cs = ax.contourf(gx, gy, gz, levels=12, cmap="viridis")
            fig.colorbar(cs, ax=ax, label=axis_label(z, done))
        ax.plot(xs, ys, ".", color="tab:blue", ms=4, label="simulations")
        ax.legend(loc="upper right", fontsize=8)
    else:
        agg = aggregate(done, x, y)
        hidden = 0
        for series, grp in agg.groupby("series", sort=False):
            grp = grp.sort_values("x")
            ys, n = _for_log_axis(grp["y"], spec.get("logy"))  # a floppy network's mean G = 0
            hidden += n
            ax.errorbar(grp["x"], ys, yerr=grp["y_std"].fillna(0), marker="o", ms=4, capsize=2,
                        label=str(series))
        _note_hidden(ax, hidden)
        failed = df[df["status"] == "failed"] if len(df) else df
        if len(failed) and spec.get("show_failed", True):
            ax.plot([], [], "v", color="gray", label=f"{len(failed)} runs not rigid / failed")
        ax.legend(fontsize=8)
    if spec.get("logx"):
        ax.set_xscale("log")
        _plain_log_ticks(ax.xaxis, ax.get_xlim())
    if spec.get("logy"):
        ax.set_yscale("log")
    ax.set_xlabel(axis_label(x, done))
    ax.set_ylabel(axis_label(y, done))
    title = f"Fig. {study.figure}: {study.title}" if study.figure else study.title
    ax.set_title(title + f"  [{study.preset}]", fontsize=9)
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    return _save(fig, out_prefix)


def _plain_log_ticks(axis, lim) -> None:
    """Tick labels of a log axis as plain numbers (2, 5, 10, 20 …, not 2×10⁰, which collide on
    an axis of one or two decades); the minor ticks at 2 and 5 are labelled only on such a short
    axis."""
    from matplotlib import ticker

    axis.set_major_formatter(ticker.FuncFormatter(lambda v, _: f"{v:g}"))
    lo, hi = sorted(lim)
    if lo > 0 and np.log10(hi / lo) <= 2.0:
        def minor(v, _):
            m = v / 10.0 ** np.floor(np.log10(v) + 1e-9)
            return f"{v:g}" if round(m) in (2, 5) and abs(m - round(m)) < 1e-6 else ""
        axis.set_minor_formatter(ticker.FuncFormatter(minor))
    else:
        axis.set_minor_formatter(ticker.NullFormatter())


def _field_panels(study, done):
    """Fig. 3.7: the linear-response displacement field of the first seed of each series."""
    import matplotlib.pyplot as plt

    from semiflex import store
    from semiflex.energy.model import EnergyModel
    from semiflex.viz.analysis import plot_displacement_field
    from semiflex.solve.response import linear_response

    groups = list(done.groupby("point.series", sort=False)) if len(done) else []
    fig, axes = plt.subplots(1, max(1, len(groups)), figsize=(4.6 * max(1, len(groups)), 4.4), squeeze=False)
    for ax, (series, grp) in zip(axes[0], groups):
        row = grp.sort_values("point.seed").iloc[0]
        net = store.load_network(row["h5"])
        u = linear_response(EnergyModel(net)).nonaffine_per_strain
        plot_displacement_field(net, u, ax=ax, per_unit_strain=True,
                                title=f"{series}\nnon-affine/affine = {row.get('nonaffine_ratio', float('nan')):.3g}")
        # 1e5 segments and arrows per panel: drawn as pixels in the SVG too (the full preset's
        # vector file was 493 MB); axes, labels and text stay vector
        for artist in ax.collections:
            artist.set_rasterized(True)
    if not groups:
        axes[0][0].text(0.5, 0.5, "no runs done", ha="center", va="center")
    fig.suptitle(f"Fig. {study.figure}: {study.title}  [{study.preset}]", fontsize=9)
    fig.tight_layout()
    return fig


def _save(fig, out_prefix) -> list[str]:
    from semiflex.viz.figures import save_figure

    prefix = Path(out_prefix)
    prefix.parent.mkdir(parents=True, exist_ok=True)
    paths = []
    for ext in ("svg", "png"):
        # appended, not with_suffix: names may contain '.' ("fig3.4_quick" must not become "fig3.png")
        p = str(prefix.parent / f"{prefix.name}.{ext}")
        if ext == "svg":
            from semiflex.atomic import atomic_path

            with atomic_path(p) as tmp:
                fig.savefig(tmp, format="svg", bbox_inches="tight", dpi=200)  # dpi: rasterised parts only
        else:
            save_figure(fig, p)
        paths.append(p)
    return paths


def _formula_note(df) -> str:
    """The G_affine normalisation(s) the runs used, e.g. '(3.5)=(A.18)'."""
    if not len(df) or "G_affine_formula" not in df.columns:
        return ""
    f = sorted({str(v) for v in df["G_affine_formula"].dropna().unique()})
    return ", ".join(f)


def axis_label(key: str, df=None) -> str:
    """Axis label of a metric; G/G_affine names the affine formula the runs used; G is per
    volume (pN/μm²) when every run is 3D (the runs' ``dim`` metric)."""
    lab = LABELS.get(key, key)
    if key == "G" and df is not None and "dim" in df.columns and set(df["dim"].dropna().unique()) == {3}:
        lab = f"$G$ ({modulus_unit(3)})"  # moduli per volume in 3D
    if df is not None and "over_G_affine" in key:
        f = _formula_note(df)
        if f:
            lab += f"  [G_affine: {f}]"
    return lab


def _curve_table(done, x: str, y: str, n_points: int = 5) -> list[str]:
    """For list-valued metrics: mean ± std of y at a few abscissae (log-interpolated per run)."""
    rows = []
    for series, grp in done.groupby("point.series", sort=False):
        curves = [(np.asarray(r.get(x), float), np.asarray(r.get(y), float))
                  for r in (a for a in grp["_arrays"]) if r.get(x) is not None and r.get(y) is not None]
        curves = [(cx[(cx > 0) & np.isfinite(cy)], cy[(cx > 0) & np.isfinite(cy)]) for cx, cy in curves]
        curves = [(cx, cy) for cx, cy in curves if cx.size >= 2]
        if not curves:
            rows.append(f"| {series} | – | no data | 0 |")
            continue
        lo = max(c[0].min() for c in curves)
        hi = min(c[0].max() for c in curves)
        if not lo < hi:
            rows.append(f"| {series} | – | curves do not overlap | {len(curves)} |")
            continue
        def at(xv, cx, cy):
            o = np.argsort(cx)
            if np.all(cy > 0):
                return np.exp(np.interp(np.log(xv), np.log(cx[o]), np.log(cy[o])))
            return np.interp(np.log(xv), np.log(cx[o]), cy[o])  # signed curves: linear in y

        for xv in np.geomspace(lo, hi, n_points):
            vals = np.array([at(xv, cx, cy) for cx, cy in curves])
            sd = float(vals.std(ddof=1)) if vals.size > 1 else 0.0
            rows.append(f"| {series} | {xv:.3g} | {vals.mean():.3g} ± {sd:.2g} | {vals.size} |")
    return rows


def report_markdown(study, df) -> str:
    """Markdown: the measured table and the dissertation's claims as tested verdicts."""
    from semiflex.reproduction import CLAIMS_HEADER, MIN_SEEDS, STATEMENT_HEADER, claims_markdown, report_rows

    spec = study.plot
    x, y = spec.get("x", "L_over_lambda"), spec.get("y", "G_over_G_affine")
    n_done = int((df["status"] == "done").sum()) if len(df) else 0
    n_fail = int((df["status"] == "failed").sum()) if len(df) else 0
    lines = [f"# Study {study.name}" + (f" — Fig. {study.figure}" if study.figure else ""), "",
             study.title, "", f"Preset `{study.preset}`: {len(study.runs)} runs, {n_done} done, {n_fail} failed.", ""]
    done = df[df["status"] == "done"] if len(df) else df
    if len(df) and "code" in df.columns:  # a table of several code versions (study_table(any_code=True))
        codes = sorted({str(c) for c in df["code"].dropna().unique()})
        if codes:
            lines += [f"Computed by code {', '.join(f'`{c}`' for c in codes)}.", ""]
    f = _formula_note(done)
    if f and ("over_G_affine" in y or any("over_G_affine" in c.metric for c in study.claims)):
        lines += [f"G_affine is {f}; the exact affine (Born) modulus of each network is the column "
                  f"`G_over_G_born` of the CSV export (`G_over_G_born_stretch` without the bending of "
                  f"kinks, the mesh-converged one).", ""]
    if spec.get("kind") == "curves":
        lines += [f"| series | {x} | {y} (mean ± std over runs) | n |", "|---|---|---|---|"]
        lines += _curve_table(done, x, y) if len(done) else []
        lines.append("")
    else:
        agg = aggregate(done, x, y)
        if len(agg):
            lines += [f"| series | {x} | {y} (mean ± std) | n |", "|---|---|---|---|"]
            for _, r in agg.sort_values(["series", "x"]).iterrows():
                sd = 0.0 if np.isnan(r["y_std"]) else r["y_std"]
                lines.append(f"| {r['series']} | {r['x']:.3g} | {r['y']:.3g} ± {sd:.2g} | {int(r['n'])} |")
            lines.append("")
    if study.claims:
        lines += [f"Claims (verdicts need ≥ {MIN_SEEDS} seeds per series; the rule is in "
                  f"`semiflex.reproduction`):", ""] + (CLAIMS_HEADER if study.figure else STATEMENT_HEADER) \
            + claims_markdown(report_rows(study, df)) + [""]
    if n_fail:
        lines += ["", "Failures:"]
        for _, r in df[df["status"] == "failed"].iterrows():
            lines.append(f"- {r['id']}: {r['reason'][:160] if r['reason'] else ''}")
    return "\n".join(lines) + "\n"


def write_report(study, df, path) -> str:
    atomic_write_text(path, report_markdown(study, df))
    return str(path)
