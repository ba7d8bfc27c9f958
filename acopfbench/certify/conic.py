"""Conic relaxations of the ACOPF (Jabr's SOC and the chordal SDP) as Clarabel programs, built
once per network and solved per load, with a lower bound proved from each solve's dual point
(:mod:`acopfbench.certify.proof`).  The relaxations, the proof and its margins are described in
:mod:`acopfbench.certify.certificate`; the blocks are built by :mod:`acopfbench.certify.cones` from the W-space
data of :mod:`acopfbench.certify.wspace`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from acopfbench.certify.cones import (balance_blocks, chordal_cliques, cut_block, flow_triplets, jabr_blocks, psd_blocks,
                    thermal_blocks)
from acopfbench.core.errors import CertificateError
from acopfbench.grid.network import Network
from acopfbench.certify.proof import _U, dual_in_cone, prove_bound
from acopfbench.certify.wspace import bus_pairs, check_convex_cost, lift, pair_angle_limits, voltage_product_bounds, w_slices

#: Version of the relaxations and of the proof; part of :meth:`ConicRelaxation.settings` (a dataset
#: key should include it so that a change relabels the certificates).
CERTIFICATE_VERSION = 1

#: Clarabel settings of every solve unless overridden (logged with every result).  The objective
#: is divided by the mean |c1| (costs are 1e3..1e5 $/h per p.u.) before Clarabel sees it.  Without
#: Clarabel's equilibration the SDP bounds are tighter (proved gap on case118mod 1.8e-6 against
#: 2.1e-5, on case39 5.0e-5 against 8.1e-5, same iterations within 30 %); the tolerances 1e-9 are
#: the tightest at which the SOC solves still end "Solved" on case39 and case118mod.
DEFAULT_CLARABEL_SETTINGS: dict = {
    "verbose": False,
    "max_iter": 200,
    "tol_gap_abs": 1e-9,
    "tol_gap_rel": 1e-9,
    "tol_feas": 1e-9,
    "max_threads": 1,
    "equilibrate_enable": False,
}

KINDS = ("soc", "sdp")

#: Clarabel statuses after which no lower bound is reported (``success`` False): the relaxation is
#: (or looks) primal infeasible, so its ``z`` is an infeasibility ray, not a dual point of an optimum.
INFEASIBLE_STATUSES = ("PrimalInfeasible", "AlmostPrimalInfeasible")


@dataclass
class CertificateResult:
    """One rigorous lower bound.

    ``lower_bound`` ($/h) is proved from the dual point (NaN when no finite bound could be proved,
    e.g. Clarabel returned no usable dual); ``solver_dual_objective`` and ``solver_objective`` are
    Clarabel's own dual and primal objectives ($/h), for comparison (neither is a proof);
    ``bound_loss = solver_dual_objective - lower_bound`` is what making the bound rigorous cost.
    ``solve_time_s`` is Clarabel's own time, ``verify_time_s`` the exact evaluation's.  After a
    status of infeasibility (:data:`INFEASIBLE_STATUSES`) ``success`` is False and ``lower_bound``
    NaN; ``infeasible`` says whether Clarabel proved it."""

    kind: str
    status: str
    success: bool
    lower_bound: float
    solver_objective: float
    solver_dual_objective: float
    iterations: int
    solve_time_s: float
    verify_time_s: float
    build_time_s: float
    settings: dict
    case: str = ""
    max_clique: int = 2
    n_cones: int = 0
    bound_loss: float = float("nan")
    pg: np.ndarray = field(repr=False, default=None)
    #: the ACOPF is proved to have no solution at these loads: Clarabel proved the relaxation
    #: primal infeasible (status ``PrimalInfeasible``; the relaxation contains the ACOPF's
    #: feasible set), or the rigorous bound exceeds :func:`cost_ceiling` (no point within the
    #: generator limits costs that much); ``infeasible_by`` says which ("status", "bound")
    infeasible: bool = False
    infeasible_by: str = ""

    def summary(self) -> dict:
        return {"case": self.case, "kind": self.kind, "status": self.status, "success": self.success,
                "lower_bound": self.lower_bound, "solver_objective": self.solver_objective,
                "solver_dual_objective": self.solver_dual_objective, "bound_loss": self.bound_loss,
                "iterations": self.iterations, "solve_time_s": self.solve_time_s,
                "verify_time_s": self.verify_time_s, "build_time_s": self.build_time_s,
                "max_clique": self.max_clique, "n_cones": self.n_cones, "infeasible": self.infeasible}


def cost_ceiling(net) -> float:
    """The largest generation cost any dispatch within the generators' P limits can have ($/h), or
    inf where a cost is not a convex polynomial of degree at most 2 (its maximum then not at an end
    of the box).  A rigorous lower bound above it proves the ACOPF infeasible."""
    c = np.asarray(net.cost, float)
    if c.shape[1] > 3 or (c.shape[1] == 3 and np.any(c[:, 2] < 0)):
        return float("inf")
    return float(np.sum(np.maximum(net.gen_cost(np.asarray(net.pmin, float)), net.gen_cost(np.asarray(net.pmax, float)))))


def relaxation_settings(kind: str, settings: dict | None = None) -> dict:
    """What determines a bound of relaxation ``kind`` (for a dataset key), without building it:
    the kind, :data:`CERTIFICATE_VERSION` and the Clarabel settings."""
    if kind not in KINDS:
        raise CertificateError(f"unknown relaxation kind {kind!r}; valid: {', '.join(KINDS)}")
    return {"kind": f"{kind}_conic_dual", "version": CERTIFICATE_VERSION,
            "clarabel": {**DEFAULT_CLARABEL_SETTINGS, **(settings or {})}}



class ConicRelaxation:
    """A conic relaxation (``kind`` "soc" or "sdp") of one network, built once; :meth:`solve`
    solves it with Clarabel for given loads and proves a lower bound from the dual.

    ``settings`` are Clarabel settings on top of :data:`DEFAULT_CLARABEL_SETTINGS`."""

    def __init__(self, net: Network, kind: str = "soc", settings: dict | None = None):
        import clarabel  # noqa: F401  (fail at construction, not at the first solve)

        t0 = time.perf_counter()
        if kind not in KINDS:
            raise CertificateError(f"unknown relaxation kind {kind!r}; valid: {', '.join(KINDS)}")
        check_convex_cost(net)
        self.net, self.kind = net, kind
        self.clarabel_settings = dict(DEFAULT_CLARABEL_SETTINGS)
        for k, v in (settings or {}).items():
            if k not in dir(clarabel.DefaultSettings()):
                raise CertificateError(f"unknown Clarabel setting {k!r} for ConicRelaxation(settings=...)")
            self.clarabel_settings[k] = v
        pf_, pt_, bpair, bsign = bus_pairs(net)
        self._edges(pf_, pt_)
        nb, ne = net.n_bus, self.n_edge
        self._flows = flow_triplets(net, nb + bpair, nb + ne + bpair, bsign)
        lo, hi = pair_angle_limits(net, bpair, bsign, self.n_pair)
        self._box(pf_, pt_, lo, hi)
        xmax = np.maximum(np.abs(self.lb), np.abs(self.ub))
        blocks = balance_blocks(net, self._flows, self.i_pg, self.i_qg)
        self.n_balance = 2 * nb
        cuts, self.n_ang, self.n_lnc = cut_block(net, pf_, pt_, lo, hi, xmax, ne)
        blocks += [cuts] if cuts is not None else []
        self.lim = np.flatnonzero(net.has_flow_limits)
        blocks += thermal_blocks(net, self._flows, self.lim)
        if kind == "soc":
            blocks += jabr_blocks(pf_, pt_, nb, ne)
        else:
            blocks += psd_blocks(self.cliques, self.edge_f, self.edge_t, nb)
        self.blocks = blocks
        self.max_clique = max((len(c) for c in self.cliques), default=2)
        self._objective()
        self._assemble()
        self.build_time_s = time.perf_counter() - t0

    # --- construction steps ----------------------------------------------------------------------
    def _edges(self, pair_f, pair_t) -> None:
        """The edges (the bus pairs, then for the SDP the fill-in edges of the chordal extension)
        and the layout of ``x`` over them."""
        nb, ng = self.net.n_bus, self.net.n_gen
        if self.kind == "sdp":
            self.cliques, fill = chordal_cliques(nb, list(zip(pair_f.tolist(), pair_t.tolist())))
        else:
            self.cliques, fill = [], []
        ef = np.r_[pair_f, np.array([f for f, _ in fill], dtype=int)]
        et = np.r_[pair_t, np.array([t for _, t in fill], dtype=int)]
        self.edge_f, self.edge_t, self.n_pair, self.n_edge = ef, et, len(pair_f), len(ef)
        self.i_w, self.i_wr, self.i_wi, self.i_pg, self.i_qg, self.nx = w_slices(nb, len(ef), ng)

    def _box(self, pair_f, pair_t, lo, hi) -> None:
        """The box ``lb <= x <= ub``, PowerModels' voltage-product bounds loosened by their margins."""
        net = self.net
        vmin, vmax = net.vmin, net.vmax
        ef, et, npair = self.edge_f, self.edge_t, self.n_pair
        wr_min, wr_max, wi_min, wi_max = voltage_product_bounds(vmin[pair_f], vmax[pair_f], vmin[pair_t],
                                                                vmax[pair_t], lo, hi)
        vv_fill = vmax[ef[npair:]] * vmax[et[npair:]]
        marg = 64 * _U * vmax[ef] * vmax[et]
        wr_min, wr_max = np.r_[wr_min, -vv_fill] - marg, np.r_[wr_max, vv_fill] + marg
        wi_min, wi_max = np.r_[wi_min, -vv_fill] - marg, np.r_[wi_max, vv_fill] + marg
        self.lb = np.r_[vmin ** 2 * (1 - 4 * _U), wr_min, wi_min, net.pmin, net.qmin]
        self.ub = np.r_[vmax ** 2 * (1 + 4 * _U), wr_max, wi_max, net.pmax, net.qmax]
        if np.any(self.lb > self.ub):
            j = int(np.flatnonzero(self.lb > self.ub)[0])
            raise CertificateError(f"{net.name}: variable {j} of the relaxation has lower bound {self.lb[j]} "
                                   f"above its upper bound {self.ub[j]}")

    def _objective(self) -> None:
        """The cost ``c0 + c1' x + c2' x^2`` ($/h) and the scale Clarabel sees it divided by."""
        coef = self.net.cost
        #: the generators' constant costs, summed exactly in the proof (``c0`` is their float sum)
        self.c0_terms = np.asarray(coef[:, 0], float) if coef.shape[1] > 0 else np.zeros(0)
        self.c0 = float(np.sum(self.c0_terms))
        self.ceiling = cost_ceiling(self.net)
        self.c1 = np.zeros(self.nx)
        self.c2 = np.zeros(self.nx)
        if coef.shape[1] > 1:
            self.c1[self.i_pg] = coef[:, 1]
        if coef.shape[1] > 2:
            self.c2[self.i_pg] = coef[:, 2]
        self.cost_scale = float(np.mean(np.abs(coef[:, 1]))) if coef.shape[1] > 1 else 1.0
        if not np.isfinite(self.cost_scale) or self.cost_scale <= 0:
            self.cost_scale = 1.0

    def _assemble(self) -> None:
        """Clarabel's data: stacked ``A`` (psd blocks in scaled upper-triangle form), the cones,
        the box as non-negative rows, and the row offsets of every block."""
        import clarabel

        rows, cols, vals, cones = [], [], [], []
        offset = 0
        self._offsets = []
        self._b_static = []
        for blk in self.blocks:
            if blk.kind == "psd":
                size = blk.dim * (blk.dim + 1) // 2
                r, c, v = _psd_triangle(blk)
                rows.append(offset + r)
                cols.append(c)
                vals.append(v)
                self._b_static.append(np.zeros(size))
                cones.append(clarabel.PSDTriangleConeT(blk.dim))
            else:
                size = len(blk.b)
                rows.append(offset + blk.rows)
                cols.append(blk.cols)
                vals.append(blk.vals)
                self._b_static.append(blk.b.astype(float))
                cones.append({"zero": clarabel.ZeroConeT, "nonneg": clarabel.NonnegativeConeT,
                              "soc": clarabel.SecondOrderConeT}[blk.kind](size))
            self._offsets.append((offset, size))
            offset += size
        # box rows: x - lb >= 0 and ub - x >= 0 (finite sides only); multipliers dropped in the proof
        nx = self.nx
        fl, fu = np.flatnonzero(np.isfinite(self.lb)), np.flatnonzero(np.isfinite(self.ub))
        rows.append(offset + np.arange(len(fl)))
        cols.append(fl)
        vals.append(-np.ones(len(fl)))
        rows.append(offset + len(fl) + np.arange(len(fu)))
        cols.append(fu)
        vals.append(np.ones(len(fu)))
        self._b_static.append(np.r_[-self.lb[fl], self.ub[fu]])
        cones.append(clarabel.NonnegativeConeT(len(fl) + len(fu)))
        self._box_offset = offset
        offset += len(fl) + len(fu)
        self.n_rows = offset
        a = sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(offset, nx))
        a.sum_duplicates()
        self._A = a
        self._cones = cones
        self._P = sp.csc_matrix(sp.diags(2.0 * self.c2 / self.cost_scale)).astype(float)
        self._P = sp.triu(self._P, format="csc")
        self._q = self.c1 / self.cost_scale
        self.n_cones = len(cones)

    def settings(self) -> dict:
        """What determines the bound (for a dataset key): kind, proof version, Clarabel settings."""
        return relaxation_settings(self.kind, self.clarabel_settings)

    def lift(self, vm, va, pg, qg) -> np.ndarray:
        """The point ``x`` an AC state maps to (vm p.u., va rad, pg, qg p.u.): ``w = vm^2``,
        ``wr + j wi = V_i conj(V_j)`` on every edge (fill-in edges included)."""
        return lift(vm, va, pg, qg, self.edge_f, self.edge_t)

    def cone_violation(self, x, pd=None, qd=None) -> dict:
        """Largest violation (p.u. or p.u.^2) at ``x`` of each kind of constraint: ``zero``
        (power balance), ``nonneg`` (cuts), ``soc`` (thermal limits and Jabr's cones), ``psd``
        (``-lambda_min`` of the clique matrices) and ``box``."""
        pd, qd = self.net.check_loads(pd, qd)
        b_all = self._b(pd, qd)
        x = np.asarray(x, float)
        out = {"zero": 0.0, "nonneg": 0.0, "soc": 0.0, "psd": 0.0}
        for blk, (off, size) in zip(self.blocks, self._offsets):
            if blk.kind == "psd":
                s = np.zeros(blk.dim * blk.dim)
                np.add.at(s, blk.rows, -blk.vals * x[blk.cols])
                v = max(0.0, -float(np.linalg.eigvalsh(s.reshape(blk.dim, blk.dim))[0]))
            else:
                s = b_all[off:off + size].copy()
                np.add.at(s, blk.rows, -blk.vals * x[blk.cols])
                if blk.kind == "zero":
                    v = float(np.max(np.abs(s)))
                elif blk.kind == "nonneg":
                    v = max(0.0, -float(np.min(s)))
                else:
                    v = max(0.0, float(np.linalg.norm(s[1:]) - s[0]))
            out[blk.kind] = max(out[blk.kind], v)
        out["box"] = float(max(0.0, np.max(self.lb - x), np.max(x - self.ub)))
        return out

    def _b(self, pd, qd) -> np.ndarray:
        b = np.concatenate(self._b_static)
        nb = self.net.n_bus
        b[:nb] = -pd
        b[nb:2 * nb] = -qd
        return b

    # --- solve ----------------------------------------------------------------------------------
    def solve(self, pd=None, qd=None) -> CertificateResult:
        """Solve the relaxation for loads (pd, qd) (p.u., (n_bus,) each; nominal when None) and
        prove a lower bound from Clarabel's dual point (see the module docstring)."""
        import clarabel

        pd, qd = self.net.check_loads(pd, qd)
        b = self._b(pd, qd)
        st = clarabel.DefaultSettings()
        for k, v in self.clarabel_settings.items():
            setattr(st, k, v)
        solver = clarabel.DefaultSolver(self._P, self._q, self._A, b, self._cones, st)
        sol = solver.solve()
        status = str(sol.status)
        z = np.asarray(sol.z, float) * self.cost_scale
        x = np.asarray(sol.x, float)
        t0 = time.perf_counter()
        try:
            lb = self.prove(z, pd, qd)
        except (ValueError, np.linalg.LinAlgError, OverflowError):
            lb = float("nan")
        t_verify = time.perf_counter() - t0
        fx = self.c0 + float(self.c1 @ x + self.c2 @ (x * x)) if np.all(np.isfinite(x)) else float("nan")
        dual = self.c0 + self.cost_scale * float(sol.obj_val_dual)
        # a status of infeasibility: Clarabel's z is then a ray that certifies it, not a dual point
        # of an optimum, and the number proved from it is no bound to report (it only grows with
        # the ray's scale); PrimalInfeasible proves the relaxation (so the ACOPF) infeasible,
        # AlmostPrimalInfeasible proves nothing
        infeasible = status == "PrimalInfeasible"
        ok = bool(np.isfinite(lb)) and status not in INFEASIBLE_STATUSES
        by = "status" if infeasible else ""
        if ok and lb > self.ceiling * (1 + 1e-9) + 1e-6:  # a bound no feasible point can reach
            infeasible, ok, by = True, False, "bound"
        return CertificateResult(
            kind=self.kind, status=status, success=ok, lower_bound=lb if ok else float("nan"),
            solver_objective=fx, solver_dual_objective=dual, iterations=int(sol.iterations),
            solve_time_s=float(sol.solve_time), verify_time_s=t_verify, build_time_s=self.build_time_s,
            settings=self.settings(), case=self.net.name, max_clique=self.max_clique, n_cones=self.n_cones,
            bound_loss=dual - lb if ok else float("nan"), pg=x[self.i_pg], infeasible=infeasible,
            infeasible_by=by,
        )


    # --- the proof (acopfbench.certify.proof) -------------------------------------------------------------
    def dual_in_cone(self, z) -> list[tuple[str, object]]:
        """Clarabel's dual ``z`` moved into the dual cone exactly (:func:`acopfbench.certify.proof.dual_in_cone`)."""
        return dual_in_cone(self.blocks, self._offsets, z)

    def prove(self, z, pd, qd) -> float:
        """The rigorous lower bound ``min_{l <= x <= u} L(x; z)`` ($/h) for a dual point ``z``
        (Clarabel's stacked row order, in $/h units), rounded down; ``-inf`` when the box is
        unbounded in a direction the residual pushes to (:func:`acopfbench.certify.proof.prove_bound`)."""
        return prove_bound(self.blocks, self._offsets, z, self._b(pd, qd), self.c0_terms, self.c1, self.c2,
                           self.lb, self.ub)


def _psd_triangle(blk) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A PSD block's rows in Clarabel's PSDTriangleCone order (upper triangle, column-major,
    off-diagonal entries times sqrt 2): ``(rows, cols, vals)``."""
    n = blk.dim
    r, c = np.divmod(blk.rows, n)
    up = r <= c
    tri = c[up] * (c[up] + 1) // 2 + r[up]
    scale = np.where(r[up] == c[up], 1.0, np.sqrt(2.0))
    return tri, blk.cols[up], blk.vals[up] * scale
