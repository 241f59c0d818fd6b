"""The study tasks — one registry, :data:`TASKS`, the only dispatch of a study run — and the
metrics of the figures that need more than a modulus: displacement fields (Fig. 3.7),
non-affinity at a shear angle (the inset of Fig. 5.2) and the spatial correlation of the
buckling measure B under finite shear (Figs. 5.8–5.9).

Each task takes a built network (and its build report) and the run's options and returns a
JSON-able metrics dict; list-valued entries are curves (one value per abscissa). Units: μm,
pN, strains dimensionless. The shear angle φ is that of Sec. 5.2 (:mod:`semiflex.box`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Callable, Literal, Optional

import numpy as np
import msgspec

from semiflex.affine import AFFINE_FORMULAS, L_over_lambda, matrix_l_c, measured_L_over_lc
from semiflex.box import rotated_shear, shear_angle
from semiflex.energy.model import EnergyModel
from semiflex.solve import SHEAR_METHODS
from semiflex.errors import InputError, SemiflexError
from semiflex.schema import Meta, Table, describe, dump, fields, parse, problems, real


def nonaffine_field(model: EnergyModel, phi: float = 0.0, director: float = 0.0, lr=None) -> np.ndarray:
    """δu/δγ (n_nodes, 2), μm per unit strain, of shear at angle φ about the reference state:
    −E_uu⁺ E_uF vec(dF) with dF = d rotated_shear/dγ, from the linear response ``lr`` (computed
    if not given; zero modes handled there)."""
    from semiflex.solve.response import linear_response

    lr = linear_response(model) if lr is None else lr
    return model.displacements(lr.nonaffine_field(rotated_shear(1.0, phi, director) - np.eye(2)))


def _rigid_response(model, what: str):
    """The linear response of ``model``, refused (NotRigidError naming ``what``) when the
    spanning cluster is floppy: the non-affine field is then round-off, and so is anything made
    from it, including the equilibria of a small-strain sweep (they are not unique); the
    ``stiffen`` task follows a floppy network to the strain where it becomes rigid."""
    from semiflex.protocols.measure import require_rigid
    from semiflex.solve.response import linear_response

    lr = linear_response(model)
    require_rigid(model, lr, what)
    return lr


def field_metrics(net, rep, opts: dict) -> dict:
    """Fig. 3.7: size of the non-affine part of the linear-response displacement field.

    ``nonaffine_ratio`` = rms|δu_na| / rms|δu_aff| over the nodes, per unit strain, where
    δu_aff = (F − I)X with X measured from the box centre (rms of the affine field
    L_y/√12 for simple shear of a square box): 0 for an affine deformation, O(1) when the
    non-affine displacements are as large as the affine ones."""
    model = EnergyModel(net)
    lr = _rigid_response(model, "the non-affine displacement field")
    u = lr.nonaffine_per_strain
    X = net.positions - net.box.lengths / 2.0
    aff = X @ (rotated_shear(1.0, 0.0) - np.eye(2)).T
    ratio = float(np.sqrt(np.mean(np.sum(u**2, axis=1)) / np.mean(np.sum(aff**2, axis=1))))
    return {"nonaffine_ratio": ratio, "G": lr.G, "G_born": lr.G_born, "G_over_G_born": lr.G / lr.G_born,
            "L_over_lambda": L_over_lambda(net, matrix_l_c(net, rep)), "n_dof": model.n_free, "l_c": rep["l_c"]}


def _directional_correlation(C: np.ndarray, angle: float, lags=(1, 2)) -> float:
    """Mean of the lag map C (ny, nx; zero lag at [0, 0], periodic) at lags of k boxes along
    the lab direction ``angle`` (radians), k in ``lags``, nearest grid lag."""
    ny, nx = C.shape
    vals = []
    for k in lags:
        ix = int(round(k * np.cos(angle))) % nx
        iy = int(round(k * np.sin(angle))) % ny
        if (ix, iy) == (0, 0):
            continue
        vals.append(C[iy, ix])
    return float(np.nanmean(vals)) if vals else float("nan")


def buckling_metrics(net, rep, opts: dict) -> dict:
    """Figs. 5.8–5.9: B (5.10) per box between consecutive Newton equilibria of a strain
    sweep at shear angle φ, and the spatial autocorrelation of 1 − B along the compressive
    and the tensile axis of the applied shear (lags of 1 and 2 grid boxes).

    Lists, one entry per step between ``gammas[i-1]`` and ``gammas[i]`` (the first step from
    γ = 0): ``gamma_mid``, ``B_total``, ``corr_compressive``, ``corr_tensile``,
    ``corr_anisotropy`` (= compressive − tensile) and ``corr_near`` (radial average at the
    smallest nonzero lag)."""
    from semiflex.analysis.buckling import buckling_map
    from semiflex.protocols.shear import strain_sweep

    gammas = [float(g) for g in opts["gammas"]]
    if len(gammas) < 1 or any(g <= 0 for g in gammas) or gammas != sorted(gammas):
        raise InputError(f"buckling task: gammas must be increasing positive strains, got {gammas}")
    phi = float(opts["phi"])
    director = float(net.species[0].orientation.director)
    n_grid = int(opts["grid"])
    model = EnergyModel(net)
    _rigid_response(model, "the buckling measure (use the stiffen task for a floppy network)")
    sw = strain_sweep(model, gammas, method="newton", phi=phi, director=director)
    sw.require_converged()
    a = shear_angle(phi, director)  # lab angle of the shear direction
    comp, tens = a - np.pi / 4, a + np.pi / 4  # simple shear compresses along t̂ rotated by −45°
    u_prev, F_prev = np.zeros((net.n_nodes, 2)), np.eye(2)
    out = {k: [] for k in ("gamma_mid", "B_total", "corr_compressive", "corr_tensile", "corr_anisotropy",
                           "corr_near")}
    for i, (g, x) in enumerate(zip(gammas, sw.states)):
        F = rotated_shear(g, phi, director)
        u = model.displacements(x)
        bm = buckling_map(net, u_prev, F_prev, u, F, n_grid=n_grid, model=model)
        c = _directional_correlation(bm.b_corr_map, comp)
        t = _directional_correlation(bm.b_corr_map, tens)
        out["gamma_mid"].append(0.5 * ((gammas[i - 1] if i else 0.0) + g))
        out["B_total"].append(float(bm.B_total))
        out["corr_compressive"].append(c)
        out["corr_tensile"].append(t)
        out["corr_anisotropy"].append(c - t)
        out["corr_near"].append(float(bm.b_corr[1]) if bm.b_corr.size > 1 else float("nan"))
        u_prev, F_prev = u, F
    out.update({"gammas": gammas, "L_over_lambda": L_over_lambda(net, matrix_l_c(net, rep)), "n_dof": model.n_free,
                "l_c": rep["l_c"], "phi": phi})
    return out


def exact_tangents(model, sweep, phi: float, director: float):
    """Exact tangent modulus G_γ = dσ/dγ = (1/A) d²E/dγ² (pN/μm) at every equilibrium of a
    sweep: the linear response about the deformed state (x_γ, F_γ) along the shear axes of φ
    (not a one-sided difference of σ, which is biased at the first strain). NaN where the
    equilibrium found is not a strict minimum."""
    import numpy as np

    from semiflex.box import rotated_shear
    from semiflex.errors import NotRigidError
    from semiflex.solve.response import linear_response

    out = []
    for g, x in zip(sweep.gammas, sweep.states):
        try:
            lr = linear_response(model, F=rotated_shear(g, phi, director), x=x)
            out.append(lr.shear_modulus(phi, director))
        except NotRigidError:
            out.append(float("nan"))
    return np.array(out)


def composition_metrics(spec, L_over_lambda=None) -> dict:
    """Length densities (μm/μm², per μm³ in 3D) and, for bidisperse species, ρ_l·L_s and ρ_s·L_s
    (Fig. 3.1); for a lattice its bond occupation p, size n and dimension."""
    from semiflex.species import Bidisperse

    from semiflex.generate import NetworkSpec

    if not isinstance(spec, NetworkSpec):  # a lattice: its occupation, no placed filaments
        return {"p": float(spec.p), "lattice_n": int(spec.n), "dim": spec.dim}
    counts = spec.counts()
    A = spec.box.measure  # the area, or the volume of a 3D box (densities per μm³)
    out = {"length_density": float(sum(n * s.lengths.mean() for s, n in zip(spec.species, counts)) / A),
           "number_density": float(counts[0] / A), "n_placed_total": int(sum(counts))}
    d = spec.species[0].lengths
    if isinstance(d, Bidisperse):
        x = d.number_fraction
        n = counts[0]
        out["rho_long_Ls"] = float(n * x * d.L_long / A * d.L_short)
        out["rho_short_Ls"] = float(n * (1 - x) * d.L_short / A * d.L_short)
        out["long_length_fraction"] = float(d.length_fraction)
        if L_over_lambda:
            lam = d.mean() / L_over_lambda
            out["long_over_lambda"] = float(x * d.L_long / lam)  # N_l L_l / (N λ), Fig. 3.3
            out["short_over_lambda"] = float((1 - x) * d.L_short / lam)
    if len(spec.species) > 1:
        out["impurity_density"] = float(counts[1] / A)
    out["S_target"] = float(spec.species[0].orientation.order_parameter)
    out["l_b"] = float(spec.species[0].l_b)  # μm, the matrix species'
    out["mean_length"] = float(spec.species[0].lengths.mean())
    if spec.box.dim == 3:  # the rods' reduced number density ρL³ and capture distance r_c/L
        Lm = float(spec.species[0].lengths.mean())
        out["rho_L3"] = float(counts[0] / A * Lm**3)
        out["capture_over_L"] = float(spec.rods.capture / Lm)
    return out


def theory_metrics(spec) -> dict:
    """Closed-form ℓ_c and ⟨L⟩/λ of species 0 at the configured density (no network built): the
    formula :func:`semiflex.affine.l_c_closed_form` picks for a planar network (NaN where none
    applies) and λ with the density's own z (4.1); (3D.5) for monodisperse 3D rods, whose
    L/λ is NaN ((4.1) is planar). A lattice has no density to read: InputError."""
    from semiflex import theory
    from semiflex.affine import l_c_closed_form
    from semiflex.generate import NetworkSpec

    if not isinstance(spec, NetworkSpec):
        raise InputError("the theory task reads the density of a random network; a lattice has none "
                         "(its bond length is its crosslink spacing)")
    sp = spec.species[0]
    d = sp.lengths
    nan = float("nan")
    if spec.box.dim == 3:
        if hasattr(d, "L"):
            rho = spec.counts()[0] * d.L / spec.box.measure
            lc = float(d.L / theory.L_over_lc_rods_3d(rho, d.L, spec.rods.capture, spec.rods.S))
        else:
            lc = nan
        out = {"l_c_theory": lc, "L_over_lambda": nan}
    else:
        lc, _ = l_c_closed_form(spec.counts()[0] / spec.box.area, d, sp.orientation.order_parameter)
        L_lam = float(d.mean() / theory.nonaffinity_length(lc, sp.l_b, spec.densities[0].z)) if np.isfinite(lc) else nan
        out = {"l_c_theory": lc, "L_over_lambda": L_lam}
    out.update(composition_metrics(spec, out["L_over_lambda"]))
    return out

# ============================================================================ the task registry
def linear_metrics(net, rep, spec, opts: dict) -> dict:
    """``linear``: :func:`~semiflex.protocols.measure.measure_shear` (G, G/G_affine, Born term,
    partition) plus the stretch fraction and the stretch and bend shares of each species, and
    the stretching and bending energy per network filament of each species per unit strain²
    (``energy_per_filament.<stretch|bend>.<species>``, pN·μm; the inset of Fig. 4.3)."""
    from semiflex.protocols.measure import measure_shear

    s = measure_shear(net, rep, method=opts["method"],
                      strain=opts["strain"], phi=float(opts["phi"]),
                      affine=opts["affine"])
    metrics = {k: v for k, v in s.to_dict().items() if not isinstance(v, (dict, list))}
    metrics["rigid"] = 0.0 if s.extras.get("floppy") else 1.0  # 0: spans, but G is round-off (floppy)
    metrics["L_over_l_c"] = measured_L_over_lc(net, matrix_l_c(net, rep))
    metrics["partition"] = s.partition
    for sp_name in s.partition.get("stretch", {}):
        st_ = s.partition["stretch"][sp_name]
        bd_ = s.partition.get("bend", {}).get(sp_name, 0.0)
        if st_ + bd_ > 0:
            metrics[f"stretch_fraction.{sp_name}"] = st_ / (st_ + bd_)
        tot = sum(sum(v.values()) if isinstance(v, dict) else v for v in s.partition.values())
        if tot > 0:
            metrics[f"stretch_share.{sp_name}"] = st_ / tot
            metrics[f"bend_share.{sp_name}"] = bd_ / tot
    if opts["floppy_model"]:  # Sec. 5.3, (5.9): G(S)/G(0) at fixed density, the prefactor unknown
        from semiflex.protocols.nematic import floppy_mode_G_ratio, nematic_parameters

        p = nematic_parameters(net, order="nominal")
        r = float(floppy_mode_G_ratio(p["S"], p["rho"], p["L"])[0])
        metrics["floppy_ratio"] = r
        metrics["G_over_floppy"] = float(s.G) / r if r > 0 else float("nan")
    # per filament of the network (the filaments placed, less those pruned as dangling)
    for i, sp in enumerate(net.species):
        n_fil = int(np.unique(net.filament_source[net.filament_species == i]).size)
        for term in ("stretch", "bend"):
            e = s.partition.get(term, {}).get(sp.name)
            if n_fil and e is not None:
                metrics[f"energy_per_filament.{term}.{sp.name}"] = e / n_fil
    return metrics


def elastic_metrics(net, rep, spec, opts: dict) -> dict:
    """``elastic``: C_ijkl of a nematic (or isotropic) monodisperse network in the director frame
    (:func:`semiflex.protocols.nematic.elastic_constants`), each component over the affine
    prediction (5.6) at the network's ρ and S (``<C>_over_affine``) and the Born tensor's over
    (5.6) (``<C>_born_over_affine``); pN/μm."""
    from semiflex.protocols.nematic import elastic_constants

    lr = _rigid_response(EnergyModel(net), "C_ijkl")
    ec = elastic_constants(net, rep, response=lr, order=opts["order"])
    m = {"L_over_lambda": ec.L_over_lambda, "S": ec.S, "S_measured": ec.S_measured, "rho": ec.rho,
         "max_deviation": ec.max_deviation, "l_c": rep["l_c"]}
    born = ec.born_ratios()
    for k, r in ec.ratios().items():
        m[k] = ec.measured[k]
        m[f"{k}_affine"] = ec.affine[k]
        m[f"{k}_over_affine"] = r
        m[f"{k}_born_over_affine"] = born[k]
    return m


def nonaffinity_metrics(net, rep, spec, opts: dict) -> dict:
    """``nonaffinity``: Γ(r) of the linear-response field (Sec. 3.3; at shear angle ``phi``, the
    Δ(r) of the Fig. 5.2 inset), and with ``density_species`` the correlation of the Γ map with
    that species' length-density map (``grid`` boxes per side)."""
    from semiflex.analysis.nonaffinity import nonaffinity_linear

    model = EnergyModel(net)
    lr = _rigid_response(model, "Γ(r)")
    v = lr.nonaffine_per_strain
    if float(opts["phi"]) != 0.0:  # Δ(r) of Sec. 5.3 for shear at angle φ (Fig. 5.2 inset)
        v = nonaffine_field(model, float(opts["phi"]), float(net.species[0].orientation.director), lr)
    prof = nonaffinity_linear(net, v, seed=int(opts["seed"]))
    metrics = {"r_over_lc": list(map(float, prof.r_over_lc)), "Gamma": list(map(float, prof.nonaffinity)),
               "r_over_L": list(map(float, prof.r / net.species[0].lengths.mean())),
               "L_over_lambda": L_over_lambda(net, matrix_l_c(net, rep)), "G": lr.G, "n_dof": model.n_free, "l_c": rep["l_c"],
               "l_c_profile": float(prof.l_c)}
    dens_sp = opts["density_species"]
    if dens_sp:
        from semiflex.analysis.maps import gamma_map, length_density_map, map_correlation

        grid = int(opts["grid"])
        gm = gamma_map(net, v, linear=True, n_grid=grid)
        corr = map_correlation(gm, length_density_map(net, dens_sp, n_grid=grid), net.box)
        metrics.update({"map_correlation": float(corr.pearson), "map_correlation_ci_low": float(corr.ci_low),
                        "map_correlation_ci_high": float(corr.ci_high)})
    return metrics


def delta_G_metrics(net, rep, spec, opts: dict) -> dict:
    """``delta_G``: exact tangent moduli along +π/4 and −π/4 to the matrix director over the
    strains ``gammas`` and ΔG_γ/G_affine = (G(+π/4) − G(−π/4))/G_affine (Fig. 5.4)."""
    from semiflex.affine import affine_modulus
    from semiflex.protocols.shear import strain_sweep

    model = EnergyModel(net)
    _rigid_response(model, "ΔG_γ (use the stiffen task for a floppy network)")
    gam = opts["gammas"]
    tang = {}
    # φ of Sec. 5.2 (semiflex.box) to the matrix director: "plus" = +π/4 stretches the
    # director (tension), "minus" = −π/4 compresses it; ΔG_γ = G(+π/4) − G(−π/4) (Fig. 5.4)
    director = float(spec.species[0].orientation.director)
    fd = {}
    for name, ph in (("plus", np.pi / 4), ("minus", -np.pi / 4)):
        sw = strain_sweep(model, gam, method="newton", phi=ph, director=director)
        sw.require_converged()
        tang[name] = exact_tangents(model, sw, ph, director)
        fd[name] = sw.tangent_modulus() if len(gam) > 1 else np.full(len(gam), np.nan)
    Ga, _ = affine_modulus(net, matrix_l_c(net, rep), np.pi / 4, formula=opts["affine"])
    dG = (tang["plus"] - tang["minus"]) / Ga
    return {"gammas": list(map(float, gam)), "G_plus": list(map(float, tang["plus"])),
            "G_minus": list(map(float, tang["minus"])), "G_plus_fd": list(map(float, fd["plus"])),
            "G_minus_fd": list(map(float, fd["minus"])), "delta_G_over_G_affine": list(map(float, dG)),
            "delta_G_first": float(dG[0]), "G_affine": Ga, "L_over_lambda": L_over_lambda(net, matrix_l_c(net, rep)),
            "n_dof": model.n_free, "l_c": rep["l_c"]}


def sweep_metrics(net, rep, spec, opts: dict) -> dict:
    """``sweep``: a Newton strain sweep at shear angle ``phi`` over ``gammas``: energies,
    stresses, the fitted and exact tangent moduli (over G_affine) and the stretch fraction."""
    from semiflex.affine import affine_modulus
    from semiflex.protocols.shear import strain_sweep

    model = EnergyModel(net)
    _rigid_response(model, "a small-strain sweep (use the stiffen task for a floppy network)")
    gam = opts["gammas"]
    phi = float(opts["phi"])  # Sec. 5.2 shear angle to the matrix director (semiflex.box)
    director = float(spec.species[0].orientation.director)
    sw = strain_sweep(model, gam, method="newton", phi=phi, director=director)
    sw.require_converged()
    Ga, Ga_formula = affine_modulus(net, matrix_l_c(net, rep), phi, formula=opts["affine"])
    fr = []
    K = exact_tangents(model, sw, phi, director)
    for g_, x_ in zip(sw.gammas, sw.states):
        part = model.group_totals(model.term_energies(x_, rotated_shear(g_, phi, director)))
        tot = model.term_totals(part)
        E = sum(tot.values())
        fr.append(tot.get("stretch", 0.0) / E if E > 0 else float("nan"))
    return {"gammas": list(map(float, sw.gammas)), "energy": list(map(float, sw.energy)),
            "stress": list(map(float, sw.stress)), "G_fit": sw.modulus_fit(),
            "G_fit_over_G_affine": sw.modulus_fit() / Ga, "G_affine": Ga,
            "G_tangent": list(map(float, K)), "G_tangent_over_G_affine": list(map(float, K / Ga)),
            "G_tangent_fd": list(map(float, sw.tangent_modulus())), "G_affine_formula": Ga_formula,
            "stretch_fraction_vs_gamma": fr, "L_over_lambda": L_over_lambda(net, matrix_l_c(net, rep)),
            "n_dof": model.n_free, "l_c": rep["l_c"]}


def _stress_slope(gamma, sigma, G0) -> list:
    """dσ/dγ / G0 by finite differences of the recorded stresses (second-order central inside,
    one-sided at the ends; ``numpy.gradient`` on the uneven grid): the check on the exact tangent
    K, which it approaches as the recorded strains get closer. NaN for a single point."""
    if len(gamma) < 2:
        return [float("nan")] * len(gamma)
    return (np.gradient(np.asarray(sigma, float), np.asarray(gamma, float)) / G0).tolist()


def _stiffen_curves(net, opts: dict) -> dict:
    """The sweep of the ``stiffen`` tasks on a built network (see :func:`stiffen_metrics`)."""
    from semiflex.analysis.connectivity import connectivity
    from semiflex.errors import ConvergenceError
    from semiflex.protocols import stiffen

    if opts["law"] in ("entropic", "matched_hookean"):
        import dataclasses

        from semiflex.energy.entropic import entropic_terms, matched_hookean

        # (2.16) with one transverse mode (planar filament) or two (as printed), each species at its k_BT
        terms = entropic_terms(net, transverse_modes=opts["transverse_modes"])
        i = next(j for j, t in enumerate(terms) if t.name == "stretch")
        k0L0 = float(np.median(terms[i].linear_modulus))
        if opts["law"] == "matched_hookean":
            # Hookean spans with the entropic law's linear modulus (μ = k0·L0 per span): the same
            # G0, so K/G0 of the two laws differ only by the entropic law's nonlinearity
            terms[i] = matched_hookean(terms[i])
        # the entropic law carries its own stiffness; the species' μ only sets the solvers' force
        # scale, so it is the median span stiffness k0·L0
        net = dataclasses.replace(net, species=tuple(dataclasses.replace(sp, mu=k0L0) for sp in net.species))
        model = EnergyModel(net, terms=terms)
    else:
        if opts["transverse_modes"] != 1:
            raise InputError("stiffen option transverse_modes belongs to the entropic law (law = \"entropic\" "
                             "or \"matched_hookean\")")
        model = EnergyModel(net)
    grid = stiffen.strain_grid(opts["max_strain"], opts["points"], opts["spacing"])
    if opts["lock"] and (opts["symmetric"] or opts["critical"]):
        raise InputError("stiffen option lock (the sweep may end at strain locking) goes with symmetric = false "
                         "and critical = false")
    kw = {"min_step": LOCK_MIN_STEP} if opts["lock"] else {}
    c = stiffen.strain_stiffening(model, grid, keep_states=opts["critical"], **kw)
    locked = not c.converged
    if locked and not (opts["lock"] and c.gamma.size and c.stop_reason.startswith(_BRANCH_ENDS)):
        raise ConvergenceError(f"the sweep ended at γ = {c.gamma[-1] if c.gamma.size else 0:.4g}: {c.stop_reason}")
    ratio = c.sigma_yy / np.where(c.sigma != 0, c.sigma, np.nan)
    if opts["symmetric"]:
        minus = stiffen.strain_stiffening(model, -grid)
        if not minus.converged:
            raise ConvergenceError(f"the sweep to −γ ended at γ = {minus.gamma[-1] if minus.gamma.size else 0:.4g}: "
                                   f"{minus.stop_reason}")
        ratio = stiffen.even_normal_stress(c, minus)["ratio"]
    out = {"gammas": c.gamma.tolist(), "K": c.K.tolist(), "K_over_G0": (c.K / c.G0).tolist(),
           "sigma": c.sigma.tolist(), "sigma_yy": c.sigma_yy.tolist(),
           "dsigma_dgamma_over_G0": _stress_slope(c.gamma, c.sigma, c.G0), "normal_ratio": ratio.tolist(),
           "stretch_share_K": c.K_parts.get("stretch", np.zeros_like(c.K)).tolist(), "G0": c.G0,
           "G0_born": c.G0_born, "G0_over_G_born": c.G0 / c.G0_born, "K_max_over_G0": float(c.K.max() / c.G0),
           "K_end_over_G0": float(c.K[-1] / c.G0), "normal_ratio_end": float(ratio[-1]),
           "z": connectivity(net), "n_dof": model.n_free, "substeps": c.substeps, "snaps": c.snaps,
           "sweep_wall_s": c.wall_s}
    if opts["lock"]:  # where the branch ended: γ* and K there (max_strain if it did not)
        out.update(locked=float(locked), gamma_end=float(c.gamma_reached if locked else c.gamma[-1]),
                   K_reached_over_G0=float((c.K_reached if locked else c.K[-1]) / c.G0), stop_reason=c.stop_reason)
    if opts["critical"]:
        try:
            cs = stiffen.critical_strain(model, c)
        except InputError as exc:  # no onset within the sweep: γ_c beyond max_strain
            out.update(gamma_c=float("nan"), exponent_f=float("nan"), critical_note=str(exc))
        else:
            out.update(gamma_c=cs.gamma_c, exponent_f=cs.exponent, exponent_f_stderr=cs.exponent_stderr,
                       K_threshold=cs.K_threshold, critical_note=cs.fit_note)
    return out


def stiffen_metrics(net, rep, spec, opts: dict) -> dict:
    """``stiffen``: a strain-controlled continuation sweep to ``max_strain``
    (:func:`semiflex.protocols.stiffen.strain_stiffening`, shear along x) with the exact
    differential modulus at every point; with ``critical`` the onset strain γ_c and the exponent
    f of K ∝ (γ − γ_c)^f (:func:`~semiflex.protocols.stiffen.critical_strain`); with
    ``symmetric`` a second sweep to −γ for the even part of the normal stress. Lists, one entry
    per strain: ``gammas``, ``K`` (pN/μm), ``K_over_G0``, ``sigma``, ``sigma_yy``,
    ``normal_ratio`` (σ_yy/σ_xy, its even part with ``symmetric``; > 0: the network pulls the
    plates together), ``stretch_share_K``, ``dsigma_dgamma_over_G0`` (finite differences of
    σ between the recorded strains: the check on the exact K); scalars G0, z (crosslink connectivity,
    :mod:`semiflex.analysis.connectivity`), γ_c, f. A sweep that ends before ``max_strain`` is a
    failed run (ConvergenceError with the reason): its curve would not be comparable; with
    ``lock`` the end of the branch (no equilibrium beyond it with steps down to 1e-7: strain
    locking, where an entropic span reaches full extension, or a fold) is a result: ``locked``
    (1.0 or 0.0), ``gamma_end`` (γ*, the last equilibrium; max_strain if the sweep got there),
    ``K_reached_over_G0`` (K there) and the points recorded before it."""
    net, rep, h_eff = _mesh_for_the_law(net, rep, spec, opts)
    out = _stiffen_curves(net, opts)
    out.update(L_over_lambda=L_over_lambda(net, matrix_l_c(net, rep)), l_c=rep["l_c"])
    if h_eff is not None:
        out["l_b_law"] = h_eff
    return out


def _mesh_for_the_law(net, rep, spec, opts: dict):
    """The network again, meshed by the ℓ_b rule with the stretching law's own bending length.

    The default mesh puts elements ≤ max_segment_lb·ℓ_b on every span, ℓ_b = √(κ/μ) with the
    species' μ. The entropic law (and its matched Hookean spans) ignores μ: a span's stretching
    modulus is k0·L0 (:attr:`~semiflex.energy.entropic.EntropicStretch.linear_modulus`), far
    softer, so ℓ_b,law = √(κ/k0L0) (median over the spans) is far shorter than ℓ_b. On the
    nominal ℓ_b F-actin at L_p = 17 μm, L/ℓ_c = 8 got about one element per span and G0 came out
    14–18 % below the mesh-converged value (audit, stop 36). The same placement and crossings are
    meshed again (the build is deterministic in the seed); a configuration that turns the rule off
    (max_segment_lb = 0) keeps its own mesh, and so does a lattice. Returns (net, rep, ℓ_b,law
    (μm) or None)."""
    if opts["law"] not in ("entropic", "matched_hookean") or not getattr(spec, "max_segment_lb", 0):
        return net, rep, None
    import dataclasses

    from semiflex.energy.entropic import entropic_terms
    from semiflex.generate import build_from_spec

    terms = entropic_terms(net, transverse_modes=opts["transverse_modes"])
    st = next(t for t in terms if t.name == "stretch")
    kappa = min(float(sp.kappa) for sp in net.species)
    l_b_law = float(np.sqrt(kappa / np.median(st.linear_modulus)))
    l_b = min(float(sp.l_b) for sp in net.species)
    if l_b_law >= l_b:
        return net, rep, l_b_law
    net2, rep2 = build_from_spec(dataclasses.replace(spec, max_segment_lb=spec.max_segment_lb * l_b_law / l_b))
    return net2, rep2, l_b_law


# ----------------------------------------------------------------------------- typed options
Strain = real(gt=0, le=1)
Angle = real(ge=-2 * np.pi, le=2 * np.pi)
Strains = Annotated[tuple[Strain, ...], Meta(min_length=1, max_length=1000)]
Grid = Annotated[int, Meta(ge=2, le=1000)]
_PHI = "shear angle φ to the director, rad (Sec. 5.2)"
_AFFINE = "the G_affine of the figure's normalisation (semiflex.affine)"


class LinearOptions(Table):
    """Task ``linear``: G from one shear (the linear response by default)."""

    method: describe(Literal[SHEAR_METHODS], 'linear response, newton or lbfgsb') = 'linear'
    strain: describe(Strain, 'strain of the newton/lbfgsb energy modulus') = 0.001
    phi: describe(Angle, _PHI) = 0.0
    affine: describe(Literal[AFFINE_FORMULAS], _AFFINE) = 'auto'
    floppy_model: describe(bool, "also report the two-class floppy-mode model (5.9) of one monodisperse species at the network's ρ, L and requested S: floppy_ratio = G_fm(S)/G_fm(0) and G_over_floppy = G/floppy_ratio (Fig. 5.3)") = False


class ElasticOptions(Table):
    """Task ``elastic``: the elastic constants C_ijkl in the director frame against (5.6)."""

    order: describe(Literal['sample', 'nominal'], 'S and director measured from the placed filaments, or as requested') = 'sample'


class SweepOptions(Table):
    """Task ``sweep``: a quasi-static strain sweep (tangent moduli, energy partition)."""

    gammas: describe(Strains, 'strains in (0, 1]') = (0.001, 0.002, 0.005, 0.01)
    phi: describe(Angle, _PHI) = 0.0
    affine: describe(Literal[AFFINE_FORMULAS], _AFFINE) = 'auto'


class DeltaGOptions(Table):
    """Task ``delta_G``: the difference of the moduli along ±π/4 (Fig. 5.5)."""

    gammas: describe(Strains, 'strains in (0, 1]') = (0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1)
    affine: describe(Literal[AFFINE_FORMULAS], _AFFINE) = 'auto'


class NonaffinityOptions(Table):
    """Task ``nonaffinity``: Γ(r) (and Δ(r) at φ ≠ 0) of the linear response."""

    phi: describe(Angle, _PHI) = 0.0
    seed: describe(Annotated[int, Meta(ge=0, le=2 ** 63 - 1)], 'seed of the sampled pairs') = 0
    density_species: describe(Optional[str], 'species whose density map is correlated') = None
    grid: describe(Grid, 'cells per side of the maps') = 18


class BucklingOptions(Table):
    """Task ``buckling``: the buckling measure B and its correlations under finite shear."""

    gammas: describe(Strains, 'strains in (0, 1]') = (0.002, 0.005, 0.01, 0.02, 0.04)
    phi: describe(Angle, _PHI) = 0.0
    grid: describe(Grid, 'cells per side of the B map') = 18


class StiffenOptions(Table):
    """Task ``stiffen``: a continuation sweep to large strain (K, σ, normal stress, γ_c)."""

    max_strain: describe(Strain, 'largest strain, in (0, 1]') = 0.5
    points: describe(Annotated[int, Meta(ge=1, le=1000)], 'equilibria recorded') = 25
    spacing: describe(Literal['linear', 'log'], 'spacing of the recorded strains') = 'linear'
    critical: describe(bool, 'find the critical strain γ_c and the exponent f') = False
    symmetric: describe(bool, 'also sweep to −γ: the even part of the normal stress') = False
    law: describe(Literal['hookean', 'entropic', 'matched_hookean'], "stretching law: Hookean μ; the entropic force–extension (2.16) of each span (κ, k_BT); or Hookean spans with that law's linear modulus (the same G0). The ℓ_b rule of the mesh then uses the law's √(κ/k0L0), l_b_law in the result") = 'hookean'
    lock: describe(bool, 'the end of the branch before max_strain (strain locking) is a result: γ* = gamma_end, not a failed run (steps down to 1e-7)') = False
    transverse_modes: describe(Literal[1, 2], 'transverse polarisations of the entropic law: 1 (a planar filament) or 2 ((2.16) as printed, a filament in 3D); only with law entropic or matched_hookean') = 1


#: the smallest continuation step of a ``lock`` sweep (it approaches the strain-locking point)
LOCK_MIN_STEP = 1e-7
#: how strain_stiffening says that its branch ended (not a solver failure)
_BRANCH_ENDS = "no stable equilibrium found beyond"


class NoOptions(Table):
    """A task that reads no options."""


# ----------------------------------------------------------------------------- typed results
class Metrics(msgspec.Struct, frozen=True, kw_only=True):
    """Base of a task's result schema: the metrics every run of the task returns, with their
    types (strict: a str where a number is declared is refused; NaN is a float). Metrics a
    task adds only sometimes (per species, ``critical``, ``lock``, ``floppy_model``) are
    allowed beside them undeclared: the schema is what claims and plots can rely on."""


Floats = list[float]


class TheoryResult(Metrics):
    l_c_theory: describe(float, 'ℓ_c of the closed forms (3.3)-(3.4) or (A.15)-(A.16), μm')
    L_over_lambda: describe(float, '<L>/λ at that ℓ_c')
    length_density: float
    number_density: float


class LinearResult(Metrics):
    G: describe(float, 'shear modulus, pN/μm (2D) or pN/μm² (3D); 0 for a floppy network')
    G_affine: float
    G_born: describe(float, 'exact affine modulus of the discretised network, bending included: mesh-dependent where the reference is kinked (3D rods)')
    G_born_stretch: describe(float, 'the Born modulus of stretching and crosslinks alone (mesh-converged)')
    G_over_G_affine: float
    G_over_G_born: float
    G_over_G_born_stretch: float
    L_over_lambda: float
    L_over_l_c: float
    l_c: float
    stretch_fraction: float
    bend_fraction: float
    rigid: describe(float, '1.0, or 0.0 for a network that spans but is floppy (G is round-off)')
    n_dof: int
    n_crosslinks: int
    method: str
    backend: str
    converged: bool
    partition: describe(dict, '{term: {species: energy}} per unit strain², pN·μm')


class NonaffinityResult(Metrics):
    r_over_lc: describe(Floats, 'r over l_c_profile')
    l_c_profile: describe(float, "the crosslink spacing r_over_lc is taken over, μm (the spanning network's, Network.crosslink_spacing; l_c is the build report's)")
    r_over_L: Floats
    Gamma: describe(Floats, 'Γ(r) (Sec. 3.3), one entry per r')
    G: float
    L_over_lambda: float
    n_dof: int


class FieldResult(Metrics):
    nonaffine_ratio: float
    G: float
    G_born: float
    G_over_G_born: float
    n_dof: int


class SweepResult(Metrics):
    gammas: Floats
    energy: Floats
    stress: Floats
    G_tangent: Floats
    G_tangent_over_G_affine: Floats
    G_tangent_fd: Floats
    stretch_fraction_vs_gamma: Floats
    G_fit: float
    G_fit_over_G_affine: float
    G_affine: float
    n_dof: int


class DeltaGResult(Metrics):
    gammas: Floats
    G_plus: Floats
    G_minus: Floats
    delta_G_over_G_affine: Floats
    delta_G_first: float
    G_affine: float
    n_dof: int


class BucklingResult(Metrics):
    gammas: Floats
    gamma_mid: Floats
    B_total: Floats
    corr_compressive: Floats
    corr_tensile: Floats
    corr_anisotropy: Floats
    corr_near: Floats
    n_dof: int


class StiffenResult(Metrics):
    gammas: Floats
    K: describe(Floats, 'differential modulus dσ/dγ, exact, pN/μm')
    K_over_G0: Floats
    sigma: Floats
    sigma_yy: Floats
    normal_ratio: Floats
    stretch_share_K: Floats
    dsigma_dgamma_over_G0: Floats
    G0: float
    G0_born: float
    K_max_over_G0: float
    K_end_over_G0: float
    normal_ratio_end: float
    z: float
    n_dof: int
    substeps: int
    snaps: int


class ElasticResult(Metrics):
    S: float
    S_measured: float
    rho: float
    max_deviation: float
    C1111: float
    C2222: float
    C1212: float
    C1122: float
    C1111_over_affine: float
    C2222_over_affine: float
    C1212_over_affine: float
    C1122_over_affine: float


@dataclass(frozen=True)
class Task:
    """One study task: ``run(net, rep, spec, opts) → metrics`` (JSON-able; lists are curves),
    with ``net``/``rep`` the built network and its build report as a dict (None when
    ``builds_network`` is False), ``spec`` the configuration's spec
    (:func:`semiflex.generate.build_from_spec`: a NetworkSpec, planar or 3D, or a LatticeSpec)
    and ``opts`` the run's task options validated by
    ``Options`` (a :class:`semiflex.schema.Table`: types, bounds, defaults; an option it does
    not declare is refused, so a misspelt option cannot silently run with the default) and
    passed as a dict with every option."""

    name: str
    run: Callable
    Options: type = NoOptions
    builds_network: bool = True
    Result: type = Metrics
    planar: bool = False  # shear angles, 2×2 tensors: refused for a 3D configuration

    def check_spec(self, spec) -> None:
        """InputError before anything is built if the task cannot run on ``spec`` (a planar
        task on a 3D network: ``task field`` failed with a traceback, ``sweep`` with an
        internal 'F must be 3×3')."""
        dim = spec.dim if hasattr(spec, "dim") else spec.box.dim
        if self.planar and dim != 2:
            raise InputError(f"task {self.name!r} is planar (2D networks only: shear angles and the "
                             f"Sec. 5.2 director frame); this configuration is {dim}D")

    @property
    def options(self) -> tuple:
        """The names of the options this task reads."""
        return fields(self.Options)

    def parse_options(self, raw: dict, where: str = "task_options") -> dict:
        """Every option of this task, from ``raw`` and the defaults (ConfigError naming the
        key). The run identity hashes ``raw`` as written, not this."""
        return dump(parse(self.Options, raw, where))

    @property
    def metrics(self) -> tuple:
        """The names of the metrics every run of this task returns (its ``Result`` schema)."""
        return fields(self.Result)

    def check_result(self, metrics: dict) -> dict:
        """``metrics`` if it has every metric of the task's ``Result`` schema with its type;
        SemiflexError naming the first ones otherwise (a task that broke its contract: its
        run is recorded as failed, never stored as a result)."""
        errs = problems(self.Result, metrics)
        if errs:
            shown = "; ".join(errs[:5])
            raise SemiflexError(f"task {self.name!r} returned metrics that do not match its result schema "
                                f"({len(errs)} errors): {shown}")
        return metrics


TASKS: dict = {t.name: t for t in (
    Task("linear", linear_metrics, LinearOptions, Result=LinearResult),
    Task("sweep", sweep_metrics, SweepOptions, Result=SweepResult, planar=True),
    Task("delta_G", delta_G_metrics, DeltaGOptions, Result=DeltaGResult, planar=True),
    Task("nonaffinity", nonaffinity_metrics, NonaffinityOptions, Result=NonaffinityResult),
    Task("theory", lambda net, rep, spec, opts: theory_metrics(spec), builds_network=False, Result=TheoryResult),
    Task("field", lambda net, rep, spec, opts: field_metrics(net, rep, opts), Result=FieldResult, planar=True),
    Task("buckling", lambda net, rep, spec, opts: buckling_metrics(net, rep, opts), BucklingOptions,
         Result=BucklingResult, planar=True),
    Task("stiffen", stiffen_metrics, StiffenOptions, Result=StiffenResult),
    Task("elastic", elastic_metrics, ElasticOptions, Result=ElasticResult, planar=True),
)}
