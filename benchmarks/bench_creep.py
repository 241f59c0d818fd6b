"""Labile crosslinks (Chapter 6): speed of the kinetic engine, and the study behind
docs/results_creep.md and docs/figures/creep_*.png.

    python benchmarks/bench_creep.py speed  [--events 2000] [--config examples/creep.toml]
    python benchmarks/bench_creep.py methods [--events 300]
    python benchmarks/bench_creep.py study  [--cache /tmp/creep_study] [--only unloaded,sweep,...]
    python benchmarks/bench_creep.py bell   [--forces 5,10,20,30,50,100,200]
    python benchmarks/bench_creep.py readings [--boundary-forces ...] [--seeds 1,2] [--judge] [--out J]
    python benchmarks/bench_creep.py mesh   [--segments 0.5,0.25,0.18,0.12] [--out J]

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
boundary force with δ = 0.01 μm (docs/results_creep.md). ``readings`` runs constant-force
creep at physical boundary forces and (``--judge``) tests each candidate reading of the
dissertation's F and time unit against the statements of Sec. 6.3
(docs/results_ch6_reading.md). ``mesh`` compares the elastic state for several max_segment.
Forces given to ``speed`` and ``study`` are in the configuration's ``force_definition``.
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
    from semiflex.generate import build_network
    from semiflex.protocols.creep import load_creep_config

    spec, cfg, _ = load_creep_config(config)
    t0 = time.perf_counter()
    net, rep = build_network(spec)
    return net, rep, cfg, time.perf_counter() - t0


def _timed_run(net, cfg, n, scheme, force=None, **opt):
    """``n`` steps after the elastic jump under the boundary force ``force`` pN (default: the
    configuration's F in the sense of its force_definition)."""
    from semiflex.kinetics.engine import LabileSimulation, Schedule
    from semiflex.protocols.creep import boundary_force

    if force is None:
        force = boundary_force(cfg.force, cfg.force_definition, net.box.Ly)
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
    return {"scheme": scheme, "boundary_force": force, "steps": n, "events": ev, "wall_s": dt, "start_s": t_start,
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
            r = _timed_run(net, cfg, args.events, scheme, force=args.boundary_force, tol=tol)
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
    f = sim.force_magnitudes()[sim.bonds.active]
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
    g = sim.force_magnitudes()[sim.bonds.active]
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
    from semiflex.kinetics import stats
    from semiflex.viz import kinetics as plots
    from semiflex.kinetics.engine import LabileSimulation
    from semiflex.viz.figures import save_figure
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

    from semiflex.protocols.creep import boundary_force
    fdef = cfg.force_definition
    print(f"force_definition = {fdef!r}: F = 10 pN is a boundary force of "
          f"{boundary_force(10.0, fdef, net.box.Ly):g} pN", flush=True)

    def creep(force, t_rel, t_end, scheme="gillespie", bonded=0.8, seed=1, snaps=()):
        """A creep run at the configured force F (in the sense of force_definition); runs are
        cached under their physical boundary force."""
        fb = boundary_force(force, fdef, net.box.Ly)

        def fn():
            kin = replace(cfg.kinetics, scheme=scheme)
            opts = replace(cfg.options, checkpoint_every=0, snapshot_breaks=tuple(snaps), max_strain=args.max_strain)
            from semiflex.kinetics.engine import Schedule
            sch = Schedule.creep(fb, t_rel, t_end)
            sim = LabileSimulation.create(net, kin, sch, bonded_fraction=bonded, seed=seed, options=opts)
            return sim.run().result()
        tag = f"{scheme}_Fb{fb:g}_rel{t_rel}_end{t_end:g}_b{bonded:g}_s{seed}"
        return analyse(_run_cached(cache, tag, fn), fit_from=cfg.fit_from, tail=cfg.tail, force_definition=fdef)

    def flabel(force):
        """'F = 10 pN' plus, when F is not the boundary force, what it is."""
        if fdef == "boundary":
            return f"F = {force:g} pN"
        return f"F = {force:g} pN (work F·γ; boundary force {boundary_force(force, fdef, net.box.Ly):.3g} pN)"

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
        save_figure(plots.plot_creep(sel, title="Fig. 6.5: creep at F = 5, 10, 20 pN (from 80 % bonded)"
                                     + ("" if fdef == "boundary" else f", force_definition = {fdef}")),
                    FIG / "creep_fig6_5_creep.png")
        stable = [r for r in res if not r.yielded][:3]
        if len(stable) >= 2:
            save_figure(plots.plot_creep(stable, title="Fig. 6.5 analogue below the runaway threshold: "
                                         + ", ".join(f"{r.force:g}" for r in stable) + " pN"),
                        FIG / "creep_fig6_5_creep_steady.png")
        save_figure(plots.plot_creep_rate([r.force for r in res], [r.creep_rate for r in res], yielded=[r.yielded for r in res],
                                          title="Fig. 6.6: creep rate vs force",
                                          xlabel="shear force F (pN)" + ("" if fdef == "boundary" else
                                                                         f", {fdef}: boundary force F/L_y")),
                    FIG / "creep_fig6_6_rate.png")
    if want("recovery"):
        print("Figs. 6.7-6.9: creep and recovery", flush=True)
        trs = [float(t) for t in args.releases.split(",")]
        by_time = [creep(10.0, tr, tr + args.t_recover, snaps=(100,) if i == len(trs) - 1 else ()) for i, tr in enumerate(trs)]
        for r in by_time:
            numbers[f"recovery_F{r.force:g}_rel{r.t_release:g}"] = {
                k: v for k, v in r.to_dict().items() if not isinstance(v, tuple)}
        save_figure(plots.plot_recovery(by_time, title=f"Fig. 6.7: creep and recovery, {flabel(10.0)}"),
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
                                              title=f"Fig. 6.8: Δx_f/Δx_c (mean ± s.e. over {len(seeds)} seeds)",
                                              xlabel="F (pN)" + ("" if fdef == "boundary" else f", {fdef}")),
                    FIG / "creep_fig6_8_ratio.png")
        save_figure(plots.plot_energies(by_time, title=f"Fig. 6.9: energies and work, {flabel(10.0)}"),
                    FIG / "creep_fig6_9_energies.png")
    if want("recovery") or want("force_change"):
        # Fig. 6.12 from the last release's run (its 100th break is snapshotted); "force_change"
        # alone reruns that one run of "recovery"
        trs = [float(t) for t in args.releases.split(",")]
        last = creep(10.0, trs[-1], trs[-1] + args.t_recover, snaps=(100,))
        snaps = last.record.snapshots
        if snaps:
            # positions: the reference crossing points (displacements are ≪ 1 μm)
            from semiflex.kinetics.engine import _site_geometry
            ref, _, _ = _site_geometry(net)
            field = stats.force_change_field(snaps[0], net.box.wrap(ref), net.box)
            numbers["force_change"] = {"f_broken": float(np.hypot(*field.f_broken)),
                                       "max_df_other": float(np.hypot(field.df[:, 0], field.df[:, 1]).max()),
                                       "profile_r": field.profile[0].tolist(), "profile_mean_df": field.profile[1].tolist()}
            save_figure(plots.plot_force_change(field, (net.box.Lx, net.box.Ly),
                                                title=f"Fig. 6.12: force changes after one break ({flabel(10.0)})"),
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
        save_figure(plots.plot_autocorrelation(ac, title=f"Fig. 6.10: same-filament break autocorrelation, {flabel(10.0)}"),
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
    from semiflex.atomic import atomic_write_text
    atomic_write_text(npath, json.dumps(numbers, indent=1, default=float))
    print(json.dumps(numbers, default=float)[:4000])


# ============================================================================ mesh
def cmd_mesh(args):
    """Elastic state at F (boundary) 10 pN, 80 % bonded, for several max_segment: node count,
    elastic strain, crosslink-force statistics; the Ch. 6 mesh must resolve ℓ_c."""
    from semiflex.generate import build_network
    from semiflex.kinetics.engine import LabileSimulation, Schedule
    from semiflex.protocols.creep import load_creep_config

    spec, cfg, _ = load_creep_config(args.config)
    rows = []
    for ms in [float(v) for v in args.segments.split(",")]:
        net, rep = build_network(replace(spec, max_segment=ms))
        sim = LabileSimulation.create(net, cfg.kinetics, Schedule.creep(10.0, None, 1e12), bonded_fraction=0.8, seed=1,
                                      options=replace(cfg.options, checkpoint_every=0))
        sim.start()
        f = sim.force_magnitudes()[sim.bonds.active]
        _, d0, _ = net.segments
        rows.append({"max_segment": ms, "l_c": rep.l_c, "n_nodes": net.n_nodes, "n_sites": net.n_crosslinks,
                     "segment_mean": float(np.hypot(d0[:, 0], d0[:, 1]).mean()),
                     "gamma_el_at_10pN": sim.gamma, "f_mean": float(f.mean()), "f_median": float(np.median(f)),
                     "f_p99": float(np.percentile(f, 99)), "f_max": float(f.max()),
                     "energy": dict(sim.eq.evaluation().parts)})
        print(json.dumps(rows[-1]), flush=True)
    if args.out:
        from semiflex.atomic import atomic_write_text
        atomic_write_text(Path(args.out), json.dumps({
            "description": "Mesh effect on the elastic state of the Ch. 6 network (boundary force 10 pN, 80 % "
                           "bonded, seed 1): python benchmarks/bench_creep.py mesh", "rows": rows}, indent=1))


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
            tag = f"reading_{args.scheme}_Fb{fb:g}_T{args.t_end:g}_s{sd}"
            if args.cached_only and not (cache / f"{tag}.h5").exists():
                continue
            rec = _run_cached(cache, tag, fn)
            rows.append(_reading_run_summary(rec, cfg.fit_from))
            r = rows[-1]
            print(f"F_b = {fb:7.3f} pN seed {sd}: {'RUNAWAY at t = %.3g' % r['t_final'] if r['yielded'] else 'steady'}; "
                  f"γ_el {r['elastic_strain']:.3e}, v {r['creep_rate']:.3e} (q3 {r['creep_rate_q3']:.2e}, "
                  f"q4 {r['creep_rate_q4']:.2e}), b(2nd half) {r['bonded_fraction_second_half']:.4f}, "
                  f"{r['events']} events, {r['wall_s']:.0f} s", flush=True)
    _, d0, _ = net.segments
    n_cut = float(np.abs(d0[:, 1]).sum() / net.box.Ly)  # filament crossings of a horizontal line
    if args.figdir:
        Path(args.figdir).mkdir(parents=True, exist_ok=True)
        _reading_figures(cache, args, cfg, Path(args.figdir))
    clock = _step_clock(net, cfg, cache) if args.judge else None
    verdicts = _judge_readings(rows, net, n_cut, cfg.kinetics, clock) if args.judge else None
    if args.out:
        from semiflex.atomic import atomic_write_text
        meta = {"config": os.path.relpath(args.config, ROOT), "n_sites": net.n_crosslinks, "n_nodes": net.n_nodes,
                "l_c": rep.l_c, "box": [net.box.Lx, net.box.Ly], "n_cut": n_cut, "scheme": args.scheme,
                "t_end": args.t_end, "max_strain": args.max_strain, "kinetics": cfg.kinetics.to_dict()}
        atomic_write_text(Path(args.out), json.dumps({"meta": meta, "runs": rows, "step_clock": clock,
                                                      "readings": verdicts},
                                                     indent=1, default=float))


TEXT_FORCES = (5.0, 10.0, 20.0, 30.0, 50.0, 100.0, 200.0)  # Sec. 6.2.3: "F ranges from 5 to 200 pN"
TEXT_ORIGINALS = ((0.23, 0.98), (0.82, 0.54), (3.95, 0.18))  # Figs. 6.7/6.8: release t, originals left


def _reading_figures(cache, args, cfg, figdir):
    """Figs. 6.5/6.6 with F read as the total boundary force (the runs of seed 1 at 5, 10, 20 pN
    and every force of the sweep): creep_fig6_5_creep_boundary.png, creep_fig6_6_rate_boundary.png."""
    from semiflex.viz import kinetics as plots
    from semiflex.kinetics.results import load_result
    from semiflex.viz.figures import save_figure
    from semiflex.protocols.creep import analyse

    def get(fb, sd):
        p = cache / f"reading_{args.scheme}_Fb{fb:g}_T{args.t_end:g}_s{sd}.h5"
        return analyse(load_result(p), fit_from=cfg.fit_from) if p.exists() else None

    sel = [r for r in (get(f, 1) for f in (5.0, 10.0, 20.0)) if r is not None]
    if sel:
        save_figure(plots.plot_creep(sel, title="Fig. 6.5 with F = total boundary force (force_definition = boundary)"),
                    figdir / "creep_fig6_5_creep_boundary.png")
    res = [r for r in (get(f, 1) for f in sorted(float(v) for v in args.boundary_forces.split(","))) if r is not None]
    if res:
        save_figure(plots.plot_creep_rate([r.force for r in res], [r.creep_rate for r in res],
                                          yielded=[r.yielded for r in res],
                                          title="Fig. 6.6 with F = total boundary force: runaway above 10 pN",
                                          xlabel="total boundary force F (pN)"),
                    figdir / "creep_fig6_6_rate_boundary.png")


def _step_clock(net, cfg, cache):
    """Fig. 6.4's "around forty thousand steps are run until the simulation time reaches 4":
    the simulation time (our unit) that 40 000 dissertation-scheme steps cover, unloaded from
    30 % bonded, for the three (p_off, p_on) of Fig. 6.4 (cached in ``cache``)."""
    from semiflex.kinetics.engine import LabileSimulation, Schedule

    path = Path(cache) / "step_clock.json"
    if path.exists():
        return json.loads(path.read_text())
    out = {}
    for po, pn in ((0.2, 0.8), (0.5, 0.5), (0.7, 0.3)):
        kin = replace(cfg.kinetics, scheme="dissertation", p_off=po, p_on=pn)
        sim = LabileSimulation.create(net, kin, Schedule.creep(0.0, None, 1e9), bonded_fraction=0.3, seed=2,
                                      options=replace(cfg.options, checkpoint_every=0, record_every=1000))
        sim.run(max_steps=40000)
        out[f"{po}_{pn}"] = {"p_off": po, "p_on": pn, "t_after_40000_steps": sim.t,
                             "events": sim.n_breaks + sim.n_binds, "bonded_final": sim.bonded_fraction,
                             "unit_if_t_is_4": sim.t / 4.0}
    path.write_text(json.dumps(out, indent=1))
    return out


def _originals_at(t_grid, S, t):
    """The measured fraction of originals left S(t) (our time), extended past the run with
    the decay rate of its last quarter."""
    t_grid, S = np.asarray(t_grid), np.asarray(S)
    T = t_grid[-1]
    if t <= T:
        return float(np.interp(t, t_grid, S))
    q = t_grid >= 0.75 * T
    k = -np.polyfit(t_grid[q], np.log(np.maximum(S[q], 1e-300)), 1)[0]
    return float(S[-1] * np.exp(-k * (t - T)))


def _judge_time_units(runs10, kin, clock):
    """Fig. 6.7/6.8: 98, 54, 18 % of the originals left at the text's t = 0.23, 0.82, 3.95
    under F = 10 pN, for candidate time units (t_ours = c · t_text)."""
    S = np.mean([r["original_fraction"] for r in runs10], axis=0)
    tg = runs10[0]["original_t"]
    cands = {"1/(p_on+p_off) (this code's unit)": 1.0 / (kin.p_on + kin.p_off),
             "1/p_off (Fig. 6.7 caption)": 1.0 / kin.p_off}
    if clock:
        c0 = clock.get(f"{kin.p_off}_{kin.p_on}") or next(iter(clock.values()))
        cands["40 000 steps = t 4 (Fig. 6.4)"] = c0["unit_if_t_is_4"]
    cs = np.exp(np.linspace(np.log(0.01), np.log(50), 400))
    err = [sum((np.log(_originals_at(tg, S, c * t)) - np.log(s)) ** 2 for t, s in TEXT_ORIGINALS) for c in cs]
    cands["best fit"] = float(cs[int(np.argmin(err))])
    out = {}
    for name, c in cands.items():
        pred = [_originals_at(tg, S, c * t) for t, _ in TEXT_ORIGINALS]
        out[name] = {"c": c, "predicted": pred, "text": [s for _, s in TEXT_ORIGINALS],
                     "max_abs_error": float(max(abs(p_ - s) for p_, (_, s) in zip(pred, TEXT_ORIGINALS))),
                     "consistent": bool(all(abs(p_ - s) <= 0.05 for p_, (_, s) in zip(pred, TEXT_ORIGINALS)))}
    # any clock: originals never outlive the unloaded rate, S(t) ≤ exp(-p_off t), so 98 % at
    # t_text = 0.23 needs c ≤ -ln(0.98)/(p_off · 0.23)
    out["bound_c_max_from_98pct"] = float(-np.log(0.98) / (kin.p_off * 0.23))
    return out


def _judge_readings(rows, net, n_cut, kin, clock=None):
    """Each candidate reading F → boundary force c·F, judged against the statements of
    Sec. 6.3 with the measured runs (docs/results_ch6_reading.md states the rule)."""
    Lx, Ly = net.box.Lx, net.box.Ly
    readings = {"boundary": 1.0, "strain_conjugate": 1.0 / Ly, "per_unit_length": Lx,
                "per_boundary_crossing_filament": n_cut, "delta_in_nm": 1e-3}
    by_f = {}
    for r in rows:
        by_f.setdefault(round(r["boundary_force"], 9), []).append(r)
    runaway_min = min((f for f, rs in by_f.items() if any(x["yielded"] for x in rs)), default=np.inf)
    f_min = min(by_f)
    # one run's time average of the bonded fraction over [T/2, T] fluctuates by
    # sqrt(b(1-b)/N · (2τ/T')(1 - τ/T'(1 - e^(-T'/τ)))), τ = 1/(p_on + p_off), T' = T/2
    b0 = kin.bonded_fraction_unloaded
    tau = 1.0 / (kin.p_on + kin.p_off)
    Tp = 0.5 * max(r["t_end"] for r in rows)
    sd_b = float(np.sqrt(b0 * (1 - b0) / net.n_crosslinks * (2 * tau / Tp) * (1 - tau / Tp * (1 - np.exp(-Tp / tau)))))
    out = {"sd_bonded_fraction_single_run": sd_b, "runaway_min_measured": runaway_min}
    for name, c in readings.items():
        per_f = []
        for F in TEXT_FORCES:
            fb = round(c * F, 9)
            rs = by_f.get(fb)
            if rs:
                steady = not any(x["yielded"] for x in rs)
                per_f.append({"F": F, "boundary_force": fb, "measured": True, "steady": steady,
                              "bonded": float(np.mean([x["bonded_fraction_second_half"] for x in rs])),
                              "creep_rate": float(np.mean([x["creep_rate"] for x in rs])) if steady else None,
                              "elastic_strain": float(np.mean([x["elastic_strain"] for x in rs])),
                              "t_runaway": None if steady else float(np.mean([x["t_final"] for x in rs])),
                              "runs": len(rs)})
            elif fb >= runaway_min:
                per_f.append({"F": F, "boundary_force": fb, "measured": False, "steady": False,
                              "note": f"above the measured runaway force {runaway_min:g} pN"})
            elif fb < f_min:
                per_f.append({"F": F, "boundary_force": fb, "measured": False, "steady": True,
                              "note": f"below the smallest measured force {f_min:g} pN (linear regime)"})
            else:
                per_f.append({"F": F, "boundary_force": fb, "measured": False, "steady": None, "note": "not run"})
        st = {}
        st["S1_steady_5_to_200"] = all(x["steady"] for x in per_f)
        b = {x["F"]: x.get("bonded") for x in per_f if x["F"] in (5.0, 10.0, 20.0)}
        ok_b = all(x["measured"] and x["steady"] for x in per_f if x["F"] in (5.0, 10.0, 20.0))
        if ok_b:
            d5, d10, d20 = b0 - b[5.0], b[5.0] - b[10.0], b[10.0] - b[20.0]
            st["S2_bonded_below_0.8_and_ordered"] = bool(d5 > 2 * sd_b and d10 > 2 * np.sqrt(2) * sd_b
                                                          and d20 > 2 * np.sqrt(2) * sd_b)
            st["S2_detail"] = {"b5": b[5.0], "b10": b[10.0], "b20": b[20.0], "threshold_single": 2 * sd_b,
                               "threshold_pair": 2 * np.sqrt(2) * sd_b}
        else:
            st["S2_bonded_below_0.8_and_ordered"] = False
            st["S2_detail"] = ("no steady state at one of 5, 10, 20 pN" if any(
                x["steady"] is False for x in per_f if x["F"] in (5.0, 10.0, 20.0)) else
                "5, 10, 20 pN lie below the smallest measured force: deficits below those measured there")
        # Sec. 6.3.1, second check: "whether the effect from loading can shift the stabilized
        # number of intact crosslinks to the correct direction" — a detectable drop somewhere
        deficits = [b0 - x["bonded"] for x in per_f if x.get("bonded") is not None and x["steady"]]
        st["S2a_load_lowers_bonded_fraction"] = bool(deficits and max(deficits) > 2 * sd_b)
        el = [x.get("elastic_strain") for x in per_f if x["F"] in (5.0, 10.0, 20.0)]
        if all(e is not None for e in el):
            ratios = [e / el[0] for e in el]
            st["S3_elastic_1_2_4"] = bool(np.allclose(ratios, [1, 2, 4], rtol=0.05))
            st["S3_ratios"] = ratios
        steady = [x for x in per_f if x.get("creep_rate") is not None]
        v = [x["creep_rate"] for x in steady]
        st["S4_faster_at_higher_force"] = bool(len(v) >= 2 and all(b_ > a_ for a_, b_ in zip(v, v[1:]))) \
            and st["S1_steady_5_to_200"]
        if len(steady) >= 3 and all(x > 0 for x in v):
            Fs = np.array([x["F"] for x in steady])
            lv = np.log(v)
            slopes = np.diff(lv) / np.diff(Fs)  # d ln v / dF between neighbours, 1/pN
            st["S5_log_slopes_per_pN"] = slopes.tolist()
            # "exponential for moderate loads, then increases more slowly at higher loads": the
            # slope of ln v is about constant up to 100 pN (the 5–10 pN slope within 1.5× the
            # median slope of 10–100 pN; v ∝ F would give 5×) and falls to < 1/2 of it at 100–200
            mid = float(np.median(slopes[1:-1])) if slopes.size > 2 else float("nan")
            st["S5_detail"] = {"first_over_moderate": float(slopes[0] / mid), "last_over_moderate": float(slopes[-1] / mid)}
            st["S5_exponential_then_slower"] = bool(st["S1_steady_5_to_200"] and slopes[0] <= 1.5 * mid
                                                    and slopes[-1] < 0.5 * mid)
        else:
            st["S5_exponential_then_slower"] = False
        r10 = by_f.get(round(c * 10.0, 9))
        if r10 and not any(x["yielded"] for x in r10):
            st["S6_time_units"] = _judge_time_units(r10, kin, clock)
            st["S6_originals_98_54_18"] = any(v["consistent"] for k, v in st["S6_time_units"].items()
                                              if isinstance(v, dict))
        else:
            st["S6_originals_98_54_18"] = False
        out[name] = {"factor": c, "forces": per_f, "statements": st}
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd")
    for name in ("speed", "methods", "study", "bell", "readings", "mesh"):
        s = sub.add_parser(name)
        s.add_argument("--config", default=str(ROOT / "examples" / "creep.toml"))
        s.add_argument("--events", type=int, default=2000 if name == "speed" else 300)
        s.add_argument("--tol", type=float, default=None)
        if name == "speed":
            s.add_argument("--scheme", default="", help="gillespie, dissertation or both (default)")
            s.add_argument("--boundary-force", dest="boundary_force", type=float, default=None,
                           help="physical boundary force, pN (default: the config's F and force_definition)")
        if name == "bell":
            s.add_argument("--forces", default="2.5,5,10,20,30,50,100,200")
            s.add_argument("--check-force", dest="check_force", type=float, default=50.0)
        if name == "mesh":
            s.add_argument("--segments", default="0.5,0.25,0.18,0.12")
            s.add_argument("--out", default="")
        if name == "readings":
            s.add_argument("--cache", default="/tmp/semiflex_creep_readings")
            s.add_argument("--boundary-forces", dest="boundary_forces",
                           default="0.2,0.4,0.8,1.2,2,4,5,8,10,20,30,50,100,200")
            s.add_argument("--seeds", default="1")
            s.add_argument("--scheme", default="gillespie")
            s.add_argument("--t-end", dest="t_end", type=float, default=4.0)
            s.add_argument("--max-strain", dest="max_strain", type=float, default=0.02)
            s.add_argument("--out", default="")
            s.add_argument("--judge", action="store_true", help="judge the candidate readings of F")
            s.add_argument("--cached-only", dest="cached_only", action="store_true",
                           help="use only the runs already in --cache (skip the missing ones)")
            s.add_argument("--figdir", default="", help="write the boundary-reading Figs. 6.5/6.6 here")
        if name == "study":
            s.add_argument("--cache", default="/tmp/semiflex_creep_study")
            s.add_argument("--only", default="",
                           help="comma-separated parts: unloaded, sweep, recovery, holds, stats, "
                                "force_change (Fig. 6.12 alone: the one run of recovery it needs)")
            s.add_argument("--figdir", default=str(FIG))
            s.add_argument("--forces", default="5,10,20,30,50,100,200")
            s.add_argument("--releases", default="0.1,3.15,8.9",
                           help="Fig. 6.7 releases: 98, 54, 18 %% of the originals left at 10 pN (preset)")
            s.add_argument("--t-fixed-release", dest="t_fixed_release", type=float, default=2.5)
            s.add_argument("--t-recover", dest="t_recover", type=float, default=4.0)
            s.add_argument("--t-creep", dest="t_creep", type=float, default=4.0)
            s.add_argument("--t-unloaded", dest="t_unloaded", type=float, default=8.0)
            s.add_argument("--max-lag", dest="max_lag", type=int, default=200)
            s.add_argument("--seeds", default="1,2")
            s.add_argument("--hold-forces", dest="hold_forces", default="2.5,5")
            s.add_argument("--hold-releases", dest="hold_releases", default="1.5,4,8",
                           help="release times; one list for all --hold-forces or one per force, ';'-separated")
            s.add_argument("--ratio-forces", dest="ratio_forces", default="5,10,20,30")
            s.add_argument("--ratio-releases", dest="ratio_releases", default="0.1,3.15,8.9")
            s.add_argument("--max-strain", dest="max_strain", type=float, default=0.02,
                           help="stop a run as yielded beyond this strain (runaway unbinding)")
    args = ap.parse_args(argv)
    if args.cmd is None:
        args = ap.parse_args(["speed"] + (argv or sys.argv[1:]))
    {"speed": cmd_speed, "methods": cmd_methods, "study": cmd_study, "bell": cmd_bell,
     "readings": cmd_readings, "mesh": cmd_mesh}[args.cmd](args)


if __name__ == "__main__":
    main()
