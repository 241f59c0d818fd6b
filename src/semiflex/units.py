"""Units and physical constants, defined once.

semiflex works in μm (lengths), pN (forces), pN·μm (energies) and s (time); 2D moduli are in
pN/μm, 3D moduli (and stresses) in pN/μm² (:func:`modulus_unit`). Every module that needs the
thermal energy imports :data:`KBT` from here.
"""

from __future__ import annotations

KBT = 4.1e-3
"""Thermal energy k_BT at room temperature (≈ 297 K), pN·μm."""


def modulus_unit(dim: int) -> str:
    """The unit of a shear modulus or stress of a ``dim``-dimensional network: pN/μm (per unit
    length of a planar box) or pN/μm² (per area, 3D)."""
    return "pN/μm²" if int(dim) == 3 else "pN/μm"
