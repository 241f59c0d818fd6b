"""Diluted lattices of straight filaments, in any dimension: the shared builder of
:func:`semiflex.generate.lattice3d.diluted_fcc` and of the 2D triangular lattice here.

A Bravais lattice with integer site coordinates (``sites``, periodic modulo ``periods`` per
axis, physical position ``site · unit`` μm) and bonds along a set of integer ``directions``:
its bonds lie on straight lines, every line closes on itself through the periodic box. Each
bond is present with probability ``p``; the maximal runs of consecutive present bonds on a line
are the filaments (stretching μ per bond, bending κ between consecutive bonds of one filament,
as for the rods of the 2D model), and at every site the filaments that pass through it are
pinned together (freely rotating crosslinks: one shared node). A line whose bonds are all present
is one filament that meets itself at its first node. ``phantom=True``: at each site the
filaments through it are paired at random and only the two of a pair share a node, so every
crosslink joins two filaments.

Pruning, spanning (a cluster that wraps the box in every direction) and discretisation (a node
at every lattice site of a filament, one element per bond) are the 2D pipeline's
(:mod:`semiflex.generate.prune`, :func:`semiflex.generate.discretize.discretize`).

The triangular lattice (:func:`diluted_triangular`) is the standard 2D model of rigidity
percolation and of the critical strain of sub-isostatic networks: coordination z = 6p (sites
where filaments cross count all their bonds), central-force isostatic at z = 4 (p = 2/3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from semiflex.box import Box
from semiflex.errors import InputError, NotRigidError
from semiflex.filaments import FilamentSet
from semiflex.generate.crossings import Crossings
from semiflex.generate.discretize import discretize
from semiflex.generate.prune import prune_degree, spanning_cluster
from semiflex.network import Network

__all__ = ["diluted_lattice", "diluted_triangular", "line_period", "TRIANGULAR_DIRECTIONS", "LatticeSpec",
           "LATTICE_KINDS"]

#: the three bond directions of the triangular lattice in units (a/2, a√3/2)
TRIANGULAR_DIRECTIONS = np.array([[2, 0], [1, 1], [-1, 1]], np.int64)


def line_period(d, periods) -> int:
    """Bonds on a closed lattice line along the integer direction ``d`` on the torus of
    ``periods``: the order of d in ⊕ Z/period, lcm over axes of period / gcd(d_k, period)."""
    m = 1
    for dk, pk in zip(np.asarray(d).tolist(), np.asarray(periods).tolist()):
        m = math.lcm(m, pk // math.gcd(abs(int(dk)), pk))
    return m


def check_lattice_args(a: float, p: float) -> None:
    if not (np.isfinite(a) and a > 0):
        raise InputError(f"the lattice constant a must be a positive length in μm, got {a!r}")
    if not (0 < p <= 1):
        raise InputError(f"the bond occupation probability p must lie in (0, 1], got {p!r}")


def diluted_lattice(box: Box, sites: np.ndarray, periods, unit, directions, bond_length: float, p: float,
                    species, rng: np.random.Generator, *, phantom: bool = False, name: str = "lattice",
                    meta: dict | None = None) -> tuple[Network, dict]:
    """The diluted filament network of a lattice (module docstring). ``sites`` (n, D) int site
    coordinates in [0, periods); ``unit`` (D,) μm per unit of each coordinate; ``directions``
    (k, D) int bond vectors (each of length ``bond_length`` μm); ``box`` the periodic box of
    sides periods · unit. Returns (network, report): bonds, filaments and what pruning removed.
    NotRigidError if nothing is present or no cluster wraps the box in every direction."""
    periods = np.asarray(periods, np.int64)
    unit = np.asarray(unit, float)
    meta = dict(meta or {})
    index = np.full(tuple(periods.tolist()), -1, np.int64)
    index[tuple(sites.T)] = np.arange(sites.shape[0])

    D = box.dim
    starts, ends, fil_sites = [], [], []  # per filament: first site, end site, sites along it
    n_bonds = n_present = 0
    for d in directions:
        # lines along d: walk each once; a line has m bonds (it closes through the box)
        m = line_period(d, periods)
        seen = np.zeros(sites.shape[0], bool)
        for s0 in range(sites.shape[0]):
            if seen[s0]:
                continue
            line = (sites[s0][None, :] + np.arange(m)[:, None] * d[None, :]) % periods
            ids = index[tuple(line.T)]
            seen[ids] = True
            bond = rng.random(m) < p  # bond k joins site k and k + 1 of the line
            n_bonds += m
            n_present += int(bond.sum())
            if bond.all():
                runs = [(0, m)]
            elif not bond.any():
                runs = []
            else:
                k0 = int(np.flatnonzero(~bond)[0]) + 1  # start just after a missing bond
                b = np.roll(bond, -k0)
                runs, k = [], 0
                while k < m:
                    if b[k]:
                        j = k
                        while j < m and b[j]:
                            j += 1
                        runs.append(((k + k0) % m, j - k))
                        k = j
                    else:
                        k += 1
            for first, length in runs:
                p0 = sites[ids[first]]
                starts.append(p0)
                ends.append(p0 + length * d)
                fil_sites.append(ids[(first + np.arange(length + 1)) % m])
    if not starts:
        raise NotRigidError("no bond is present: the network is empty (G = 0)")
    starts = np.array(starts) * unit
    ends = np.array(ends) * unit
    nf = starts.shape[0]
    verts = np.empty((2 * nf, D))
    verts[0::2], verts[1::2] = starts, ends
    fs = FilamentSet(box, np.arange(0, 2 * nf + 1, 2), verts, np.zeros(nf, np.int64))
    # the filaments through each node: (filament, arc, unwrapped point)
    bond_len = float(bond_length)
    counts = np.array([s.size for s in fil_sites])
    f_of = np.repeat(np.arange(nf), counts)
    k_of = np.concatenate([np.arange(c) for c in counts])
    site_of = np.concatenate(fil_sites)
    arc = k_of * bond_len
    lengths = fs.lengths
    arc = np.minimum(arc, lengths[f_of])  # the last node at exactly the filament's length
    o = np.lexsort((arc, f_of, site_of))
    site_of, f_of, arc = site_of[o], f_of[o], arc[o]
    grp = np.flatnonzero(np.r_[True, site_of[1:] != site_of[:-1]])
    size = np.diff(np.r_[grp, site_of.size])
    fa, fb, sa, sb = [], [], [], []
    for g0, sz in zip(grp.tolist(), size.tolist()):
        if sz < 2:
            continue
        members = np.arange(g0, g0 + sz)
        if phantom:
            # a line with every bond present is one filament that meets itself at its first
            # site (arc 0 and arc L): its two ends are joined, and the line takes part in the
            # pairing once, as at any other site it passes; pairing the ends separately cut
            # the line open (G of the full FCC lattice came out 19/144 of the affine value)
            fm = f_of[members]
            first = np.r_[True, fm[1:] != fm[:-1]]  # members are sorted by filament within a site
            closed = members[~first]  # the second entry (arc L) of a line closing here
            units = rng.permutation(members[first])  # = members where no line closes here: the same draw
            pairs = units[: 2 * (units.size // 2)].reshape(-1, 2)
            if closed.size:
                pairs = np.concatenate([pairs, np.stack([closed - 1, closed], axis=1)])
        else:  # every pair: all filaments through the node share its node, whichever are pruned
            i, j = np.triu_indices(sz, 1)
            pairs = np.stack([members[i], members[j]], axis=1)
        fa.append(f_of[pairs[:, 0]])
        fb.append(f_of[pairs[:, 1]])
        sa.append(arc[pairs[:, 0]])
        sb.append(arc[pairs[:, 1]])
    if not fa:
        raise NotRigidError("no two filaments share a node: the network is floppy (G = 0)")
    fa, fb, sa, sb = (np.concatenate(v) for v in (fa, fb, sa, sb))
    # image shift: x_a(s_a) = x_b(s_b) + shift·L (both points are one lattice site)
    shift = np.rint((fs.point_at(fa, sa) - fs.point_at(fb, sb)) / box.lengths).astype(np.int64)
    c = Crossings(fa, fb, sa, sb, shift)
    c, alive, n_few = prune_degree(c, nf)
    span, nclus = spanning_cluster(c, alive)
    if not span.any():
        raise NotRigidError(f"no cluster of the diluted {name} network (p = {p:g}) wraps the box in all "
                            f"{D} directions: below rigidity percolation, G = 0")
    c = c.subset(span[c.fa] & span[c.fb])
    meta = {**meta, "p": float(p), "phantom": bool(phantom),
            "discretization": {"max_segment": bond_len * (1 + 1e-9), "interior_nodes": 0}}
    # a node at every lattice site of a filament (crosslinked or not): spans of k bonds get
    # k − 1 interior nodes, so that every bond is one element and bends at every site
    net = discretize(fs, tuple(species), c, span, mode="pin", max_segment=bond_len * (1 + 1e-9),
                     interior_nodes=0, meta=meta)
    report = {"bonds": n_bonds, "bonds_present": n_present, "filaments": nf,
              "filaments_lt2_crosslinks": n_few, "filaments_nonspanning": int(alive.sum() - span.sum()),
              "clusters_nonspanning": nclus, "crosslinks": int(c.n)}
    return net, report


def diluted_triangular(n: int, a: float, p: float, species, *, rows: int | None = None, seed: int | None = None,
                       rng: np.random.Generator | None = None, phantom: bool = False) -> tuple[Network, dict]:
    """The diluted triangular filament network: ``n`` sites per row of spacing ``a`` μm, ``rows``
    rows (even; default the even number nearest 2n/√3, a near-square box) of spacing a√3/2, bond
    occupation probability ``p`` ∈ (0, 1], filaments of ``species`` (one
    :class:`~semiflex.species.Species`). Box n·a × rows·a√3/2. Lines along 0° close after n bonds,
    along ±60° after lcm(2n, rows) / … bonds (:func:`line_period`). Returns (network, report)."""
    n = int(n)
    if n < 3:
        raise InputError(f"need at least 3 sites per row, got {n}")
    check_lattice_args(a, p)
    rows = 2 * max(1, round(n / math.sqrt(3.0))) if rows is None else int(rows)
    if rows < 2 or rows % 2:
        raise InputError(f"the number of rows must be even and ≥ 2 (the lattice is periodic), got {rows}")
    if 3 * n * rows > 50_000_000:
        raise InputError(f"{n} × {rows} sites: {3 * n * rows:.3g} bonds is too many")
    rng = np.random.default_rng(seed) if rng is None else rng
    X, Y = np.meshgrid(np.arange(2 * n), np.arange(rows), indexing="ij")
    keep = (X + Y) % 2 == 0
    sites = np.stack([X[keep], Y[keep]], axis=1).astype(np.int64)  # units (a/2, a√3/2)
    unit = np.array([0.5 * a, 0.5 * math.sqrt(3.0) * a])
    box = Box(n * float(a), rows * unit[1])
    return diluted_lattice(box, sites, np.array([2 * n, rows]), unit, TRIANGULAR_DIRECTIONS, float(a), p, species,
                           rng, phantom=phantom, name="triangular",
                           meta={"source": "triangular", "n_sites_row": n, "rows": rows, "a": float(a)})


LATTICE_KINDS = ("triangular", "fcc", "sc")


@dataclass(frozen=True)
class LatticeSpec:
    """A diluted lattice network as a configuration describes it (``[lattice]`` in a TOML file).

    kind : "triangular" (2D, :func:`diluted_triangular`; box n·a × rows·a√3/2), "fcc" (3D,
        :func:`semiflex.generate.lattice3d.diluted_fcc`; a cube of n cells of side a) or "sc"
        (3D simple cubic, :func:`semiflex.generate.lattice3d.diluted_sc`; floppy in shear with pins).
    n : sites per row (triangular, ≥ 3) or cells per side (fcc, sc: ≥ 2).
    a : lattice constant, μm (the bond length of the triangular and SC lattices; a/√2 in FCC).
    p : bond occupation probability in (0, 1].
    species : the filaments' :class:`~semiflex.species.Species` (μ, κ; its length is not used).
    phantom : pair the filaments at each site (binary crosslinks) instead of pinning all.
    rows : triangular only, an even number of rows (default near-square).
    seed : the dilution's random seed.
    """

    kind: str
    n: int
    a: float
    p: float
    species: object
    phantom: bool = False
    rows: int | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        if self.kind not in LATTICE_KINDS:
            raise InputError(f"lattice kind must be one of {LATTICE_KINDS}, got {self.kind!r}")
        for name, v in (("n", self.n), ("rows", self.rows)):
            if v is not None and (isinstance(v, bool) or not isinstance(v, (int, np.integer))):
                raise InputError(f"lattice {name} must be an integer, got {v!r}")
        if self.n is None:
            raise InputError("lattice n (sites per row, or cells per side) is required")
        for name, v in (("a", self.a), ("p", self.p)):
            if isinstance(v, bool) or not isinstance(v, (int, float, np.number)):
                raise InputError(f"lattice {name} must be a number, got {v!r}")
        if not isinstance(self.phantom, (bool, np.bool_)):
            raise InputError(f"lattice phantom must be true or false, got {self.phantom!r}")
        if self.rows is not None and self.kind != "triangular":
            raise InputError("lattice rows is for the triangular lattice")
        check_lattice_args(self.a, self.p)
        from semiflex import limits

        limits.check("box_side", float(self.a) * int(self.n), "lattice box side n·a")

    @property
    def dim(self) -> int:
        return 2 if self.kind == "triangular" else 3

    def build(self, progress=None) -> tuple[Network, dict]:
        """(network, report): the builder's counts, plus ``l_c`` = ``l_c_network``, the crosslink
        spacing measured on the network (:meth:`~semiflex.network.Network.crosslink_spacing`:
        the bond where every site of a filament is a crosslink, as in the undiluted pinned
        lattice; longer where a filament passes a site alone, as in diluted triangular lattices,
        or unpaired, as in phantom ones), ``bond`` (μm) and ``lattice`` (the parameters)."""
        from semiflex.progress import report as report_progress

        report_progress(progress, "build", 0, 1, step="diluting the lattice")
        if self.kind == "fcc":
            from semiflex.generate.lattice3d import diluted_fcc

            net, rep = diluted_fcc(int(self.n), float(self.a), float(self.p), [self.species], seed=self.seed,
                                   phantom=bool(self.phantom))
            bond = float(self.a) / math.sqrt(2.0)
        elif self.kind == "sc":
            from semiflex.generate.lattice3d import diluted_sc

            net, rep = diluted_sc(int(self.n), float(self.a), float(self.p), [self.species], seed=self.seed,
                                  phantom=bool(self.phantom))
            bond = float(self.a)
        else:
            net, rep = diluted_triangular(int(self.n), float(self.a), float(self.p), [self.species],
                                          rows=self.rows, seed=self.seed, phantom=bool(self.phantom))
            bond = float(self.a)
        report_progress(progress, "build", 1, 1, step="done", n_dof=int(net.n_dof))
        l_c = net.crosslink_spacing()
        return net, {**rep, "l_c": l_c, "l_c_network": l_c, "bond": bond,
                     "lattice": {"kind": self.kind, "n": int(self.n), "a": float(self.a), "p": float(self.p),
                                 "phantom": bool(self.phantom), "seed": int(self.seed)}}
