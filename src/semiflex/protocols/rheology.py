"""Rheology protocol: a network config with a ``[rheology]`` table → G′(ω), G″(ω), G(t).

Example (``examples/rheology.toml``)::

    [rheology]
    omega = { lo = 0.1, hi = 1.0e4, n = 9 }   # rad/s (or a list)
    amplitude = 1.0e-3          # strain γ0 (strain control) or stress σ0 in pN/μm
    control = "strain"          # or "stress"
    steps_per_cycle = 64
    measure_cycles = 2
    max_cycles = 40
    frequency_domain = true     # also the exact linear spectrum (permanent crosslinks)
    relaxation = true           # step-strain relaxation modulus G(t)
    [rheology.drag]
    eta = 1.0e-3                # solvent viscosity, pN·s/μm² (= Pa·s)
    diameter = 0.007            # filament diameter, μm (slender-body drag, semiflex.dynamics.drag)
    # or zeta_perp = …, zeta_par = …  (pN·s/μm², per unit length)
    [rheology.kinetics]         # optional: labile crosslinks (spring networks only)
    k_off = 1.0                 # unloaded unbinding rate, 1/s (Bell: k_off(f) = k_off e^{fδ/k_BT})
    k_on = 4.0                  # rebinding rate of an open site, 1/s
    delta = 0.01                # μm
    kBT = 4.1e-3                # pN·μm
    seed = 1

Units: μm, pN, s; moduli pN/μm in 2D, pN/μm² in 3D (``dim`` in the summary).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Annotated, Literal, Optional, Union

import numpy as np

from semiflex.driver import Driver, Each
from semiflex.errors import ConfigError, InputError
from semiflex.schema import Finite, Meta, Positive, Table, describe, dump, fields, parse, real
from semiflex.progress import ProgressCallback, report

__all__ = ["RheologyConfig", "rheology_config_from_dict", "load_rheology_config", "run_rheology"]

TABLE = "rheology"
# labile crosslinks: steps per cycle are raised so that no site's per-step probability of
# breaking or binding (at the unloaded rates) exceeds this (first-order operator splitting)
MAX_STEP_PROBABILITY = 0.1
_MAX_OMEGAS = 200
_MAX_STEPS = 100_000  # steps per cycle, cycles
_MAX_RATE = 1e12

@dataclass(frozen=True)
class RheologyConfig:
    omegas: tuple
    amplitude: float = 1e-3
    control: str = "strain"
    steps_per_cycle: int = 64
    measure_cycles: int = 2
    max_cycles: int = 40
    transient_tol: float = 1e-3
    frequency_domain: bool = True
    relaxation: bool = True
    rtol: float = 1e-7
    drag: dict = field(default_factory=dict)
    kinetics: dict | None = None



# ----------------------------------------------------------------------------- the [rheology] schema
Rate = real(gt=0, le=_MAX_RATE)
Count = Annotated[int, Meta(ge=1, le=_MAX_STEPS)]


class OmegaRange(Table):
    """``omega = {lo, hi, n}``: n angular frequencies log-spaced from lo to hi."""

    lo: describe(Positive, 'lowest angular frequency, rad/s')
    hi: describe(Positive, 'highest angular frequency, rad/s (≥ lo)')
    n: describe(Annotated[int, Meta(ge=1, le=_MAX_OMEGAS)], 'number of frequencies')

    def __post_init__(self):
        if self.hi < self.lo:
            raise ValueError(f"needs lo ≤ hi, got lo = {self.lo:g}, hi = {self.hi:g}")


class DragTable(Table):
    """``[rheology.drag]``: slender-body drag from the solvent (eta, diameter, optional length)
    or the friction coefficients per length directly (zeta_perp, optional zeta_par)."""

    eta: describe(Optional[Positive], 'solvent viscosity, pN·s/μm² (= Pa·s); default 1e-3 (water)') = None
    diameter: describe(Optional[Positive], 'filament diameter, μm; default 0.007 (F-actin)') = None
    length: describe(Optional[Positive], 'rod length of the slender-body formula, μm; default the mean filament length') = None
    zeta_perp: describe(Optional[Positive], 'perpendicular friction per length, pN·s/μm²') = None
    zeta_par: describe(Optional[Positive], 'parallel friction per length, pN·s/μm²; default zeta_perp/2') = None

    def __post_init__(self):
        given = {k for k in fields(DragTable) if getattr(self, k) is not None}
        if given & {"zeta_perp", "zeta_par"} and given & {"eta", "diameter", "length"}:
            raise ValueError("give either eta/diameter(/length) or zeta_perp/zeta_par")
        if "zeta_par" in given and "zeta_perp" not in given:  # was ignored: water's drag was used
            raise ValueError("zeta_par needs zeta_perp (zeta_perp alone gives zeta_par = zeta_perp/2)")


class RheologyKineticsTable(Table):
    """``[rheology.kinetics]``: labile crosslinks (Bell's law) during the oscillation."""

    k_off: describe(Optional[Rate], 'unloaded unbinding rate, 1/s') = None
    k_on: describe(Optional[Rate], 'rebinding rate of an open site, 1/s') = None
    delta: describe(Optional[Rate], 'Bell distance, μm') = None
    kBT: describe(Optional[Rate], 'thermal energy, pN·μm') = None
    seed: describe(Optional[Annotated[int, Meta(ge=0, le=2 ** 63 - 1)]], 'random seed') = None


class RheologyTable(Table):
    """``[rheology]``: oscillatory shear with viscous drag (see the module docstring)."""

    omega: describe(Union[OmegaRange, Annotated[list[Positive], Meta(min_length=1, max_length=_MAX_OMEGAS)]], 'angular frequencies, rad/s: a list, or {lo, hi, n} log-spaced') = OmegaRange(lo=1.0, hi=1e3, n=4)
    amplitude: describe(Finite, 'strain amplitude (control = strain) or stress amplitude, pN/μm (control = stress); nonzero') = 1e-3
    control: describe(Literal['strain', 'stress'], 'what the drive prescribes') = 'strain'
    steps_per_cycle: describe(Count, 'time steps per cycle') = 64
    measure_cycles: describe(Count, 'cycles averaged after the transient') = 2
    max_cycles: describe(Count, 'give up if no steady state by then') = 40
    transient_tol: describe(real(gt=0, le=0.1), 'relative change of G* between cycles that ends the transient, in (0, 0.1] (a tolerance of 1 would accept the first cycle of any transient)') = 1e-3
    frequency_domain: describe(bool, 'also the exact frequency-domain G*(ω) (permanent crosslinks)') = True
    relaxation: describe(bool, 'also the relaxation modulus G(t)') = True
    rtol: describe(real(gt=0, le=1e-3), 'relative force residual of every implicit step, in (0, 1e-3] (at 1 the nodes never moved and the affine modulus was reported; at 0.1 G″ was 18 % off)') = 1e-7
    drag: DragTable = DragTable()
    kinetics: Optional[RheologyKineticsTable] = None

    def __post_init__(self):
        if self.amplitude == 0:
            raise ValueError("amplitude: must be nonzero")


def rheology_config_from_dict(d: dict) -> RheologyConfig:
    """Validate a ``[rheology]`` table (:class:`RheologyTable`, strict; ConfigError)."""
    t = parse(RheologyTable, d, TABLE)
    om = t.omega
    omegas = (tuple(float(w) for w in np.geomspace(om.lo, om.hi, om.n)) if isinstance(om, OmegaRange)
              else tuple(float(w) for w in om))
    return RheologyConfig(
        omegas=omegas, amplitude=float(t.amplitude), control=t.control, steps_per_cycle=t.steps_per_cycle,
        measure_cycles=t.measure_cycles, max_cycles=t.max_cycles, transient_tol=t.transient_tol,
        frequency_domain=t.frequency_domain, relaxation=t.relaxation, rtol=t.rtol,
        drag=dump(t.drag, exclude_none=True),
        kinetics=None if t.kinetics is None else dump(t.kinetics, exclude_none=True))


def load_rheology_config(path):
    """(spec, RheologyConfig) from a TOML file with network tables and [rheology]: the spec is a
    NetworkSpec (planar or 3D) or a LatticeSpec (:func:`semiflex.generate.build_from_spec`).
    Permanent crosslinks work in any of them; labile ones ([rheology.kinetics]) need a random
    spring network, planar or of 3D rods (central springs with rest lengths)."""
    from pathlib import Path

    from semiflex.config import read_toml, spec_from_dict

    p = Path(path)
    doc = read_toml(p, "config")
    try:
        spec = spec_from_dict({k: v for k, v in doc.items() if k != TABLE})
        cfg = rheology_config_from_dict(doc.get(TABLE, {}))
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from None
    if cfg.kinetics is not None:
        from semiflex.generate import NetworkSpec

        if not isinstance(spec, NetworkSpec):
            raise ConfigError(f"{p}: labile crosslinks ([rheology.kinetics]) need a random network (planar, or "
                              "3D rods), not a [lattice]; permanent crosslinks work on a [lattice] too")
        if spec.crosslinks.mode != "spring":
            raise ConfigError(f"{p}: labile crosslinks ([rheology.kinetics]) need [crosslinks] mode = \"spring\"")
    return spec, cfg


def _drag(net, d: dict):
    from semiflex.dynamics.drag import Drag

    if "zeta_perp" in d:
        zp = float(d["zeta_perp"])
        return Drag(zeta_perp=zp, zeta_par=float(d.get("zeta_par", zp / 2)))
    L = float(d.get("length", np.mean([s.lengths.mean() for s in net.species])))
    return Drag.slender_body(eta=float(d.get("eta", 1e-3)), diameter=float(d.get("diameter", 0.007)), length=L)


def make_field(net, cfg: RheologyConfig, model=None):
    """(field, model) for the config: PermanentField, or LabileField with [rheology.kinetics]."""
    from semiflex.dynamics.fields import LabileField, PermanentField
    from semiflex.energy.model import EnergyModel

    model = EnergyModel(net) if model is None else model
    if cfg.kinetics is None:
        return PermanentField(model), model
    from semiflex.kinetics.bell import KBT, Kinetics

    k = cfg.kinetics
    kin = Kinetics(p_off=float(k.get("k_off", 1.0)), p_on=float(k.get("k_on", 4.0)),
                   delta=float(k.get("delta", 0.01)), kBT=float(k.get("kBT", KBT)))
    return LabileField.unloaded(model, kin, np.random.default_rng(int(k.get("seed", 1)))), model


def static_moduli(model, progress: ProgressCallback | None = None) -> dict:
    """``G_static``, ``G_born`` and ``G_born_stretch`` (pN/μm; pN/μm² in 3D) of the linear
    response, with a ``static_note`` where there is no static modulus: a floppy spanning
    cluster gives G_static = 0 by the test every shear measurement uses
    (:func:`semiflex.protocols.measure.floppy_message`; its raw E_γγ − E_γu E_uu⁻¹ E_uγ,
    −6.7e-16 on a floppy 3D rod network, was reported before).

    G_born is G′(ω → ∞) and G(t = 0⁺) of the discretised network. On a kinked reference (the
    pins of 3D rods, the vertices of a user polyline) it includes the affine bending of the
    kinks, which grows without bound as the mesh is refined (docs/results_3d.md); a
    ``born_note`` then says so, and G_born_stretch (stretching and crosslinks) is the
    mesh-converged affine modulus."""
    from semiflex.errors import NotRigidError
    from semiflex.protocols.measure import require_rigid
    from semiflex.solve.response import born_has_bending, linear_response

    try:
        lr = linear_response(model, progress=progress)
    except NotRigidError as exc:
        return {"G_static": 0.0, "G_born": None, "G_born_stretch": None, "static_note": str(exc)}
    out = {"G_static": lr.G, "G_born": lr.G_born, "G_born_stretch": lr.G_born_stretch}
    if born_has_bending(lr.G_born, lr.G_born_stretch):
        out["born_note"] = ("the reference is kinked: G_born (G′ as ω → ∞, and G(t) at t = 0⁺) includes the "
                            "affine bending of the kinks, which grows as the mesh is refined; G_born_stretch "
                            "(stretching and crosslinks) is the mesh-converged affine modulus")
    try:
        require_rigid(model, lr, "the static modulus")
    except NotRigidError as exc:
        out.update(G_static=0.0, static_note=str(exc))
    return out


def run_rheology(net, cfg: RheologyConfig, *, progress: ProgressCallback | None = None) -> dict:
    """Frequency sweep (time domain; plus the exact spectrum for permanent crosslinks), the
    relaxation modulus, and the static references. Returns a JSON-ready summary dict with
    arrays as lists; the Oscillation objects under "_points" (not JSON).

    ``progress`` (:mod:`semiflex.progress`): the static ``"response"``, then stage
    ``"rheology"`` (done = frequencies finished of ``len(cfg.omegas)``, info ``omega_rad_s``
    and the last G′, G″ in pN/μm) with the ``"cycles"`` of each frequency."""
    from semiflex.dynamics.drag import drag_matrix
    from semiflex.dynamics.rheology import frequency_response, oscillate, step_strain
    from semiflex.errors import NotRigidError

    t0 = time.perf_counter()
    field_, model = make_field(net, cfg)
    D = drag_matrix(model, _drag(net, cfg.drag))
    out: dict = {"dim": net.box.dim, "n_dof": model.n_free, "n_filaments": net.n_filaments,
                 "n_crosslinks": net.n_crosslinks,
                 "control": cfg.control, "amplitude": cfg.amplitude, "labile": cfg.kinetics is not None,
                 "drag": _drag(net, cfg.drag).to_dict()}
    out.update(static_moduli(model, progress))
    if cfg.kinetics is not None:
        out["static_note"] = "G_static and G_born are those of the network with every site bonded"
    p_max = 0.0

    def point(iw):
        nonlocal p_max
        i, w = iw
        f_i = field_ if i == 0 or cfg.kinetics is None else make_field(net, cfg, model)[0]
        n = cfg.steps_per_cycle
        if cfg.kinetics is not None:  # keep every per-step transition probability ≤ MAX_STEP_PROBABILITY
            k_max = f_i.kinetics.p_on + f_i.kinetics.p_off
            n = max(n, int(np.ceil(2 * np.pi / w * k_max / MAX_STEP_PROBABILITY)))
        o = oscillate(f_i, D, w, cfg.amplitude, control=cfg.control, steps_per_cycle=n,
                      measure_cycles=cfg.measure_cycles, max_cycles=cfg.max_cycles,
                      transient_tol=cfg.transient_tol, rtol=cfg.rtol, progress=progress)
        if cfg.kinetics is not None:
            p_max = max(p_max, f_i.max_probability)
        return o

    def show(s: Each) -> None:
        o = s.last
        if o is None:
            report(progress, "rheology", 0, len(cfg.omegas), omega_rad_s=float(cfg.omegas[0]))
        else:
            report(progress, "rheology", s.nsteps, len(cfg.omegas), omega_rad_s=float(o.omega),
                   G_storage=float(o.G_storage), G_loss=float(o.G_loss))

    sweep = Each(enumerate(cfg.omegas), point)
    Driver(sweep).attach(show).run()
    pts = sweep.results
    out["omega"] = [p.omega for p in pts]
    out["G_storage"] = [p.G_storage for p in pts]
    out["G_loss"] = [p.G_loss for p in pts]
    out["points"] = [p.to_dict() for p in pts]
    out["_points"] = pts
    if cfg.frequency_domain and cfg.kinetics is None:
        Gs = frequency_response(model, D, np.asarray(cfg.omegas))
        out["frequency_domain"] = {"G_storage": Gs.real.tolist(), "G_loss": Gs.imag.tolist()}
        td = np.array(out["G_storage"]) + 1j * np.array(out["G_loss"])
        out["max_rel_diff_time_vs_frequency"] = float(np.max(np.abs(td - Gs) / np.abs(Gs)))
    if cfg.relaxation:
        lam = None
        if cfg.kinetics is None:
            from semiflex.dynamics.rheology import relaxation_modes

            try:
                lam, _ = relaxation_modes(model, D, k=1)
            except (NotRigidError, RuntimeError):
                lam = None
        t_end = 10.0 / lam[0] if lam is not None and lam[0] > 0 else 100.0 * 2 * np.pi / min(cfg.omegas)
        rel_field = field_ if cfg.kinetics is None else make_field(net, cfg, model)[0]
        h_max = None
        if cfg.kinetics is not None:
            k_max = rel_field.kinetics.p_on + rel_field.kinetics.p_off
            h_max = MAX_STEP_PROBABILITY / k_max
            t_end = min(t_end, 20.0 / rel_field.kinetics.p_off)
        # the first step resolves the highest frequency asked and the slowest relaxation time:
        # tied to ω alone (0.01·2π/ω_max) it was 0.6 τ₁ at ω = 1 rad/s, G(t) came out 3 % high at its
        # first time and 0.7 % below G(∞) at its second (backward Euler, then BDF2 on a coarse grid)
        t_first = min(0.01 * 2 * np.pi / max(cfg.omegas), 0.1 * t_end)
        if lam is not None and lam[0] > 0:
            t_first = min(t_first, 1e-3 / lam[0])
        sr = step_strain(rel_field, D, cfg.amplitude if cfg.control == "strain" else 1e-3,
                         t_first=t_first, t_end=t_end, h_max=h_max)
        # the first steps carry the start-up error of backward Euler (the fast modes' 1/(λh) tail:
        # 2 % at t = h, 0.08 % at 4h on the 3 μm default network); from 8h on it is below 2e-4
        keep = (sr.t == 0) | (sr.t >= 8 * t_first * (1 - 1e-12))
        out["relaxation"] = {"t": sr.t[keep].tolist(), "G": sr.modulus[keep].tolist(), "wall_s": sr.wall_s}
        if lam is not None:
            out["slowest_relaxation_time"] = float(1.0 / lam[0])
    if cfg.kinetics is not None:
        out["kinetics"] = dict(cfg.kinetics)
        out["max_step_probability"] = p_max
        out["bonded_fraction_mean"] = float(np.mean([p.bonded_fraction for p in pts]))
    out["wall_s"] = time.perf_counter() - t0
    return out


def _omegas(v) -> tuple:
    """The angular frequencies of an ``omega`` entry (list or {lo, hi, n}), validated by the
    :class:`RheologyTable` schema (ConfigError)."""
    return rheology_config_from_dict({"omega": v}).omegas


def validate_omegas(omegas) -> tuple:
    """CLI helper: a list of floats or one 'lo:hi:n' string."""
    if len(omegas) == 1 and ":" in str(omegas[0]):
        try:
            lo, hi, n = str(omegas[0]).split(":")
            return _omegas({"lo": float(lo), "hi": float(hi), "n": int(n)})
        except ValueError:
            raise InputError(f"--omega lo:hi:n needs numbers, got {omegas[0]!r}") from None
    try:
        return _omegas([float(w) for w in omegas])
    except ValueError:
        raise InputError(f"--omega needs positive numbers (rad/s), got {omegas!r}") from None
