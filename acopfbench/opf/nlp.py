"""The machinery every CasADi + IPOPT problem of a network shares: option sets merged once, one
IPOPT solver object per distinct option set (CasADi fixes IPOPT's options at creation), one set of
success statuses and one reading of what IPOPT returned (:class:`NLPBase`); and the polar AC
variables ``x = [va (n_bus), vm (n_bus), pg (n_gen), qg (n_gen)]`` (p.u., rad) with their bounds
and start checks that the ACOPF and the partial Lagrangian share (:class:`PolarNLP`).

A problem sets ``self.nlp`` (CasADi's ``{"x", "p", "f", "g"}``) and ``self.g`` before its first
:meth:`NLPBase.solver`, names its default IPOPT options in ``default_options`` and, where a
converged status is not enough, narrows ``success_statuses``.
"""

from __future__ import annotations

import json
import re
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from acopfbench.opf.formulation import ACModel
from acopfbench.grid.network import Network
from acopfbench.opf.start import Start, StartError

#: IPOPT statuses after which a returned point may count as a solution (a problem adds its own
#: checks on the point: finite values, feasibility).
IPOPT_SUCCESS_STATUSES = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


def _casadi_name(name: str) -> str:
    """A valid CasADi function name: letters, digits and single underscores, starting with a letter."""
    name = re.sub(r"_+", "_", re.sub(r"\W", "_", name)).strip("_")
    return name if name[:1].isalpha() else f"nlp_{name}"


def _options_key(options: dict) -> str:
    return json.dumps(options, sort_keys=True, default=str)


@dataclass
class IpoptOutcome:
    """One IPOPT call as returned, before a problem judges it: ``converged`` is ``status`` in the
    problem's success set; ``f`` is IPOPT's own objective (0.0 when it stopped before evaluating,
    so a problem re-evaluates at ``x``); ``finite`` says every entry of ``x`` is finite."""

    status: str
    converged: bool
    x: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    f: float
    finite: bool
    iterations: int
    solve_time_s: float  # IPOPT's own wall time (solver.stats()["t_wall_total"])


class NLPBase:
    """Option sets, cached IPOPT solvers and the reading of IPOPT's answer, for one network."""

    kind = "nlp"
    #: IPOPT options of the problem (a subclass names its own set)
    default_options: dict = {}
    success_statuses: tuple[str, ...] = IPOPT_SUCCESS_STATUSES

    def __init__(self, net: Network, options: dict | None = None):
        self.net = net.validate()
        # this object's IPOPT defaults: the class's, updated with ``options``
        self.default_options = {**type(self).default_options, **(options or {})}
        self._solvers: dict[str, ca.Function] = {}
        self.build_time_s = 0.0

    def merged_options(self, options: dict | None) -> dict:
        opts = dict(self.default_options)
        opts.update(options or {})
        return opts

    def solver(self, options: dict | None = None) -> ca.Function:
        """The IPOPT solver for this option set (created on first use, then reused)."""
        opts = self.merged_options(options)
        key = _options_key(opts)
        if key not in self._solvers:
            t0 = time.perf_counter()
            self._solvers[key] = ca.nlpsol(
                _casadi_name(f"{self.kind}_{self.net.name}"), "ipopt", self.nlp,
                {"ipopt": opts, "print_time": False, "record_time": True, "calc_lam_p": False,
                 "error_on_fail": False},
            )
            self.build_time_s += time.perf_counter() - t0
        return self._solvers[key]

    def run(self, solver: ca.Function, **args) -> IpoptOutcome:
        """Call ``solver`` with CasADi's arguments (x0, p, bounds, multiplier starts) and read its answer."""
        sol = solver(**args)
        stats = solver.stats()
        x = np.asarray(sol["x"]).ravel()
        status = str(stats.get("return_status", "unknown"))
        return IpoptOutcome(
            status=status, converged=status in self.success_statuses, x=x,
            lam_x=np.asarray(sol["lam_x"]).ravel(), lam_g=np.asarray(sol["lam_g"]).ravel(),
            f=float(sol["f"]), finite=bool(np.all(np.isfinite(x))),
            iterations=int(stats.get("iter_count", -1)),
            solve_time_s=float(stats.get("t_wall_total", np.nan)),
        )

    @property
    def ng_constraints(self) -> int:
        return int(self.g.numel())


class PolarNLP(NLPBase):
    """An NLP in the polar AC variables of a network: the symbols, their bounds (vm, pg, qg boxes,
    reference angles fixed at their case values), the AC model and the start checks."""

    def __init__(self, net: Network, options: dict | None = None):
        super().__init__(net, options)
        self.model = ACModel(net)
        nb, ng = net.n_bus, net.n_gen
        self.nb, self.ng = nb, ng
        self.i_va = slice(0, nb)
        self.i_vm = slice(nb, 2 * nb)
        self.i_pg = slice(2 * nb, 2 * nb + ng)
        self.i_qg = slice(2 * nb + ng, 2 * nb + 2 * ng)
        self.nx = 2 * nb + 2 * ng
        self.x = ca.SX.sym("x", self.nx)
        self.va, self.vm = self.x[self.i_va], self.x[self.i_vm]
        self.pg, self.qg = self.x[self.i_pg], self.x[self.i_qg]
        self.lim = np.flatnonzero(net.has_flow_limits)
        self.angl = np.flatnonzero(net.has_angle_limits)
        lbx = np.r_[np.full(nb, -np.inf), net.vmin, net.pmin, net.qmin]
        ubx = np.r_[np.full(nb, np.inf), net.vmax, net.pmax, net.qmax]
        lbx[net.ref] = ubx[net.ref] = net.va0[net.ref]
        self.lbx, self.ubx = lbx, ubx

    def pack(self, va, vm, pg, qg) -> np.ndarray:
        return np.r_[va, vm, pg, qg].astype(float)

    def unpack(self, x):
        x = np.asarray(x, float).ravel()
        return x[self.i_va], x[self.i_vm], x[self.i_pg], x[self.i_qg]

    def check_start(self, start: Start) -> None:
        """Refuse a start IPOPT must not see: wrong lengths, NaN or inf (raises :class:`StartError`)."""
        x0 = np.asarray(start.x0, float).ravel()
        if x0.shape != (self.nx,):
            raise StartError(f"{self.net.name}: start '{start.kind}' has {x0.size} entries, expected {self.nx} "
                             f"(va, vm: {self.nb} each; pg, qg: {self.ng} each)")
        if not np.all(np.isfinite(x0)):
            bad = np.flatnonzero(~np.isfinite(x0))[:5].tolist()
            raise StartError(f"{self.net.name}: start '{start.kind}' has NaN or inf at positions {bad}")
        for name, lam, n in (("lam_x0", start.lam_x0, self.nx), ("lam_g0", start.lam_g0, self.ng_constraints)):
            if lam is None:
                continue
            lam = np.asarray(lam, float).ravel()
            if lam.shape != (n,):
                raise StartError(f"{self.net.name}: start '{start.kind}' {name} has {lam.size} entries, expected {n}")
            if not np.all(np.isfinite(lam)):
                raise StartError(f"{self.net.name}: start '{start.kind}' {name} has NaN or inf entries")
