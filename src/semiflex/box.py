"""The periodic simulation cell as an immutable value.

Following JAX-MD's ``periodic_general`` and freud's ``Box``, the box is a frozen value
passed to every geometry call instead of hidden state. The *reference* box is the
rectangle [0, Lx) × [0, Ly); a homogeneous deformation of the cell is a separate 2×2
matrix F (``simple_shear(γ)`` gives Lees–Edwards shear), applied to reference bond
vectors as d = F·d0 + Δu (DESIGN §1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from semiflex.errors import InputError


@dataclass(frozen=True)
class Box:
    """Periodic rectangle of size Lx × Ly (μm)."""

    Lx: float
    Ly: float

    def __post_init__(self) -> None:
        for name in ("Lx", "Ly"):
            raw = getattr(self, name)
            if isinstance(raw, (bool, str)):
                raise InputError(f"box.{name} must be a number (μm), got {raw!r}")
            try:
                v = float(raw)
            except (TypeError, ValueError):
                raise InputError(f"box.{name} must be a number (μm), got {raw!r}") from None
            if not np.isfinite(v) or v <= 0:
                raise InputError(f"box.{name} must be a positive finite length in μm, got {raw!r}")
            object.__setattr__(self, name, v)

    @classmethod
    def square(cls, W: float) -> "Box":
        return cls(W, W)

    @property
    def area(self) -> float:
        """A = Lx·Ly, μm²."""
        return self.Lx * self.Ly

    @property
    def lengths(self) -> np.ndarray:
        """(2,) array [Lx, Ly]."""
        return np.array([self.Lx, self.Ly])

    def wrap(self, x: np.ndarray) -> np.ndarray:
        """Map positions (..., 2) into [0, Lx) × [0, Ly)."""
        x = np.asarray(x, dtype=float)
        # clip only removes roundoff (|x| ~ 1e-18 below 0), so wrap + image·L == x to ~ε·L
        return np.clip(x - self.image(x) * self.lengths, 0.0, np.nextafter(self.lengths, 0.0))

    def image(self, x: np.ndarray) -> np.ndarray:
        """Integer image index (..., 2) of unwrapped positions: x = wrap(x) + image·L."""
        x = np.asarray(x, dtype=float)
        n = np.floor(x / self.lengths)
        # x − n·L can round to exactly L for tiny negative x: count that as the next image
        n = n + (x - n * self.lengths >= self.lengths)
        return n.astype(np.int64)

    def shift(self, n: np.ndarray) -> np.ndarray:
        """Translation vector(s) (..., 2) of integer image offset(s) n."""
        return np.asarray(n, dtype=float) * self.lengths

    def minimum_image(self, d: np.ndarray) -> np.ndarray:
        """Minimum-image version of reference displacement vectors d (..., 2)."""
        d = np.asarray(d, dtype=float)
        return d - np.round(d / self.lengths) * self.lengths

    def to_dict(self) -> dict:
        return {"Lx": self.Lx, "Ly": self.Ly}

    @classmethod
    def from_dict(cls, d: dict) -> "Box":
        if not isinstance(d, dict) or "Lx" not in d or "Ly" not in d:
            raise InputError(f"box must be a table with numeric 'Lx' and 'Ly' (μm), got {d!r}")
        return cls(d["Lx"], d["Ly"])


def simple_shear(gamma: float) -> np.ndarray:
    """Deformation gradient of simple shear along x, F = [[1, γ], [0, 1]] (Lees–Edwards)."""
    return np.array([[1.0, float(gamma)], [0.0, 1.0]])


def rotated_shear(gamma: float, phi: float) -> np.ndarray:
    """Simple shear of amount γ whose shear (displacement) direction makes angle φ with x.

    F = I + γ R(φ) e_x e_yᵀ R(φ)ᵀ; used to shear nematic networks at angle φ to the
    director (Fig. 5.1, B.1).
    """
    c, s = np.cos(phi), np.sin(phi)
    t = np.array([c, s])
    n = np.array([-s, c])
    return np.eye(2) + float(gamma) * np.outer(t, n)
