"""Bridges from a built network to the closed-form predictions of :mod:`semiflex.theory`.

Which formula applies depends on the network: monodisperse isotropic → (4.2) with the
measured ℓ_c of all crossings (before the minimum-spacing rule drops any); polydisperse
isotropic → (A.18); nematic → (5.7)/(B.9). For several species the prediction is that of
the matrix (species 0) alone, as in Chapter 4. Every function returns the value and the
name of the formula used, so reports can say what they compared against.
"""

from __future__ import annotations

import numpy as np

from semiflex import theory


def _matrix(net):
    sp = net.species[0]
    n0 = int(net.meta.get("counts_placed", [np.sum(net.source.species == 0)])[0])
    rho = n0 / net.box.area
    return sp, rho


def affine_modulus(net, l_c: float, phi: float = 0.0) -> tuple[float, str]:
    """Analytic affine shear modulus G_affine (pN/μm) and the equation used."""
    sp, rho = _matrix(net)
    S = sp.orientation.order_parameter
    dist = sp.lengths
    if S > 0 and hasattr(dist, "L"):
        return float(theory.g_affine_nematic(sp.mu, rho, dist.L, S, phi - sp.orientation.director)), "(5.7)"
    if hasattr(dist, "L"):
        return float(theory.g_affine_monodisperse(sp.mu, dist.L, l_c)), "(4.2) with measured l_c"
    return float(theory.g_affine_polydisperse(sp.mu, rho, dist)), "(A.18)"


def l_c_theory(net) -> tuple[float, str]:
    """Analytic mean crosslink spacing ℓ_c (μm) of the matrix species and the equation used."""
    sp, rho = _matrix(net)
    S = sp.orientation.order_parameter
    dist = sp.lengths
    if S > 0 and hasattr(dist, "L"):
        return float(theory.lc_nematic(rho, dist.L, S)), "(5.2)"
    if hasattr(dist, "L"):
        return float(theory.lc_monodisperse(rho, dist.L)), "(A.16)"
    return float(theory.lc_polydisperse(rho, dist)), "(A.15)"


def L_over_lambda(net, l_c: float, z: float = 1.0 / 3.0) -> float:
    """⟨L⟩/λ of the matrix species with λ = ℓ_c (ℓ_c/ℓ_b)^z (4.1)."""
    sp, _ = _matrix(net)
    return float(sp.lengths.mean() / theory.nonaffinity_length(l_c, sp.l_b, z))
