"""Labile crosslinks (Chapter 6): speed of the kinetic engine, and the study behind
docs/results_creep.md and docs/figures/creep_*.png.

    python benchmarks/bench_creep.py speed  [--events 2000] [--config examples/creep.toml]
    python benchmarks/bench_creep.py methods [--events 300]
    python benchmarks/bench_creep.py study  [--cache /tmp/creep_study] [--only unloaded,sweep,...]
    python benchmarks/bench_creep.py bell   [--forces 5,10,20,30,50,100,200]

``speed`` builds the default network (examples/creep.toml: ≈250 microtubules, 25 × 25 μm,
≈3200 crosslinks), applies F = 10 pN and times ``--events`` event-driven (Gillespie)
events and the same number of dissertation-scheme steps after the elastic jump; it prints
events/s and the projected wall time of the dissertation's 40 000-step run. ``methods``
compares the re-equilibration strategies (CHOLMOD update/downdate, PCG with the stale
factor, refactorisation every event; bordered factor vs Schur complement).
``study`` runs the experiments of Figs. 6.4–6.12 and writes the figures and
``<cache>/numbers.json``. ``bell`` loads the intact network (80 % bonded) elastically and
prints the crosslink-force distribution, the static estimate F/N_cut (N_cut: filament
crossings of a horizontal line) and, for each force of ``--forces``, the mean Bell factor
⟨exp(fδ/k_BT)⟩ and the bonded fraction p_on/(p_on + p_off⟨exp⟩) that rate balance allows
before any softening — the check that the dissertation's 5–200 pN cannot be the total
boundary force with δ = 0.01 μm (docs/results_creep.md).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
FIG = ROOT / "docs" / "figures"


def _network(config):
    from semiflex.build import build_network
    from semiflex.protocols.creep import load_creep_config

    spec, cfg, _ = load_creep_config(config)
    t0 = time.perf_counter()
    net, rep = build_network(spec)
    return net, rep, cfg, time.perf_counter() - t0


def _timed_run(net, cfg, n, scheme, force=10.0, **opt):
    from semiflex.kinetics.engine import LabileSimulation, Schedule

    kin = replace(cfg.kinetics, scheme=scheme)
    opts = replace(cfg.options, checkpoint_every=0, **opt)
    sim = LabileSimulation.create(net, kin, Schedule.creep(force, None, 1e12), bonded_fraction=cfg.bonded_fraction,
                                  seed=cfg.seed or 0, options=opts)
    t0 = time.perf_counter()
    sim.start()
    t_start = time.perf_counter() - t0
    ev0 = sim.n_breaks + sim.n_binds
    t0 = time.perf_counter()
    sim.run(max_steps=n)
    dt = time.perf_counter() - t0
    ev = sim.n_breaks + sim.n_binds - ev0
    return {"scheme": scheme, "steps": n, "events": ev, "wall_s": dt, "start_s": t_start,
            "steps_per_s": n / dt, "events_per_s": ev / dt, "sim_time": sim.t,
            "n_refactor": sim.eq.n_refactor, "n_solves": sim.eq.n_solves, "n_hessvec": sim.eq.n_hessvec,
            "n_unconverged": sim.n_unconverged, "gamma": sim.gamma, "options": {k: v for k, v in opt.items()}}


def cmd_speed(args):
    net, rep, cfg, tb = _network(args.config)
    out = {"n_filaments": net.n_filaments, "n_sites": net.n_crosslinks, "n_nodes": net.n_nodes,
           "n_dof": 2 * net.n_nodes - 2 + 1, "build_s": tb, "cpu_count": os.cpu_count(),
           "load_avg_1min": os.getloadavg()[0]}
    for scheme in (args.scheme.split(",") if args.scheme else ("gillespie", "dissertation")):
        for tol in ([args.tol] if args.tol else [1e-6, 1e-5]):
            r = _timed_run(net, cfg, args.events, scheme, tol=tol)
            r["tol"] = tol
            r["projected_40000_steps_s"] = 40000 / r["steps_per_s"]
            r["projected_40000_events_s"] = 40000 / r["events_per_s"]
            out[f"{scheme}_tol{tol:g}"] = r
            print(f"{scheme:12s} tol {tol:g}: {r['events']} events in {r['steps']} steps, {r['wall_s']:.1f} s → "
                  f"{r['events_per_s']:.0f} events/s, {r['steps_per_s']:.0f} steps/s; 40 000 steps ≈ "
                  f"{r['projected_40000_steps_s']:.0f} s, 40 000 events ≈ {r['projected_40000_events_s']:.0f} s "
                  f"(refactors {r['n_refactor']}, solves {r['n_solves']})", flush=True)
    print(json.dumps(out))


def cmd_methods(args):
    net, rep, cfg, _ = _network(args.config)
    rows = []
    for method, border in (("update", "factor"), ("update", "schur"), ("pcg", "factor"), ("refactor", "factor")):
        n = args.events if method != "refactor" else max(20, args.events // 10)
        r = _timed_run(net, cfg, n, "gillespie", method=method, border=border)
        r["method"], r["border"] = method, border
        rows.append(r)
        print(f"{method:9s} {border:7s}: {r['events_per_s']:7.1f} events/s ({r['events']} events, solves {r['n_solves']}, "
              f"refactors {r['n_refactor']}), γ = {r['gamma']:.6e}", flush=True)
    print(json.dumps(rows))


# ============================================================================ study
def cmd_bell(args):
    from semiflex.kinetics.engine import LabileSimulation, Schedule

    net, rep, cfg, _ = _network(args.config)
    kin = cfg.kinetics
    beta = kin.delta / kin.kBT
    F_ref = 10.0
    sim = LabileSimulation.create(net, kin, Schedule.creep(F_ref, None, 1e12), bonded_fraction=cfg.bonded_fraction,
                                  seed=cfg.seed or 0, options=replace(cfg.options, checkpoint_every=0))
    sim.start()
    f = sim.force_magnitudes()[sim.energy.active]
    _, d0, _ = net.segments
    n_cut = float(np.abs(d0[:, 1]).sum() / net.box.Ly)  # mean crossings of a horizontal line
    print(f"network: {net.n_filaments} filaments, {net.n_crosslinks} sites ({f.size} bonded), "
          f"{n_cut:.1f} filament crossings of a horizontal line; δ/k_BT = {beta:.3f} /pN")
    print(f"elastic state at F = {F_ref:g} pN (γ = {sim.gamma:.4e}): crosslink |f| mean {f.mean():.3f}, "
          f"median {np.median(f):.3f}, p90 {np.percentile(f, 90):.3f}, p99 {np.percentile(f, 99):.3f}, "
          f"max {f.max():.3f} pN; static F/N_cut = {F_ref / n_cut:.3f} pN")
    rows = []
    # linear elasticity (the 1 : 2 : 4 check holds to 6e-4) scales the forces with F;
    # one force is also solved directly below as a check of that scaling
    for F in [float(v) for v in args.forces.split(",")]:
        fs = f * F / F_ref
        m = float(np.mean(np.exp(beta * fs)))
        rows.append({"F": F, "mean_f": float(fs.mean()), "bell_mean": m, "bell_max": float(np.exp(beta * fs.max())),
                     "bonded_rate_balance": kin.p_on / (kin.p_on + kin.p_off * m)})
        print(f"F = {F:6.1f} pN: mean |f| {fs.mean():6.3f} pN, <exp(fδ/k_BT)> = {m:9.3g}, "
              f"largest factor {rows[-1]['bell_max']:9.3g}, p_on/(p_on + p_off<exp>) = "
              f"{rows[-1]['bonded_rate_balance']:.3f} (unloaded {kin.p_on / (kin.p_on + kin.p_off):.3f})")
    sim.eq.set_force(args.check_force)
    sim.eq.relax()
    g = sim.force_magnitudes()[sim.energy.active]
    print(f"check: solved at F = {args.check_force:g} pN, crosslink forces / linear scaling − 1: "
          f"max {np.max(np.abs(g - f * args.check_force / F_ref)) / g.max():.1e} (relative to the largest)")
    print(json.dumps({"n_cut": n_cut, "beta": beta, "rows": rows}))


def _run_cached(cache, name, fn):
    from semiflex.kinetics.results import load_result, save_result

    p = Path(cache) / f"{name}.h5"
    if p.exists():
        return load_result(p)
    t0 = time.perf_counter()
    rec = fn()
    save_result(p, rec)
    print(f"  {name}: {rec.events_total} events, t = {rec.t_final:g}, {time.perf_counter() - t0:.0f} s", flush=True)
    return rec


def cmd_study(args):
    from semiflex.kinetics import plots, stats
    from semiflex.kinetics.engine import LabileSimulation
    from semiflex.plot import save_figure
    from semiflex.protocols.creep import analyse

    only = set(args.only.split(",")) if args.only else None
    cache = Path(args.cache)
    cache.mkdir(parents=True, exist_ok=True)
    net, rep, cfg, _ = _network(args.config)
    FIG = Path(args.figdir)
    FIG.mkdir(parents=True, exist_ok=True)
    numbers = {}
    npath = cache / "numbers.json"
    if npath.exists():
        numbers = json.loads(npath.read_text())
    print(f"network: {net.n_filaments} filaments, {net.n_crosslinks} sites, {net.n_nodes} nodes; "
          f"l_c = {rep.l_c:.3f} μm", flush=True)

    def creep(force, t_rel, t_end, scheme="gillespie", bonded=0.8, seed=1, snaps=()):
        def fn():
            kin = replace(cfg.kinetics, scheme=scheme)
            opts = replace(cfg.options, checkpoint_every=0, snapshot_breaks=tuple(snaps), max_strain=args.max_strain)
            from semiflex.kinetics.engine import Schedule
            sch = Schedule.creep(force, t_rel, t_end)
            sim = LabileSimulation.create(net, kin, sch, bonded_fraction=bonded, seed=seed, options=opts)
            return sim.run().result()
        tag = f"{scheme}_F{force:g}_rel{t_rel}_end{t_end:g}_b{bonded:g}_s{seed}"
        return analyse(_run_cached(cache, tag, fn), fit_from=cfg.fit_from, tail=cfg.tail)

    def want(k):
        return only is None or k in only

    if want("unloaded"):
        print("Fig. 6.4: unloaded, 30 % bonded", flush=True)
        sets = ((0.2, 0.8), (0.5, 0.5), (0.7, 0.3))
        for scheme in ("dissertation", "gillespie"):
            runs = []
            for po, pn in sets:
                def fn(po=po, pn=pn, scheme=scheme):
                    from semiflex.kinetics.engine import Schedule
                    kin = replace(cfg.kinetics, scheme=scheme, p_off=po, p_on=pn)
                    sim = LabileSimulation.create(net, kin, Schedule.creep(0.0, None, args.t_unloaded),
                                                  bonded_fraction=0.3, seed=2,
                                                  options=replace(cfg.options, checkpoint_every=0))
                    return sim.run().result()
                rec = _run_cached(cache, f"unloaded_{scheme}_{po}_{pn}_T{args.t_unloaded:g}", fn)
                runs.append((f"p_off = {po}, p_on = {pn}", rec))
                target = pn / (pn + po)
                mean = rec.time_average("bonded_fraction")
                numbers[f"unloaded_{scheme}_{po}_{pn}"] = {
                    "target": target, "mean_second_half": mean, "error": mean - target,
                    "steps": rec.steps, "events": rec.events_total, "t_end": rec.t_final, "wall_s": rec.wall_s}
            save_figure(plots.plot_bonded_fraction(runs, title=f"Fig. 6.4 ({scheme} scheme): unloaded, 30 % bonded at t = 0"),
                        FIG / f"creep_fig6_4_unloaded_{scheme}.png")

    sweep_forces = [float(f) for f in args.forces.split(",")]
    if want("sweep"):
        print("Figs. 6.5/6.6: creep at several forces", flush=True)
        res = [creep(f, None, args.t_creep) for f in sweep_forces]
        for r in res:
            numbers[f"creep_F{r.force:g}"] = {k: v for k, v in r.to_dict().items() if not isinstance(v, tuple)}
            numbers[f"creep_F{r.force:g}"]["events"] = r.record.events_total
            numbers[f"creep_F{r.force:g}"]["wall_s"] = r.record.wall_s
        el = [r.elastic_strain for r in res]
        numbers["elastic_ratios"] = [e / el[0] for e in el]
        sel = [r for r in res if r.force in (5.0, 10.0, 20.0)] or res[:3]
        numbers["yielded"] = {f"F{r.force:g}": [r.yielded, float(r.record.t_final)] for r in res}
        save_figure(plots.plot_creep(sel, title="Fig. 6.5: creep at F = 5, 10, 20 pN (from 80 % bonded)"),
                    FIG / "creep_fig6_5_creep.png")
        stable = [r for r in res if not r.yielded][:3]
        if len(stable) >= 2:
            save_figure(plots.plot_creep(stable, title="Fig. 6.5 analogue below the runaway threshold: "
                                         + ", ".join(f"{r.force:g}" for r in stable) + " pN"),
                        FIG / "creep_fig6_5_creep_steady.png")
        save_figure(plots.plot_creep_rate([r.force for r in res], [r.creep_rate for r in res], yielded=[r.yielded for r in res],
                                          title="Fig. 6.6: creep rate vs force"), FIG / "creep_fig6_6_rate.png")
    if want("recovery"):
        print("Figs. 6.7-6.9: creep and recovery", flush=True)
        trs = [float(t) for t in args.releases.split(",")]
        by_time = [creep(10.0, tr, tr + args.t_recover, snaps=(100,) if i == len(trs) - 1 else ()) for i, tr in enumerate(trs)]
        by_force = [creep(f, args.t_fixed_release, args.t_fixed_release + args.t_recover) for f in sweep_forces]
        for r in by_time + by_force:
            numbers[f"recovery_F{r.force:g}_rel{r.t_release:g}"] = {
                k: v for k, v in r.to_dict().items() if not isinstance(v, tuple)}
        save_figure(plots.plot_recovery(by_time, title="Fig. 6.7: creep and recovery at F = 10 pN"),
                    FIG / "creep_fig6_7_recovery.png")
        seeds = [int(x) for x in args.seeds.split(",")]
        rforces = [float(f) for f in args.ratio_forces.split(",")]
        rtimes = [float(t) for t in args.ratio_releases.split(",")]
        grid_f = [[creep(f, args.t_fixed_release, args.t_fixed_release + args.t_recover, seed=sd) for sd in seeds]
                  for f in rforces]
        grid_t = [[creep(10.0, tr, tr + args.t_recover, seed=sd) for sd in seeds] for tr in rtimes]
        for name, grid in (("ratio_vs_force", grid_f), ("ratio_vs_release", grid_t)):
            numbers[name] = [{"force": g[0].force, "t_release": g[0].t_release,
                              "ratio": [r.recovery_ratio for r in g],
                              "ratio_measured_creep": [r.residual_strain / r.creep_strain_measured for r in g],
                              "release_over_load_jump": [r.release_jump / r.elastic_strain for r in g],
                              "original_at_release": [r.original_at_release for r in g],
                              "residual_strain": [r.residual_strain for r in g],
                              "yielded": [r.yielded for r in g]} for g in grid]
        ok = [g for g in grid_f if not any(r.yielded for r in g)]
        save_figure(plots.plot_recovery_ratio(ok, grid_t,
                                              title=f"Fig. 6.8: Δx_f/Δx_c (mean ± s.e. over {len(seeds)} seeds)"),
                    FIG / "creep_fig6_8_ratio.png")
        save_figure(plots.plot_energies(by_time, title="Fig. 6.9: energies and work, F = 10 pN"),
                    FIG / "creep_fig6_9_energies.png")
        snaps = by_time[-1].record.snapshots
        if snaps:
            # positions: the reference crossing points (displacements are ≪ 1 μm)
            from semiflex.kinetics.engine import _site_geometry
            ref, _, _ = _site_geometry(net)
            field = stats.force_change_field(snaps[0], net.box.wrap(ref), net.box)
            numbers["force_change"] = {"f_broken": float(np.hypot(*field.f_broken)),
                                       "max_df_other": float(np.hypot(field.df[:, 0], field.df[:, 1]).max()),
                                       "profile_r": field.profile[0].tolist(), "profile_mean_df": field.profile[1].tolist()}
            save_figure(plots.plot_force_change(field, (net.box.Lx, net.box.Ly),
                                                title="Fig. 6.12: force changes after one break (F = 10 pN)"),
                        FIG / "creep_fig6_12_force_change.png")
    if want("holds"):
        # Fig. 6.7: jump back vs loading jump after long holds, at forces where creep is steady
        print("Fig. 6.7: jump back after long holds", flush=True)
        seeds = [int(x) for x in args.seeds.split(",")]
        hold = numbers.get("holds", {})
        groups = []
        hforces = [float(v) for v in args.hold_forces.split(",")]
        hrel = args.hold_releases.split(";")
        if len(hrel) not in (1, len(hforces)):
            raise SystemExit("--hold-releases: one list, or one ';'-separated list per force")
        for i, f in enumerate(hforces):
            for tr in [float(t) for t in hrel[i if len(hrel) > 1 else 0].split(",")]:
                g = [creep(f, tr, tr + args.t_recover, seed=sd) for sd in seeds]
                groups.append(g)
                jb = np.array([r.release_jump / r.elastic_strain for r in g])
                orig = np.array([r.original_at_release for r in g])
                ratio = np.array([r.recovery_ratio for r in g])
                hold[f"F{f:g}_rel{tr:g}"] = {
                    "force": f, "t_release": tr, "seeds": seeds, "release_over_load_jump": jb.tolist(),
                    "original_at_release": orig.tolist(), "ratio": ratio.tolist(),
                    "yielded": [bool(r.yielded) for r in g]}
                se = jb.std(ddof=1) / np.sqrt(jb.size) if jb.size > 1 else 0.0
                print(f"F = {f:g} pN, release at t = {tr:g}: originals left {orig.mean():.2f}, "
                      f"jump back / loading jump {jb.mean():.3f} ± {se:.3f} "
                      f"(range {jb.min():.3f}–{jb.max():.3f}), Δx_f/Δx_c {ratio.mean():.2f}; "
                      f"yielded {sum(bool(r.yielded) for r in g)}/{len(g)}", flush=True)
        numbers["holds"] = hold
        save_figure(plots.plot_release_jumps(groups, title=f"Fig. 6.7: jump back after long holds ({len(seeds)} seeds)"),
                    FIG / "creep_fig6_7_release_jumps.png")
    if want("stats"):
        print("Figs. 6.10/6.11: breakage statistics (dissertation scheme)", flush=True)
        r = creep(10.0, None, args.t_creep, scheme="dissertation")
        numbers["dissertation_F10"] = {k: v for k, v in r.to_dict().items() if not isinstance(v, tuple)}
        numbers["dissertation_F10"]["steps"] = r.record.steps
        numbers["dissertation_F10"]["events"] = r.record.events_total
        numbers["dissertation_F10"]["wall_s"] = r.record.wall_s
        ac = stats.break_autocorrelation(r.record, max_lag=args.max_lag)
        numbers["autocorrelation"] = {"bin_width": ac.bin_width, "normalized_lag1_10": ac.normalized[1:11].tolist(),
                                      "mean_normalized_lag1_to_max": float(np.mean(ac.normalized[1:])),
                                      "pearson_lag1": float(ac.pearson[1])}
        save_figure(plots.plot_autocorrelation(ac, title="Fig. 6.10: same-filament break autocorrelation, F = 10 pN"),
                    FIG / "creep_fig6_10_autocorrelation.png")
        from semiflex.kinetics.engine import _site_geometry
        ref, _, _ = _site_geometry(net)
        pd = stats.pair_distribution(r.record, window=300, r_max=6.0, n_bins=30, distinct_sites=True,
                                     site_positions=net.box.wrap(ref))
        numbers["pair_distribution"] = {"r": pd.r.tolist(), "g": pd.g.tolist(), "g_sites": pd.g_sites.tolist(),
                                        "excess": pd.excess.tolist(), "n_windows": pd.n_windows}
        save_figure(plots.plot_pair_distribution(pd, (net.box.Lx, net.box.Ly), l_c=rep.l_c,
                                                 title="Fig. 6.11: break pairs per unit area vs distance (300-break windows)"),
                    FIG / "creep_fig6_11_pairs.png")
    from semiflex.store import atomic_write_text
    atomic_write_text(npath, json.dumps(numbers, indent=1, default=float))
    print(json.dumps(numbers, default=float)[:4000])


# ============================================================================ readings
def _fit(t, g, lo, hi):
    sel = (t >= lo) & (t <= hi) & (t > 0)
    if sel.sum() < 3 or np.ptp(t[sel]) <= 0:
        return float("nan")
    return float(np.polyfit(t[sel], g[sel], 1)[0])


def _reading_run_summary(rec, fit_from=0.5):
    """Observables of one constant-force run (no release) for the readings check."""
    from semiflex.protocols.creep import analyse

    r = analyse(rec, fit_from=fit_from)
    t, g = rec.t, rec.gamma
    T = float(t[-1])
    t_grid = np.round(np.arange(0.05, T + 1e-9, 0.05), 2)
    orig = rec.original_fraction
    s_at = [float(orig[max(int(np.searchsorted(t, tg, side="right")) - 1, 0)]) for tg in t_grid]
    return {"boundary_force": r.force, "seed": rec.seed, "yielded": bool(rec.yielded), "t_final": T,
            "t_end": float(rec.schedule["t_end"]), "events": rec.events_total, "wall_s": rec.wall_s,
            "n_unconverged": rec.n_unconverged, "max_residual": rec.max_residual,
            "elastic_strain": r.elastic_strain, "creep_rate": r.creep_rate,
            "creep_rate_q3": _fit(t, g, 0.5 * T, 0.75 * T), "creep_rate_q4": _fit(t, g, 0.75 * T, T),
            "bonded_fraction_second_half": r.bonded_fraction_mean_loaded,
            "bonded_fraction_final": r.bonded_fraction_final, "strain_final": r.strain_final,
            "original_t": t_grid.tolist(), "original_fraction": s_at}


def cmd_readings(args):
    """Constant-force runs at the physical boundary forces of ``--boundary-forces`` (Gillespie,
    from 80 % bonded, no release), cached; summaries to ``--out``. Every reading of the
    dissertation's F is a map F → boundary force (docs/results_ch6_reading.md)."""
    from semiflex.kinetics.engine import LabileSimulation, Schedule

    net, rep, cfg, _ = _network(args.config)
    cache = Path(args.cache)
    cache.mkdir(parents=True, exist_ok=True)
    forces = [float(v) for v in args.boundary_forces.split(",")]
    seeds = [int(v) for v in args.seeds.split(",")]
    print(f"network: {net.n_filaments} filaments, {net.n_crosslinks} sites, {net.n_nodes} nodes, "
          f"l_c = {rep.l_c:.3f} μm; load avg {os.getloadavg()[0]:.1f}", flush=True)
    rows = []
    for sd in seeds:
        for fb in forces:
            def fn(fb=fb, sd=sd):
                kin = replace(cfg.kinetics, scheme=args.scheme)
                opts = replace(cfg.options, checkpoint_every=0, max_strain=args.max_strain)
                sim = LabileSimulation.create(net, kin, Schedule.creep(fb, None, args.t_end), bonded_fraction=0.8,
                                              seed=sd, options=opts)
                return sim.run().result()
            rec = _run_cached(cache, f"reading_{args.scheme}_Fb{fb:g}_T{args.t_end:g}_s{sd}", fn)
            rows.append(_reading_run_summary(rec, cfg.fit_from))
            r = rows[-1]
            print(f"F_b = {fb:7.3f} pN seed {sd}: {'RUNAWAY at t = %.3g' % r['t_final'] if r['yielded'] else 'steady'}; "
                  f"γ_el {r['elastic_strain']:.3e}, v {r['creep_rate']:.3e} (q3 {r['creep_rate_q3']:.2e}, "
                  f"q4 {r['creep_rate_q4']:.2e}), b(2nd half) {r['bonded_fraction_second_half']:.4f}, "
                  f"{r['events']} events, {r['wall_s']:.0f} s", flush=True)
    if args.out:
        from semiflex.store import atomic_write_text
        meta = {"config": os.path.relpath(args.config, ROOT), "n_sites": net.n_crosslinks, "n_nodes": net.n_nodes,
                "l_c": rep.l_c, "box": [net.box.Lx, net.box.Ly], "scheme": args.scheme, "t_end": args.t_end,
                "max_strain": args.max_strain, "kinetics": cfg.kinetics.to_dict()}
        atomic_write_text(Path(args.out), json.dumps({"meta": meta, "runs": rows}, indent=1, default=float))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd")
    for name in ("speed", "methods", "study", "bell", "readings"):
        s = sub.add_parser(name)
        s.add_argument("--config", default=str(ROOT / "examples" / "creep.toml"))
        s.add_argument("--events", type=int, default=2000 if name == "speed" else 300)
        s.add_argument("--tol", type=float, default=None)
        if name == "speed":
            s.add_argument("--scheme", default="", help="gillespie, dissertation or both (default)")
        if name == "bell":
            s.add_argument("--forces", default="2.5,5,10,20,30,50,100,200")
            s.add_argument("--check-force", dest="check_force", type=float, default=50.0)
        if name == "readings":
            s.add_argument("--cache", default="/tmp/semiflex_creep_readings")
            s.add_argument("--boundary-forces", dest="boundary_forces",
                           default="0.2,0.4,0.8,1.2,2,4,5,8,10,20,30,50,100,200")
            s.add_argument("--seeds", default="1")
            s.add_argument("--scheme", default="gillespie")
            s.add_argument("--t-end", dest="t_end", type=float, default=4.0)
            s.add_argument("--max-strain", dest="max_strain", type=float, default=0.02)
            s.add_argument("--out", default="")
        if name == "study":
            s.add_argument("--cache", default="/tmp/semiflex_creep_study")
            s.add_argument("--only", default="")
            s.add_argument("--figdir", default=str(FIG))
            s.add_argument("--forces", default="2.5,5,10,15,20")
            s.add_argument("--releases", default="0.1,2,5")
            s.add_argument("--t-fixed-release", dest="t_fixed_release", type=float, default=2.0)
            s.add_argument("--t-recover", dest="t_recover", type=float, default=6.0)
            s.add_argument("--t-creep", dest="t_creep", type=float, default=10.0)
            s.add_argument("--t-unloaded", dest="t_unloaded", type=float, default=40.0)
            s.add_argument("--max-lag", dest="max_lag", type=int, default=200)
            s.add_argument("--seeds", default="1,2,3,4")
            s.add_argument("--hold-forces", dest="hold_forces", default="2.5,5")
            s.add_argument("--hold-releases", dest="hold_releases", default="1.5,4,8",
                           help="release times; one list for all --hold-forces or one per force, ';'-separated")
            s.add_argument("--ratio-forces", dest="ratio_forces", default="2.5,5,7.5,10")
            s.add_argument("--ratio-releases", dest="ratio_releases", default="0.1,1,2,5")
            s.add_argument("--max-strain", dest="max_strain", type=float, default=0.02,
                           help="stop a run as yielded beyond this strain (runaway unbinding)")
    args = ap.parse_args(argv)
    if args.cmd is None:
        args = ap.parse_args(["speed"] + (argv or sys.argv[1:]))
    {"speed": cmd_speed, "methods": cmd_methods, "study": cmd_study, "bell": cmd_bell,
     "readings": cmd_readings}[args.cmd](args)


if __name__ == "__main__":
    main()
