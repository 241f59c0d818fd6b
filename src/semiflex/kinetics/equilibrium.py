"""Re-equilibration after crosslink events with a reused factorisation.

After one crosslink breaks or rebinds the Hessian changes by the rank-D term
± k Σ_a (w⊗e_a)(w⊗e_a)ᵀ (a = x, y and, in 3D, z; w: the 4 interpolation weights of the
zero-rest-length spring, 6.2–6.7), plus — under stress control — its coupling to the boundary DOF d. Instead of
assembling and factorising the Hessian again, :class:`Equilibrator` keeps one factor and

* ``method="update"`` (default with CHOLMOD): applies the rank-D change to the factor with
  CHOLMOD's update/downdate (``Factor.update_inplace(C, subtract=…)``, C the sparse (n × D)
  columns √k·J), so the factor always represents the current linear stiffness;
* ``method="lowrank"`` (default without scikit-sparse): leaves the factor K₀ as it was at the
  last refactorisation and solves exactly with the current stiffness K = K₀ + U S Uᵀ (U: the
  columns √k·J of every spring toggled since, S = ±1) by the Sherman–Morrison–Woodbury formula
  K⁻¹b = K₀⁻¹b − Z (S + UᵀZ)⁻¹ UᵀK₀⁻¹b with Z = K₀⁻¹U, two solves per event to extend Z; when U
  has more than ``max_rank`` columns the stiffness is refactorised instead. Any backend (the
  cholespy wheel has no factor updates);
* ``method="pcg"``: leaves the factor as it was at the last refactorisation and solves the
  Newton system of the current (updated) stiffness by conjugate gradients preconditioned
  with it (the toggled springs are applied as a low-rank correction);
* ``method="refactor"``: assembles and factorises afresh after every event (baseline).

Measured events/s of each (benchmarks/bench_cholesky.py ``--kinetics``) are in README.md.

The Newton iteration then uses the exact gradient (fast evaluator) with this stiffness
("modified Newton": the geometric part of the Hessian is frozen at the last
refactorisation, which is exact to O(strain change)). It stops when the largest residual
force, max|∂Π/∂x_ext| in pN, is below ``tol · f_unit`` (f_unit = k_BT/δ by default, the
force scale of Bell's law, so the rates are exact to a relative ``tol``). When the
residual does not at least halve, the Hessian is reassembled at the current state and
refactorised; if that also stalls, the robust damped Newton of
:func:`~semiflex.solve.minimize.minimize_newton` (line search, adaptive shifts) finishes.

Stress control adds the boundary displacement d as the last DOF: Π = E − F·d and its
gradient are those of the filter :class:`~semiflex.solve.stress.StressControlled` (the one the
minimisers use), applied to the kept evaluations. ``border="factor"`` (default) factorises
the bordered matrix itself (CHOLMOD orders the dense row last; one solve per Newton step).
``border="schur"`` factorises only the u-block and eliminates d by the Schur complement S = c − bᵀK⁻¹b (two solves per event:
K⁻¹b after each change of K, and the right-hand side), so the u-block factor is the one
that is updated. Strain control (``control="strain"``) keeps d fixed.

A small shift ε·I (ε = ``shift`` × the median diagonal, by default the shift policy's regulariser,
:data:`semiflex.solve.linalg.SHIFT`) regularises the stiffness: filaments that lose all but
one crosslink are free to rotate (a zero mode with zero force). A stiffness that does not
factorise (buckled, indefinite) climbs the policy's ladder. The shift only enters the step,
never the gradient, so equilibria are exact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from semiflex.errors import ConvergenceError, InputError, NumericalError
from semiflex.energy.model import Evaluation, dot
from semiflex.kinetics.bonds import Bonds
from semiflex.solve import linalg as _la
from semiflex.solve.linalg import NotPositiveDefinite, UpdatableFactor
from semiflex.solve.stress import StressControlled, bordered, shear_deformation

METHODS = ("auto", "update", "lowrank", "pcg", "refactor")
BORDERS = ("factor", "schur")
CONTROLS = ("stress", "strain")

__all__ = ["Equilibrator", "RelaxInfo", "METHODS", "BORDERS", "CONTROLS"]


def _springs(ev: Evaluation) -> np.ndarray:
    """(n_xl, D) spring vectors r of an evaluation, μm."""
    return ev.vectors["crosslink"][:, 0, :]


@dataclass(frozen=True)
class RelaxInfo:
    """Outcome of one re-equilibration: Newton iterations, linear solves, refactorisations
    it triggered, final residual (pN) and whether it met the tolerance."""

    iterations: int
    solves: int
    refactors: int
    residual: float
    converged: bool
    fallback: bool = False


class Equilibrator:
    """Mechanical equilibrium of a labile spring network under stress or strain control.

    Parameters
    ----------
    bonds : :class:`~semiflex.kinetics.bonds.Bonds`, the bond states (changed by :meth:`set_bond`).
    control : "stress" (force on the top boundary, d a DOF) or "strain" (γ fixed).
    force : shear force F, pN (stress control). gamma : strain (strain control; the initial
        d = γ L_y under stress control).
    F0 : deformation at d = 0 (default I).
    method, border : see the module docstring ("auto": "update" with CHOLMOD from scikit-sparse,
        else "lowrank").
    backend : linear solver (:mod:`semiflex.solve.linalg`; "auto": the best installed).
    max_rank : ``lowrank``: refactorise when more than this many columns (D per toggled spring)
        have accumulated.
    tol : residual tolerance relative to ``f_unit`` (pN).
    shift : regularisation ε relative to the median diagonal of the stiffness (default: the
        shift policy's regulariser, 1e-10, :data:`semiflex.solve.linalg.SHIFT`).
    """

    def __init__(self, bonds: Bonds, *, control: str = "stress", force: float = 0.0,
                 gamma: float = 0.0, F0=None, method: str = "auto", border: str = "factor",
                 tol: float = 1e-6, f_unit: float = 0.41, shift: float = _la.SHIFT.regularise, max_iter: int = 30,
                 backend: str = "auto", ordering: str = "default", krylov_iter: int = 8, x=None,
                 max_rank: int = 128):
        if control not in CONTROLS:
            raise InputError(f"control must be one of {CONTROLS}, got {control!r}")
        if method not in METHODS:
            raise InputError(f"method must be one of {METHODS}, got {method!r}")
        if border not in BORDERS:
            raise InputError(f"border must be one of {BORDERS}, got {border!r}")
        if not (0 < tol < 1) or not (f_unit > 0) or not (shift >= 0):
            raise InputError(f"need 0 < tol < 1, f_unit > 0, shift ≥ 0 (got {tol}, {f_unit}, {shift})")
        be = _la.resolve_backend(backend)
        if method == "auto":
            method = "update" if be == "cholmod" else "lowrank"
        if method == "update" and be != "cholmod":
            raise InputError("method 'update' needs CHOLMOD from scikit-sparse (the fast extra); "
                             "use 'lowrank', 'pcg' or 'refactor'")
        if int(max_rank) < bonds.dim:
            raise InputError(f"max_rank must be ≥ {bonds.dim} (the columns of one spring), got {max_rank}")
        if bonds.central and border == "schur":
            raise InputError("border 'schur' handles zero-rest-length springs; central crosslink springs "
                             "(3D rods) use the bordered factor (border = 'factor')")
        self.bonds = bonds
        self.dim = D = bonds.dim
        self.network = bonds.network
        self.Ly = float(self.network.box.Ly)
        self.control = control
        self.stress = StressControlled(bonds.model, force)  # the filter: Π = E − F·d and its gradient
        self.F0 = np.eye(D) if F0 is None else np.array(F0, float)
        self.method = method
        self.border = border
        self.backend = be
        self.tol = float(tol)
        self.f_unit = float(f_unit)
        self.shift_rel = float(shift)
        self.max_iter = int(max_iter)
        self.ordering = ordering
        self.krylov_iter = int(krylov_iter)
        self.max_rank = int(max_rank)
        self.max_refactors = 4  # per relax, before the damped-Newton fallback
        self.n_u = bonds.n_free
        self.x = np.zeros(self.n_u) if x is None else np.array(x, float)
        self.d = float(gamma) * self.Ly
        self._ref = bonds.reference_model()  # every spring bonded, pattern built once
        self._slots = None
        self._factor = UpdatableFactor(be, ordering)
        self._have_factor = False
        self._tau = 0.0  # the shift ladder's last rung (refactor starts from it ÷ shrink)
        self._eval: Evaluation | None = None
        self._pending = []  # pcg: low-rank corrections since the last factorisation
        self._lr = None  # lowrank: (U sparse (n × r), signs (r,), Z = K₀⁻¹U (n × r), capacitance S + UᵀZ)
        self._lr_lu = None  # LU of the capacitance matrix, when current
        self._K = None
        self._z = None  # schur: K⁻¹ b
        self._res_ev, self._res_key, self._res = None, None, 0.0
        self._f_key, self._f = None, None
        self.n_refactor = 0
        self.n_hessvec = 0
        self.n_solves = 0
        self.n_updates = 0
        self.n_dropped = 0  # factors dropped because a downdate left them indefinite

    # ------------------------------------------------------------------ state
    @property
    def bordered(self) -> bool:
        return self.control == "stress"

    @property
    def gamma(self) -> float:
        return self.d / self.Ly

    @property
    def F(self) -> np.ndarray:
        return shear_deformation(self.F0, self.gamma)

    @property
    def tol_abs(self) -> float:
        return self.tol * self.f_unit

    def set_control(self, control: str, *, force: float | None = None, gamma: float | None = None) -> None:
        """Switch between stress and strain control (or change the force / strain). The
        state is kept; call :meth:`relax` afterwards. A change of control refactorises."""
        if control not in CONTROLS:
            raise InputError(f"control must be one of {CONTROLS}, got {control!r}")
        if control != self.control:
            self._have_factor = False
        self.control = control
        if force is not None:
            self.set_force(force)
        if gamma is not None:
            self.d = float(gamma) * self.Ly
            self._eval = None
            if control == "stress":
                self._have_factor = False  # the geometry moved by a finite jump
        self._eval = None

    @property
    def force(self) -> float:
        """The shear force F on the top boundary (stress control), pN."""
        return self.stress.force

    def set_force(self, force: float) -> None:
        self.stress = self.stress.with_force(force)

    def evaluation(self) -> Evaluation:
        if self._eval is None:
            self._eval = self.bonds.model.evaluate(self.x, self.F)
        return self._eval

    def gradient(self) -> np.ndarray:
        """∂Π/∂x_ext (pN): node forces, then (stress control) the boundary force."""
        ev = self.evaluation()
        return self.stress.extended_gradient(ev) if self.bordered else ev.grad

    def residual(self) -> float:
        """max |∂Π/∂x_ext|, pN."""
        ev = self.evaluation()
        key = (self.bordered, self.force)
        if self._res_ev is not ev or self._res_key != key:  # identity: ev is kept alive here
            r = float(np.abs(ev.grad).max()) if ev.grad.size else 0.0
            if self.bordered:
                r = max(r, abs(self.stress.boundary_residual(ev)))
            self._res_ev, self._res_key, self._res = ev, key, r
        return self._res

    def spring_forces(self) -> np.ndarray:
        """(n_xl, D) force vectors k·r of the bonded springs (0 for open sites), pN."""
        ev = self.evaluation()
        if self._f_key is not ev:
            if self.bonds.central:  # ∂e/∂r = k (ℓ − ℓ0) n̂ (0 at open sites: k = 0 there)
                self._f = self.bonds.model.term("crosslink").law(_springs(ev)[:, None, :], order=1)[1][:, 0, :]
            else:
                self._f = np.where(self.bonds.active[:, None], self.bonds.k[:, None] * _springs(ev), 0.0)
            self._f_key = ev
        return self._f

    # ------------------------------------------------------------------ stiffness
    def _spring_slots(self):
        """CSR data slots of every spring's 4D×4D block in the reference Hessian pattern."""
        if self._slots is None:
            H = self._ref.hessian(np.zeros(self.n_u), self.F0)
            n = H.shape[0]
            D = self.dim
            rows = np.repeat(np.arange(n), np.diff(H.indptr))
            keys = rows.astype(np.int64) * n + H.indices
            dm = self._ref.dof_map
            xl = self.bonds.reference
            dof = dm[D * xl.nodes[:, :, None] + np.arange(D)].reshape(-1, 4 * D)  # (n_xl, 4D), node-major
            w = xl.weights[:, 0, :]
            w8 = np.repeat(w, D, axis=1)  # weight of each of the 4D DOFs
            ax = np.tile(np.arange(D), 4)
            r = np.repeat(dof[:, :, None], 4 * D, axis=2)
            c = np.repeat(dof[:, None, :], 4 * D, axis=1)
            same_axis = (ax[:, None] == ax[None, :])[None]
            ok = (r >= 0) & (c >= 0) & same_axis
            coef = (w8[:, :, None] * w8[:, None, :]) * same_axis
            pos = np.full(r.shape, -1, np.int64)
            pos[ok] = np.searchsorted(keys, r[ok].astype(np.int64) * n + c[ok])
            self._slots = (pos, np.where(ok, coef, 0.0), H.indptr, H.indices)
        return self._slots

    def stiffness(self):
        """(K_uu CSR, b (n_u,), c): the stiffness at the current state and bond states;
        b = E_uγ/L_y, c = E_γγ/L_y² (the border of the stress-controlled Hessian)."""
        F = self.F
        if self.bonds.central:  # the model holds the states: its own second derivatives are exact
            H, EuF, EFF = self.bonds.model.second_derivatives(self.x, F)
            return H, EuF[:, 1] / self.Ly, EFF[1, 1] / self.Ly**2
        H, EuF, EFF = self._ref.second_derivatives(self.x, F)
        pos, coef, indptr, indices = self._spring_slots()
        # the reference model has every spring bonded: remove the open ones
        off = ~self.bonds.active
        if off.any():
            kk = self.bonds.k[off][:, None, None] * coef[off]
            p = pos[off]
            sel = p >= 0
            H = sp.csr_matrix((H.data - np.bincount(p[sel], weights=kk[sel], minlength=H.data.size),
                               H.indices, H.indptr), shape=H.shape)
        # border b = E_uγ/L_y, c = E_γγ/L_y²; the reference springs carry r0_ref (bonded):
        # replace their contribution k·W_xᵀ r0_y by that of the actual bonded state
        en = self.bonds
        r0y_ref = np.asarray(en.reference.d0[:, 0, 1])
        dv = (np.where(en.active, en.r0[:, 1], 0.0) - r0y_ref) / self.Ly  # (n_xl,)
        dc = (np.where(en.active, en.r0[:, 1] ** 2, 0.0) - r0y_ref**2) / self.Ly**2
        b = EuF[:, 1] / self.Ly
        if np.any(dv != 0):
            xl = en.reference
            rows = self._ref.dof_map[self.dim * xl.nodes]  # x-DOF of the 4 nodes, (n_xl, 4)
            vals = en.k[:, None] * xl.weights[:, 0, :] * dv[:, None]
            ok = rows >= 0
            b = b + np.bincount(rows[ok], weights=vals[ok], minlength=b.size)
        c = EFF[1, 1] / self.Ly**2 + dot(en.k, dc)
        return H, b, c

    def refactor(self) -> None:
        """Assemble the stiffness at the current state and factorise it."""
        H, b, c = self.stiffness()
        A = bordered(H, b, c) if (self.bordered and self.border == "factor") else H
        eps = self.shift_rel * _la.SHIFT.typical(A)
        try:
            # an indefinite (buckled) geometric stiffness climbs the shift policy's ladder, from
            # the last refactorisation's rung ÷ shrink (0 after a reset: a resumed run is the same)
            _, self._tau = _la.SHIFT.escalate(lambda t: self._factor.factor(A, max(t, eps)), A, tau=self._tau,
                                              gallop=not self._factor.failures_are_cheap)
        except NotPositiveDefinite:
            raise ConvergenceError("could not factorise the stiffness even with a large shift") from None
        self._eps = max(self._tau, eps)
        self._K = A
        self._b, self._c = b, c
        self._pending = []
        self._lr, self._lr_lu = None, None
        self._z = None
        self._have_factor = True
        self.n_refactor += 1

    def _columns(self, i: int) -> tuple[sp.csc_matrix, np.ndarray, float]:
        """√k·J of spring i in the factored space ((n × D) sparse), with its border part."""
        idx, w = self.bonds.jacobian(i)
        k = float(self.bonds.k[i])
        sk = np.sqrt(k)
        dv = float(self.bonds.r0[i, 1]) / self.Ly
        n = self.n_u + (1 if (self.bordered and self.border == "factor") else 0)
        rows, vals = [], []
        for a in range(self.dim):  # column a: the a-components of the 4 nodes (distinct DOFs)
            m = idx[a] >= 0
            r, v = idx[a][m], sk * w[m]
            if a == 0 and self.bordered and self.border == "factor" and dv != 0.0:
                r, v = np.append(r, self.n_u), np.append(v, sk * dv)
            o = np.argsort(r)
            rows.append(r[o])
            vals.append(v[o])
        ptr = np.concatenate([[0], np.cumsum([r.size for r in rows])])
        C = sp.csc_matrix((np.concatenate(vals), np.concatenate(rows), ptr), shape=(n, self.dim))
        bx = np.zeros(0)
        if self.bordered and self.border == "schur" and dv != 0.0:
            m = idx[0] >= 0
            bx = (idx[0][m], k * w[m] * dv, k * dv * dv)
        return C, bx, k

    def _columns_many(self, sites) -> sp.csc_matrix:
        """The columns √k·J of several springs side by side, (n × Dm) sparse, for one
        multiple-rank update of the bordered factor (``border="factor"``)."""
        en = self.bonds
        sites = np.asarray(sites, np.int64)
        nodes = en.reference.nodes[sites]  # (m, 4)
        w = en.reference.weights[sites, 0]  # (m, 4)
        dm = en.dof_map
        sk = np.sqrt(np.asarray(en.k[sites], float))[:, None]
        dv = np.asarray(en.r0[sites, 1], float) / self.Ly
        n = self.n_u + 1
        rows, vals, counts = [], [], []
        D = self.dim
        for j in range(sites.size):
            for a in range(D):
                idx = dm[D * nodes[j] + a]
                m = idx >= 0
                r, v = idx[m], sk[j] * w[j][m]
                if a == 0 and dv[j] != 0.0:
                    r, v = np.append(r, self.n_u), np.append(v, sk[j, 0] * dv[j])
                o = np.argsort(r)
                rows.append(r[o])
                vals.append(v[o])
                counts.append(r.size)
        ptr = np.concatenate([[0], np.cumsum(counts)])
        return sp.csc_matrix((np.concatenate(vals), np.concatenate(rows), ptr), shape=(n, D * sites.size))

    # ------------------------------------------------------------------ bond changes
    def _zero_force_r0(self, i: int) -> None:
        """Give spring i the reference vector with zero force at the current state."""
        en = self.bonds
        r = _springs(self.evaluation())
        F = self.F
        # r = F r0 + W u → choose r0 with r = 0 (keeps the spring's own geometric term)
        if en.central:  # the rest length it has now
            en.set(i, r0=float(np.sqrt(r[i] @ r[i])))
            return
        r0 = en.r0[i]
        if self.dim != 2:
            en.set(i, r0=np.linalg.solve(F, F @ r0 - r[i]))
            return
        wx = r[i, 0] - (F[0, 0] * r0[0] + F[0, 1] * r0[1])
        wy = r[i, 1] - (F[1, 0] * r0[0] + F[1, 1] * r0[1])
        det = F[0, 0] * F[1, 1] - F[0, 1] * F[1, 0]
        en.set(i, r0=(-(F[1, 1] * wx - F[0, 1] * wy) / det, -(-F[1, 0] * wx + F[0, 0] * wy) / det))

    def _patch_evaluation(self, i: int, bonded: bool) -> None:
        """Keep the cached evaluation exact after site i changed: a rebound spring has zero
        force (only its vector becomes 0); a broken one loses its energy and forces."""
        en = self.bonds
        ev = self._eval
        if ev is None:
            return
        if en.central:
            if not bonded:  # rebound at its current length: no energy, no force; r is geometric
                self._eval = self._central_broken(ev, i)
            return
        if bonded:
            r = _springs(ev).copy()
            r[i] = 0.0
            vectors = dict(ev.vectors)
            vectors["crosslink"] = r[:, None, :]
            self._eval = Evaluation(ev.energy, ev.parts, ev.grad, ev.gradient_F, vectors)
            return
        r = _springs(ev)[i]
        k = float(en.k[i])
        idx, w = en.jacobian(i)
        grad = ev.grad.copy()
        D = self.dim
        for a in range(D):
            m = idx[a] >= 0
            grad[idx[a][m]] -= k * r[a] * w[m]
        e = 0.5 * k * float(r @ r)
        parts = dict(ev.parts)
        parts["crosslink"] -= e
        gF = ev.gradient_F.copy()
        r0 = en.r0[i]
        for a in range(D):
            for b in range(D):
                gF[a, b] -= k * float(r[a]) * float(r0[b])
        self._eval = Evaluation(ev.energy - e, parts, grad, gF, ev.vectors)

    def _central_columns(self, i: int) -> list:
        """The stiffness of central spring i at the current state (bonded, with its current k
        and ℓ0) as signed blocks of columns in the factored space: K_i = J_extᵀ K_loc J_ext with
        K_loc = k n̂n̂ᵀ + k (1 − ℓ0/ℓ)(I − n̂n̂ᵀ) (HookeanStretch), J_ext the Jacobian of r in
        (u, d) (∂r/∂d = e_x d0_y/L_y under stress control). Returns [(C (n × m), ±1), ...]: the
        columns √|λ| J_extᵀ v of the eigenpairs λ, v of K_loc, grouped by the sign of λ."""
        en = self.bonds
        D = self.dim
        r = _springs(self.evaluation())[i]
        ell = float(np.sqrt(r @ r))
        k = float(en.model.term("crosslink").spring_constant[i])
        if k == 0.0 or not ell > 0:
            return []
        nh = r / ell
        a = k * (1.0 - float(en.r0[i]) / ell)
        # orthonormal directions: n̂ and D − 1 perpendicular ones
        basis = np.linalg.svd(nh[None, :])[2]  # rows: n̂ (up to sign), then an orthonormal complement
        lam = np.array([k] + [a] * (D - 1))
        idx, w = en.jacobian(i)
        dv = float(en.d0[i, 1]) / self.Ly
        border = self.bordered and self.border == "factor"
        n = self.n_u + (1 if border else 0)
        out = []
        for sgn in (1.0, -1.0):
            cols = [j for j in range(D) if lam[j] * sgn > 0]
            if not cols:
                continue
            rows, vals = [], []
            for j in cols:
                v = basis[j]
                sq = np.sqrt(abs(lam[j]))
                rr, vv = [], []
                for c in range(D):
                    m = idx[c] >= 0
                    rr.append(idx[c][m])
                    vv.append(sq * v[c] * w[m])
                if border and dv != 0.0:
                    rr.append(np.array([self.n_u]))
                    vv.append(np.array([sq * v[0] * dv]))
                rj, vj = np.concatenate(rr), np.concatenate(vv)
                o = np.argsort(rj)
                rows.append(rj[o])
                vals.append(vj[o])
            ptr = np.concatenate([[0], np.cumsum([x.size for x in rows])])
            out.append((sp.csc_matrix((np.concatenate(vals), np.concatenate(rows), ptr), shape=(n, len(cols))), sgn))
        return out

    def _central_broken(self, ev: Evaluation, i: int) -> Evaluation:
        """``ev`` without the energy and forces of central spring i (broken just now)."""
        en = self.bonds
        r = _springs(ev)[i]
        ell = float(np.sqrt(r @ r))
        l0 = float(en.r0[i])
        k = float(en.k[i]) * l0 / l0  # μ/ℓ0 with μ = k ℓ0: the law's arithmetic (CentralCrosslinkSpring)
        ext = ell - l0
        e = 0.5 * k * ext * ext
        g = (k * ext / ell) * r  # ∂e/∂r
        idx, w = en.jacobian(i)
        grad = ev.grad.copy()
        for a in range(self.dim):
            m = idx[a] >= 0
            grad[idx[a][m]] -= g[a] * w[m]
        parts = dict(ev.parts)
        parts["crosslink"] -= e
        gF = ev.gradient_F - np.outer(g, en.d0[i])
        return Evaluation(ev.energy - e, parts, grad, gF, ev.vectors)

    def _apply_columns(self, C: sp.csc_matrix, sign: float) -> None:
        """The stiffness change sign·C Cᵀ, by the method's means: a factor update, a pending
        low-rank correction (pcg), a Woodbury column (lowrank), or a refactorisation."""
        if self.method == "update":
            self._update_factor(C, subtract=sign < 0)
        elif self.method == "pcg":
            self._pending.append((C, sign))
        elif self.method == "lowrank":
            self._add_lowrank(C, sign)
        else:
            self._have_factor = False  # "refactor": rebuilt before the next solve

    def set_bond(self, i: int, bonded: bool) -> None:
        """Break (``bonded=False``) or rebind site i. A rebound spring gets zero force at the
        current state: r0 = −F⁻¹ W·u. The factor (or the low-rank list) follows."""
        i = int(i)
        en = self.bonds
        if bool(en.active[i]) == bool(bonded):
            return
        if bonded:
            self._zero_force_r0(i)
        if not self._have_factor:
            en.set(i, active=bool(bonded))  # the next refactorisation sees the new state
        elif en.central:
            if not bonded:
                blocks = self._central_columns(i)  # the stiffness it had while bonded
            en.set(i, active=bool(bonded))
            if bonded:
                blocks = self._central_columns(i)
            for C, s in blocks:
                self._apply_columns(C, s * (1.0 if bonded else -1.0))
        else:
            if not bonded:
                C, bx, k = self._columns(i)  # with the r0 it had while bonded
            en.set(i, active=bool(bonded))
            if bonded:
                C, bx, k = self._columns(i)
            sign = 1.0 if bonded else -1.0
            self._apply_columns(C, sign)
            if self.bordered and self.border == "schur" and len(bx):
                rows, vals, cc = bx
                self._b = self._b.copy()
                self._b[rows] += sign * vals
                self._c += sign * cc
        self._z = None
        self._patch_evaluation(i, bool(bonded))

    def set_bonds(self, off, on) -> None:
        """Break the sites ``off``, then rebind the sites ``on`` (the same states, r0 and
        cached evaluation as :meth:`set_bond` one site at a time), with one multiple-rank
        factor update per kind instead of one rank-D update per site (``method="update"``,
        bordered factor or strain control; otherwise one site at a time)."""
        en = self.bonds
        off = [int(i) for i in dict.fromkeys(int(j) for j in off) if en.active[int(i)]]
        on = [int(i) for i in dict.fromkeys(int(j) for j in on) if not en.active[int(i)]]
        batch = (self._have_factor and self.method == "update" and self.bordered and self.border == "factor"
                 and len(off) + len(on) > 1 and not en.central)
        if not batch:
            for i in off:
                self.set_bond(i, False)
            for i in on:
                self.set_bond(i, True)
            return
        if off:
            C = self._columns_many(off)  # with the r0 they had while bonded
            for i in off:
                en.set(i, active=False)
                self._patch_evaluation(i, False)
            self._update_factor(C, subtract=True)
        if on:
            for i in on:
                self._zero_force_r0(i)
                en.set(i, active=True)
                self._patch_evaluation(i, True)
            if self._have_factor:
                self._update_factor(self._columns_many(on), subtract=False)
        self._z = None

    def _update_factor(self, C, subtract: bool) -> None:
        """Rank update of the kept factor; a downdate that leaves it indefinite drops it, so
        the next solve refactorises at the current state with the shift policy of
        :meth:`refactor` (as every backend does for an indefinite stiffness)."""
        try:
            self._factor.update(C, subtract=subtract)
            self.n_updates += 1
        except NotPositiveDefinite:
            self._have_factor = False
            self.n_dropped += 1

    def reset(self) -> None:
        """Drop the cached evaluation and the factorisation (a fresh start: used at the
        engine's refactorisation boundaries so that a resumed run is bit-identical)."""
        self._eval = None
        self._have_factor = False
        self._tau = 0.0

    # ------------------------------------------------------------------ solves
    def _add_lowrank(self, C: sp.csc_matrix, sign: float) -> None:
        """``lowrank``: append the columns C (n × D, sparse) with sign ±1 to K = K₀ + U S Uᵀ —
        Z gains K₀⁻¹C (one solve with two right-hand sides), the capacitance S + UᵀZ a border.
        U is kept as padded (row, value) arrays (≤ 5 entries per column), Z and the capacitance
        in arrays grown by doubling. Past ``max_rank`` columns the factor is dropped
        (refactorised before the next solve)."""
        lr = self._lr
        k = C.shape[1]
        r = 0 if lr is None else lr["r"]
        if r + k > self.max_rank:
            self._lr, self._lr_lu = None, None
            self._have_factor = False
            return
        cnt = np.diff(C.indptr)
        w = max(5, int(cnt.max()))
        idx = np.zeros((k, w), np.int64)
        val = np.zeros((k, w))
        for j in range(k):
            sl = slice(C.indptr[j], C.indptr[j + 1])
            idx[j, :cnt[j]], val[j, :cnt[j]] = C.indices[sl], C.data[sl]
        Zc = self._factor.solve(C.toarray()).reshape(C.shape)  # K₀⁻¹ C, (n, k)
        if lr is None or r + k > lr["Z"].shape[1] or w > lr["idx"].shape[1]:
            cap_cols = min(self.max_rank, max(16, 2 * (r + k)))
            new = {"idx": np.zeros((cap_cols, w), np.int64), "val": np.zeros((cap_cols, w)),
                   "Z": np.empty((Zc.shape[0], cap_cols)), "cap": np.empty((cap_cols, cap_cols)), "r": r}
            if lr is not None:
                ow = lr["idx"].shape[1]
                new["idx"][:r, :ow], new["val"][:r, :ow] = lr["idx"][:r], lr["val"][:r]
                new["Z"][:, :r], new["cap"][:r, :r] = lr["Z"][:, :r], lr["cap"][:r, :r]
            lr = self._lr = new
        W = lr["idx"].shape[1]
        lr["idx"][r:r + k, :w], lr["val"][r:r + k, :w] = idx, val
        lr["idx"][r:r + k, w:], lr["val"][r:r + k, w:] = 0, 0.0
        Z = lr["Z"]
        Z[:, r:r + k] = Zc
        # capacitance border: U_oldᵀ Zc, Cᵀ Z_old and S + Cᵀ Zc (U's entries gathered from the rows)
        I, V = lr["idx"][:r + k, :W], lr["val"][:r + k, :W]
        lr["cap"][:r + k, r:r + k] = np.einsum("rw,rwk->rk", V, Zc[I])
        lr["cap"][r:r + k, :r] = np.einsum("kw,kwr->kr", V[r:], Z[I[r:], :r])
        lr["cap"][r:r + k, r:r + k] += np.diag(np.full(k, float(sign)))
        lr["r"] = r + k
        self._lr_lu = None

    def _solve_lowrank(self, rhs: np.ndarray) -> np.ndarray:
        """K⁻¹ rhs by Sherman–Morrison–Woodbury on the current factor (``lowrank``)."""
        import scipy.linalg as sla

        y = self._factor.solve(rhs)
        lr = self._lr
        if lr is None or lr["r"] == 0:
            return y
        r = lr["r"]
        if self._lr_lu is None:
            self._lr_lu = sla.lu_factor(lr["cap"][:r, :r], check_finite=True)
        Uty = (lr["val"][:r] * y[lr["idx"][:r]]).sum(axis=1)
        return y - lr["Z"][:, :r] @ sla.lu_solve(self._lr_lu, Uty)

    def _apply_K(self, v: np.ndarray) -> np.ndarray:
        out = self._K @ v
        for C, sign in self._pending:
            out += sign * (C @ (C.T @ v))  # sparse products (no BLAS)
        return out

    def _solve_factored(self, rhs: np.ndarray) -> np.ndarray:
        """Solve with the current stiffness in the factored space."""
        self.n_solves += 1
        if self.method == "lowrank":
            return self._solve_lowrank(rhs)
        if self.method != "pcg" or not self._pending:
            return self._factor.solve(rhs)
        n = rhs.size
        M = spla.LinearOperator((n, n), matvec=self._factor.solve, dtype=float)
        A = spla.LinearOperator((n, n), matvec=lambda v: self._apply_K(v) + self._eps * v, dtype=float)
        x0 = self._factor.solve(rhs)
        sol, info = spla.cg(A, rhs, x0=x0, M=M, rtol=1e-12, atol=0.0, maxiter=50)
        return sol

    def _step(self, g: np.ndarray) -> np.ndarray:
        """Newton step −K_ext⁻¹ g for the extended (or u-only) system."""
        if not self.bordered or self.border == "factor":
            return -self._solve_factored(g)
        # Schur complement on the u-block factor
        if self._z is None:
            self._z = self._solve_factored(self._b)
        gu, gd = g[:-1], g[-1]
        S = self._c - dot(self._b, self._z)
        y = self._solve_factored(gu)
        dd = (gd - dot(self._b, y)) / S
        du = y - self._z * dd
        return -np.concatenate([du, [dd]])

    def _apply(self, p: np.ndarray, scale: float = 1.0) -> None:
        if self.bordered:
            self.x = self.x + scale * p[:-1]
            self.d = self.d + scale * float(p[-1])
        else:
            self.x = self.x + scale * p
        self._eval = None

    def _ext_gradient_at(self, x, d) -> np.ndarray:
        ev = self.bonds.model.evaluate(x, shear_deformation(self.F0, d / self.Ly))
        return self.stress.extended_gradient(ev) if self.bordered else ev.grad

    def _krylov_step(self, g: np.ndarray) -> np.ndarray:
        """Inexact Newton step: preconditioned CG on H p = −g, with Hessian–vector products
        from finite differences of the exact gradient (h·max|v| = 1e-8 μm) and the current
        factor as preconditioner. Stops at |r| ≤ 1e-3 |g| or after ``krylov_iter`` steps."""
        x0 = self.x
        d0 = self.d

        def Hv(v):
            h = 1e-8 / max(float(np.abs(v).max()), 1e-300)
            if self.bordered:
                gp = self._ext_gradient_at(x0 + h * v[:-1], d0 + h * float(v[-1]))
            else:
                gp = self._ext_gradient_at(x0 + h * v, d0)
            return (gp - g) / h

        sol = np.zeros_like(g)
        r = -g
        z = -self._step(r)
        q = z.copy()
        rz = dot(r, z)
        g_norm = float(np.abs(g).max())
        for k in range(self.krylov_iter):
            Aq = Hv(q)
            self.n_hessvec += 1
            qAq = dot(q, Aq)
            if not (qAq > 0):
                if k == 0:
                    sol = z  # the plain preconditioned (chord) step
                break
            alpha = rz / qAq
            sol = sol + alpha * q
            r = r - alpha * Aq
            if float(np.abs(r).max()) <= 1e-3 * g_norm:
                break
            z = -self._step(r)
            rz_new = dot(r, z)
            q = z + (rz_new / rz) * q
            rz = rz_new
        return sol

    def _merit(self) -> float:
        """Π = E − F·d (stress control) or E (strain control), pN·μm."""
        ev = self.evaluation()
        return self.stress.merit(ev, self.d) if self.bordered else ev.energy

    def relax(self) -> RelaxInfo:
        """Bring the network back to equilibrium (see the module docstring).

        Escalated whenever a step fails to halve the residual force: chord steps
        (modified Newton with the current factor) → inexact Newton–Krylov steps
        preconditioned by the same factor → reassembly and refactorisation at the current
        state, then chord steps again (at most ``max_refactors`` times). Every step is
        backtracked on the energy Π when the full step does not halve the residual. Last
        resort: the damped Newton of :func:`~semiflex.solve.minimize.minimize_newton`."""
        solves0, ref0 = self.n_solves, self.n_refactor
        res = self.residual()
        it = 0
        krylov = False
        n_ref = 0
        failed = False
        while res > self.tol_abs and it < self.max_iter:
            if not self._have_factor:
                self.refactor()  # at the state this step starts from
                n_ref += 1
                krylov = False
            g = self.gradient()
            p = self._krylov_step(g) if krylov else self._step(g)
            it += 1
            x_old, d_old, ev_old = self.x, self.d, self._eval
            Pi0 = self._merit()
            gp = dot(g, p)
            accepted = False
            for alpha in (1.0, 0.5, 0.25, 0.125, 0.0625):
                self.x, self.d, self._eval = x_old, d_old, ev_old
                self._apply(p, alpha)
                try:
                    new = self.residual()
                except NumericalError:  # the trial state lies outside the law's domain (an
                    new = float("inf")  # entropic segment stretched past its contour length)
                if not np.isfinite(new):
                    continue
                if new <= 0.5 * res:
                    accepted = True
                    break
                if gp < 0 and self._merit() <= Pi0 + 1e-4 * alpha * gp and new < res:
                    accepted = True
                    break
            if not accepted:
                self.x, self.d, self._eval = x_old, d_old, ev_old
                new = res
            if not accepted or new > 0.5 * res:
                # escalate: chord → Krylov (same factor) → refactorise here → chord again …
                if not krylov and self.krylov_iter > 0:
                    krylov = True
                elif n_ref < self.max_refactors:
                    self._have_factor = False
                elif not accepted:
                    failed = True
                    break
            res = new
        if res > self.tol_abs or failed:
            return self._fallback(it, solves0, ref0)
        return RelaxInfo(it, self.n_solves - solves0, self.n_refactor - ref0, res, True)

    def _fallback(self, it, solves0, ref0) -> RelaxInfo:
        """Damped Newton with line search and adaptive shifts on the exact Hessian."""
        from semiflex.solve.minimize import force_scale, minimize_newton

        model = self.bonds.model
        if self.bordered:
            target = self.stress
            x0 = np.concatenate([self.x, [self.d]])
            F = self.F0
        else:
            target, x0, F = model, self.x, self.F
        fs = force_scale(target, F)
        tol = min(0.5, max(self.tol_abs / fs, 1e-14))
        r = minimize_newton(target, F, x0, tol=tol, maxiter=200, backend=self.backend)
        if self.bordered:
            self.x, self.d = r.x[:-1].copy(), float(r.x[-1])
        else:
            self.x = r.x.copy()
        self._eval = None
        self._have_factor = False
        res = self.residual()
        return RelaxInfo(it + r.iterations, self.n_solves - solves0 + r.iterations,
                         self.n_refactor - ref0, res, bool(res <= self.tol_abs), fallback=True)
