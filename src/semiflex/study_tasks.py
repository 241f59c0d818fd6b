"""Study tasks for the figures that need more than a modulus: displacement fields (Fig. 3.7),
non-affinity at a shear angle (the inset of Fig. 5.2) and the spatial correlation of the
buckling measure B under finite shear (Figs. 5.8–5.9).

Each task takes a built network (and its build report) and the run's options and returns a
JSON-able metrics dict; list-valued entries are curves (one value per abscissa). Units: μm,
pN, strains dimensionless. The shear angle φ is that of Sec. 5.2 (:mod:`semiflex.box`).
"""

from __future__ import annotations

import numpy as np

from semiflex.affine import L_over_lambda
from semiflex.box import rotated_shear, shear_angle
from semiflex.energy.model import EnergyModel
from semiflex.errors import InputError


def nonaffine_field(model: EnergyModel, phi: float = 0.0, director: float = 0.0, lr=None) -> np.ndarray:
    """δu/δγ (n_nodes, 2), μm per unit strain, of shear at angle φ about the reference state:
    −E_uu⁺ E_uF vec(dF) with dF = d rotated_shear/dγ, from the linear response ``lr`` (computed
    if not given; zero modes handled there)."""
    from semiflex.solve.response import linear_response

    lr = linear_response(model) if lr is None else lr
    return model.displacements(lr.nonaffine_field(rotated_shear(1.0, phi, director) - np.eye(2)))


def field_metrics(net, rep, opts: dict) -> dict:
    """Fig. 3.7: size of the non-affine part of the linear-response displacement field.

    ``nonaffine_ratio`` = rms|δu_na| / rms|δu_aff| over the nodes, per unit strain, where
    δu_aff = (F − I)X with X measured from the box centre (rms of the affine field
    L_y/√12 for simple shear of a square box): 0 for an affine deformation, O(1) when the
    non-affine displacements are as large as the affine ones."""
    from semiflex.solve.response import linear_response

    model = EnergyModel(net)
    lr = linear_response(model)
    u = lr.nonaffine_per_strain
    X = net.positions - net.box.lengths / 2.0
    aff = X @ (rotated_shear(1.0, 0.0) - np.eye(2)).T
    ratio = float(np.sqrt(np.mean(np.sum(u**2, axis=1)) / np.mean(np.sum(aff**2, axis=1))))
    return {"nonaffine_ratio": ratio, "G": lr.G, "G_born": lr.G_born, "G_over_G_born": lr.G / lr.G_born,
            "L_over_lambda": L_over_lambda(net, rep["l_c"]), "n_dof": model.n_free, "l_c": rep["l_c"]}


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

    gammas = [float(g) for g in opts.get("gammas", [0.002, 0.005, 0.01, 0.02, 0.04])]
    if len(gammas) < 1 or any(g <= 0 for g in gammas) or gammas != sorted(gammas):
        raise InputError(f"buckling task: gammas must be increasing positive strains, got {gammas}")
    phi = float(opts.get("phi", 0.0))
    director = float(net.species[0].orientation.director)
    n_grid = int(opts.get("grid", 18))
    model = EnergyModel(net)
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
    out.update({"gammas": gammas, "L_over_lambda": L_over_lambda(net, rep["l_c"]), "n_dof": model.n_free,
                "l_c": rep["l_c"], "phi": phi})
    return out
