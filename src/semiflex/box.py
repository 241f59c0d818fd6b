"""The periodic simulation cell as an immutable value.

Following JAX-MD's ``periodic_general`` and freud's ``Box``, the box is a frozen value
passed to every geometry call instead of hidden state. The *reference* box is the
rectangle [0, Lx) × [0, Ly) (or, with Lz, the cuboid [0, Lx) × [0, Ly) × [0, Lz)); a
homogeneous deformation of the cell is a separate D×D matrix F (``simple_shear(γ)`` gives Lees–Edwards shear), applied to reference bond
vectors as d = F·d0 + Δu (docs/architecture.md, "Elements are linear in (u, F)").

Shear angle φ — the one convention of the whole package
-------------------------------------------------------
φ is the *shear orientation angle* of the dissertation (Sec. 5.2, Fig. 5.1; Appendix B,
Fig. B.1: "the shear direction is +x and the nematic director points at an angle φ with
respect to the x direction"): the angle, counter-clockwise positive, **from the shear
(displacement) direction t̂ to the nematic director n̂**. Every function that takes a
shear angle ``phi`` (``rotated_shear``, ``protocols.shear.strain_sweep`` and
``energy_modulus``, ``solve.response.LinearResponse.shear_modulus``,
``protocols.measure.measure_shear``, ``protocols.nematic``, the study option ``phi``) means
this φ, with a ``director`` argument (lab angle of n̂, radians; default 0: n̂ = e_x) where
the director is not the network's own. Equivalently the lab shear direction is
``shear_angle(φ, director) = director − φ``: with the director along x, t̂ = (cos φ, −sin φ).

Simple shear of amount γ along t̂ with gradient direction m̂ = R(+π/2) t̂ is
F = I + γ t̂ m̂ᵀ. For γ > 0 a line element at angle ψ from t̂ is stretched by
|F ê|² = 1 + γ sin 2ψ + γ² sin²ψ, so with ψ = φ (the director):

* **φ = +π/4 stretches the director** (|F n̂|² = 1 + γ + γ²/2 > 1): the tension branch;
* **φ = −π/4 compresses the director** (|F n̂|² = 1 − γ + γ²/2 < 1 for 0 < γ < 2): the
  compressive branch, which softens by filament buckling (Sec. 5.3: "the network is sheared
  at angle φ = −π/4 … applying compressive stresses to the filaments along n̂. Shearing
  along φ = π/4 puts the nematic filaments under tension"; Figs. 5.5–5.7).

At φ = 0 with the director along x this is ``simple_shear(γ)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from semiflex.errors import InputError


@dataclass(frozen=True)
class Box:
    """Periodic rectangle Lx × Ly (μm), or with ``Lz`` a periodic cuboid Lx × Ly × Lz: the
    reference cell [0, Lx) × [0, Ly) (× [0, Lz)). Every geometry method works on positions of
    shape (..., D) with D = :attr:`dim`."""

    Lx: float
    Ly: float
    Lz: float | None = None

    def __post_init__(self) -> None:
        for name in ("Lx", "Ly", "Lz"):
            raw = getattr(self, name)
            if name == "Lz" and raw is None:
                continue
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

    @classmethod
    def cube(cls, W: float) -> "Box":
        """A periodic cube of side W, μm."""
        return cls(W, W, W)

    @property
    def dim(self) -> int:
        """Spatial dimension D: 2, or 3 when Lz is given."""
        return 2 if self.Lz is None else 3

    @property
    def area(self) -> float:
        """A = Lx·Ly, μm² (a 2D box; a 3D box has a :attr:`volume`)."""
        if self.Lz is not None:
            raise InputError("a 3D box has a volume, not an area (moduli per volume: Box.measure)")
        return self.Lx * self.Ly

    @property
    def volume(self) -> float:
        """V = Lx·Ly·Lz, μm³ (a 3D box)."""
        if self.Lz is None:
            raise InputError("a 2D box has an area, not a volume (moduli per area: Box.measure)")
        return self.Lx * self.Ly * self.Lz

    @property
    def measure(self) -> float:
        """The cell's D-dimensional measure: the area (μm², D = 2) or the volume (μm³, D = 3)
        that moduli and stresses are taken per."""
        return self.area if self.Lz is None else self.volume

    @property
    def lengths(self) -> np.ndarray:
        """(D,) array [Lx, Ly] or [Lx, Ly, Lz]."""
        return np.array([self.Lx, self.Ly] if self.Lz is None else [self.Lx, self.Ly, self.Lz])

    def wrap(self, x: np.ndarray) -> np.ndarray:
        """Map positions (..., D) into the reference cell."""
        x = np.asarray(x, dtype=float)
        # clip only removes roundoff (|x| ~ 1e-18 below 0), so wrap + image·L == x to ~ε·L
        return np.clip(x - self.image(x) * self.lengths, 0.0, np.nextafter(self.lengths, 0.0))

    def image(self, x: np.ndarray) -> np.ndarray:
        """Integer image index (..., D) of unwrapped positions: x = wrap(x) + image·L."""
        x = np.asarray(x, dtype=float)
        n = np.floor(x / self.lengths)
        # x − n·L can round to exactly L for tiny negative x: count that as the next image
        n = n + (x - n * self.lengths >= self.lengths)
        return n.astype(np.int64)

    def shift(self, n: np.ndarray) -> np.ndarray:
        """Translation vector(s) (..., D) of integer image offset(s) n."""
        return np.asarray(n, dtype=float) * self.lengths

    def minimum_image(self, d: np.ndarray) -> np.ndarray:
        """Minimum-image version of reference displacement vectors d (..., D)."""
        d = np.asarray(d, dtype=float)
        return d - np.round(d / self.lengths) * self.lengths

    def to_dict(self) -> dict:
        return {"Lx": self.Lx, "Ly": self.Ly} if self.Lz is None else {"Lx": self.Lx, "Ly": self.Ly, "Lz": self.Lz}

    @classmethod
    def from_dict(cls, d: dict) -> "Box":
        if not isinstance(d, dict) or "Lx" not in d or "Ly" not in d or set(d) - {"Lx", "Ly", "Lz"}:
            raise InputError(f"box must be a table with numeric 'Lx', 'Ly' and optionally 'Lz' (μm), got {d!r}")
        return cls(d["Lx"], d["Ly"], d.get("Lz"))


def simple_shear(gamma: float, dim: int = 2) -> np.ndarray:
    """Deformation gradient of simple shear along x with gradient along y, F = I + γ e_x e_yᵀ
    (Lees–Edwards): [[1, γ], [0, 1]] in 2D, the (dim, dim) identity plus γ at [0, 1] in 3D."""
    if dim not in (2, 3):
        raise InputError(f"simple shear is defined here in 2 or 3 dimensions, got dim = {dim!r}")
    F = np.eye(dim)
    F[0, 1] = float(gamma)
    return F


def shear_angle(phi: float, director: float = 0.0) -> float:
    """Lab angle (radians from x) of the shear direction t̂ for shear angle φ from t̂ to a
    director at lab angle ``director`` (module notes): director − φ."""
    return float(director) - float(phi)


def shear_axes(phi: float, director: float = 0.0, dim: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """(t̂, m̂), each (dim,): the shear (displacement) direction and the gradient direction
    m̂ = R(+π/2) t̂ of shear at angle φ to the director (module notes). In 3D the shear is
    along x with gradient along y (φ and the planar director angle must be 0)."""
    if dim == 3:
        if float(phi) != 0.0 or float(director) != 0.0:
            raise InputError("a 3D network is sheared along x with gradient along y: the planar shear "
                             "angle phi and director angle do not apply (give 0)")
        return np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    if dim != 2:
        raise InputError(f"shear axes are defined in 2 or 3 dimensions, got dim = {dim!r}")
    a = shear_angle(phi, director)
    c, s = np.cos(a), np.sin(a)
    return np.array([c, s]), np.array([-s, c])


def rotated_shear(gamma: float, phi: float, director: float = 0.0, dim: int = 2) -> np.ndarray:
    """Deformation gradient (dim, dim) of simple shear γ at shear angle φ (module notes: φ from
    the shear direction to the director, director at lab angle ``director``):
    F = I + γ t̂ m̂ᵀ = R(a) simple_shear(γ) R(a)ᵀ with a = director − φ. For γ > 0, φ = +π/4
    stretches the director and φ = −π/4 compresses it. In 3D: simple shear along x, gradient y."""
    t, m = shear_axes(phi, director, dim)
    return np.eye(dim) + float(gamma) * np.outer(t, m)
