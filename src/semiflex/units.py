"""Units and physical constants, defined once.

semiflex works in μm (lengths), pN (forces), pN·μm (energies) and s (time); 2D moduli are in
pN/μm. Every module that needs the thermal energy imports :data:`KBT` from here.
"""

from __future__ import annotations

KBT = 4.1e-3
"""Thermal energy k_BT at room temperature (≈ 297 K), pN·μm."""
