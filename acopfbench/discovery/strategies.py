"""The starts of the optima search (:mod:`acopfbench.discovery.search`) as tasks, and how one task is solved.

A :class:`Task` names its strategy, its index within the strategy and a seed, plus, for the
strategies that start from optima already found, the reference points (``refs``: their ``x``).
:func:`run_task` solves it on an :class:`~acopfbench.opf.acopf.ACOPF` and returns the solution of the
*unmodified* ACOPF: a strategy that solves a modified problem (bounds narrowed, an exclusion
constraint, another objective) hands its point to a polish, a plain IPOPT solve of the original
problem from that point, and only that polish's result counts (success as :meth:`ACOPF.solve`
judges it: IPOPT converged and the point feasible).

Strategies (``STRATEGIES``; the first five are the base search):

``flat``, ``gaussian``, ``uniform``, ``winding``, ``winding_pair``  as in :mod:`acopfbench.discovery.search`;
``box``        vm, pg, qg uniform in their bounds (infinite sides clipped to +-1 p.u. of the finite
               one), angles N(0, 0.3^2) or U(-pi, pi) by turns, and an IPOPT option set of
               :data:`OPTION_SETS` by turns (default, adaptive barrier, large bound push, large mu_init);
``objective``  a random linear objective (pg; every other task also vm and qg) minimised over the
               ACOPF's constraints from the flat start: an extreme point of the feasible set, then polished;
``perturb``    a found optimum with angles N(0, s^2) (s cycles through 0.1, 0.3, 1 rad), vm
               N(0, 0.02^2) and pg, qg N(0, (0.2 range)^2) added, clipped into the bounds;
``limits``     the generator-limit pattern of a found optimum (which units' pg, qg sit at a bound)
               imposed as fixed values with one to three of its entries toggled (a fixed one
               released or moved to its other bound, a free one fixed at its nearer bound),
               solved from a box start (every third task: from the optimum), then released (the
               polish); every other task fixes only the toggled entries (the rest left free);
``walk``       a neighbour of a found optimum's dispatch pattern (which units' pg sit at their lower
               or upper bound, or strictly inside): one unit's entry set to one of its two other
               states, every unit at a bound in the new pattern fixed there, solved from the
               optimum, then released (the polish); one task per (unit, state), so the
               patterns one toggle away are enumerated, and the rounds walk on from each new
               optimum (case39mod2's optima differ in which units sit at 0 or at Pmax);
``exclude``    every found optimum excluded by ``d(x, x_k) >= r^2``, ``r`` cycling through
               :data:`EXCLUDE_RADII`, from a box start, then polished; ``d`` is, by turns, the
               squared distance of vm plus ``2 (1 - cos)`` of the angle differences (so modulo
               2 pi) and the squared distance of pg in units of each generator's range (optima
               of equal voltages that differ in their dispatch, case39mod2's).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from acopfbench.opf.acopf import ACOPF, SolveResult
from acopfbench.opf.start import Start, flat_start
from acopfbench.discovery.cycles import adjacency, fundamental_cycles, winding_angles

#: Standard deviations (rad) of the Gaussian angle restarts, ``n_gaussian // 2`` starts each.
GAUSSIAN_SIGMAS = (0.2, 1.0)
#: IPOPT option sets that ``box`` starts cycle through (on top of the ACOPF's own options).
OPTION_SETS = ({}, {"mu_strategy": "adaptive"}, {"bound_push": 0.1, "bound_frac": 0.1}, {"mu_init": 1.0})
#: Exclusion radii of ``exclude`` (in the distance of the module docstring).
EXCLUDE_RADII = (0.1, 0.3, 1.0)
#: Angle standard deviations (rad) that ``perturb`` cycles through.
PERTURB_SIGMAS = (0.1, 0.3, 1.0)
#: Iteration limit of the modified problems (the polish has the ACOPF's own).
MODIFIED_MAX_ITER = 500
BASE_STRATEGIES = ("flat", "gaussian", "uniform", "winding", "winding_pair")
STRATEGIES = BASE_STRATEGIES + ("box", "objective", "perturb", "limits", "exclude", "walk")
#: Version of each strategy's start construction, part of a cached start's digest (bump on a change).
STRATEGY_VERSIONS = {"limits": 3, "exclude": 2}


@dataclass(frozen=True)
class Task:
    """One start: ``strategy``, its ``index`` within the strategy, a ``seed`` for its random draws,
    ``kind`` (the label recorded, e.g. ``winding2``) and ``refs`` (x of the optima it starts from)."""

    strategy: str
    index: int
    seed: int
    kind: str = ""
    refs: tuple = field(default=(), repr=False, compare=False)
    va: tuple | None = field(default=None, repr=False, compare=False)  # angles of a base start
    toggle: tuple = ()  # walk: (unit, new state: -1 lower bound, 0 free, 1 upper bound)

    @property
    def label(self) -> str:
        return self.kind or self.strategy


def base_tasks(net, seed: int, n_gaussian: int, n_uniform: int, windings: tuple, n_pairs: int) -> list[Task]:
    """The base search's tasks, in the order of the original search (angles drawn here, from ``seed``)."""
    rng = np.random.default_rng(seed)
    root = int(net.ref[0])
    out = [Task("flat", 0, seed)]

    def add(strategy, va, kind=""):
        va = np.asarray(va, float).copy()
        va[net.ref] = net.va0[net.ref]
        out.append(Task(strategy, len(out), seed, kind, va=tuple(va.tolist())))

    for sigma in GAUSSIAN_SIGMAS:
        for _ in range(n_gaussian // 2):
            add("gaussian", net.va0[root] + sigma * rng.standard_normal(net.n_bus))
    for _ in range(n_uniform):
        add("uniform", rng.uniform(-np.pi, np.pi, net.n_bus))
    adj = adjacency(net)
    cycles = fundamental_cycles(net)
    for k in windings:
        for cyc in cycles:
            for sign in (1, -1):
                add("winding", winding_angles(net, [(cyc, sign * k)], adj), "winding" if k == 1 else f"winding{k}")
    if n_pairs and len(cycles) >= 2:
        for _ in range(n_pairs):
            i, j = rng.choice(len(cycles), 2, replace=False)
            s1, s2 = rng.choice([-1, 1], 2)
            add("winding_pair", winding_angles(net, [(cycles[i], s1), (cycles[j], s2)], adj))
    return out


# ---------------------------------------------------------------------------------------------
# solving one task
# ---------------------------------------------------------------------------------------------

def _finite_box(lo, hi):
    lo = np.where(np.isfinite(lo), lo, np.where(np.isfinite(hi), hi - 1.0, -1.0))
    hi = np.where(np.isfinite(hi), hi, lo + 1.0)
    return lo, hi


def box_point(nlp: ACOPF, rng, uniform_angles: bool) -> np.ndarray:
    net = nlp.net
    va = rng.uniform(-np.pi, np.pi, net.n_bus) if uniform_angles else 0.3 * rng.standard_normal(net.n_bus)
    va = va + net.va0[net.ref[0]]
    va[net.ref] = net.va0[net.ref]
    vals = [rng.uniform(*_finite_box(lo, hi)) for lo, hi in ((net.vmin, net.vmax), (net.pmin, net.pmax),
                                                              (net.qmin, net.qmax))]
    return np.clip(nlp.pack(va, *vals), nlp.lbx, nlp.ubx)


def _modified_solver(nlp: ACOPF, name: str, n: int = 0):
    """CasADi solvers of the modified problems, built once per ACOPF object and kept in its
    solver cache (:meth:`~acopfbench.opf.acopf.ACOPF.cached_solver`)."""
    return nlp.cached_solver(("discovery", name, n), lambda: _build_modified(nlp, name, n))


def _build_modified(nlp: ACOPF, name: str, n: int):
    x = nlp.x
    if name == "objective":
        c = ca.SX.sym("c", nlp.nx)
        prob = {"x": x, "p": ca.vertcat(nlp.nlp["p"], c), "f": ca.dot(c, x), "g": nlp.g}
    else:  # exclude / exclude_pg: n reference points
        refs = ca.SX.sym("refs", nlp.nx, n)
        if name == "exclude":
            rows = [ca.sumsqr(nlp.vm - refs[nlp.i_vm, k]) + 2 * ca.sum1(1 - ca.cos(nlp.va - refs[nlp.i_va, k]))
                    for k in range(n)]
        else:
            width = np.diff(np.array(_finite_box(nlp.net.pmin, nlp.net.pmax)), axis=0)[0]
            rows = [ca.sumsqr((nlp.pg - refs[nlp.i_pg, k]) / width) for k in range(n)]
        prob = {"x": x, "p": ca.vertcat(nlp.nlp["p"], ca.vec(refs)), "f": nlp.f, "g": ca.vertcat(nlp.g, *rows)}
    opts = nlp.merged_options({"max_iter": MODIFIED_MAX_ITER})
    return ca.nlpsol(f"discovery_{name}_{n}", "ipopt", prob, {"ipopt": opts, "print_time": False, "error_on_fail": False})


def _polish(nlp: ACOPF, x, pd, qd, kind: str) -> SolveResult:
    return nlp.solve(pd, qd, start=Start(kind, np.clip(np.asarray(x, float), nlp.lbx, nlp.ubx)))


def _failed_modified(nlp: ACOPF, out, pd, qd, kind: str) -> SolveResult:
    """A modified solve that failed, recorded with its status (``modified:<IPOPT status>``), never a success."""
    ng = nlp.ng_constraints
    out = dataclasses.replace(out, converged=False, status=f"modified:{out.status}", lam_g=out.lam_g[:ng])
    return nlp.result(out, pd, qd, Start(kind, out.x), nlp.merged_options(None))


def _finish(nlp: ACOPF, out, pd, qd, kind: str) -> SolveResult:
    return _polish(nlp, out.x, pd, qd, kind) if out.converged else _failed_modified(nlp, out, pd, qd, kind)


def limit_pattern(nlp: ACOPF, x, rng, toggles: int = 1, sparse: bool = False):
    """Bounds that fix the generators' pg and qg which sit at a bound in ``x`` (within 1e-4 of the
    range) there, with ``toggles`` entries of that pattern changed: a fixed one released or moved
    to its other bound (even odds), a free one fixed at its nearer bound; ``sparse``: only the
    changed entries that end at a bound are fixed, the rest of the pattern left free."""
    lbx, ubx = nlp.lbx.copy(), nlp.ubx.copy()
    idx = np.r_[np.arange(nlp.i_pg.start, nlp.i_pg.stop), np.arange(nlp.i_qg.start, nlp.i_qg.stop)]
    lo, hi = lbx[idx], ubx[idx]
    at, ok = bound_pattern(lo, hi, x[idx])
    pattern = at.copy()
    for j in rng.choice(np.flatnonzero(ok), min(toggles, int(ok.sum())), replace=False) if ok.any() else ():
        if at[j]:  # at a bound: released or moved to the other bound
            at[j] = -at[j] if rng.random() < 0.5 else 0
        else:  # free: fixed at its nearer bound
            at[j] = -1 if x[idx[j]] - lo[j] <= hi[j] - x[idx[j]] else 1
    fixed = np.flatnonzero((at != 0) & (at != pattern)) if sparse else np.flatnonzero(at)
    room = int(np.sum(nlp.lbx < nlp.ubx)) - 2 * nlp.nb  # free variables beyond the balance equations
    if len(fixed) > room:  # keep the restricted problem square at worst
        fixed = rng.choice(fixed, max(room, 0), replace=False)
    for j in fixed:
        lbx[idx[j]] = ubx[idx[j]] = lo[j] if at[j] < 0 else hi[j]
    return lbx, ubx


def bound_pattern(lo, hi, v) -> tuple[np.ndarray, np.ndarray]:
    """(pattern, ok): per entry -1 where ``v`` sits at its lower bound, 1 at its upper (within
    1e-4 of the range), 0 inside; ``ok`` where the bounds are finite and distinct (elsewhere 0)."""
    ok = np.isfinite(lo) & np.isfinite(hi) & (hi - lo > 1e-9)
    tol = 1e-4 * np.where(ok, hi - lo, 1.0)
    return np.where(ok & (v - lo <= tol), -1, np.where(ok & (hi - v <= tol), 1, 0)), ok


def dispatch_pattern(net, pg) -> np.ndarray:
    """Per unit: the :func:`bound_pattern` of pg in [Pmin, Pmax]."""
    return bound_pattern(np.asarray(net.pmin, float), np.asarray(net.pmax, float), pg)[0].astype(int)


def walk_toggles(net, pg) -> list[tuple[int, int]]:
    """The (unit, state) changes one toggle away from the dispatch pattern of ``pg``."""
    base, ok = bound_pattern(np.asarray(net.pmin, float), np.asarray(net.pmax, float), pg)
    return [(int(j), v) for j in np.flatnonzero(ok) for v in (-1, 0, 1) if v != base[j]]


def _flat(nlp: ACOPF, task: Task, pd, qd, rng, kind) -> SolveResult:
    return nlp.solve(pd, qd, start=flat_start(nlp))


def _angles(nlp: ACOPF, task: Task, pd, qd, rng, kind) -> SolveResult:
    """The base search's angle starts (``task.va``), vm, pg, qg of the flat start."""
    if task.va is None:
        raise ValueError(f"discovery strategy {task.strategy!r} needs the angles of its start (Task.va)")
    _, vm0, pg0, qg0 = nlp.unpack(flat_start(nlp).x0)
    return nlp.solve(pd, qd, start=Start(kind, nlp.pack(np.asarray(task.va), vm0, pg0, qg0)))


def _box(nlp: ACOPF, task: Task, pd, qd, rng, kind) -> SolveResult:
    x0 = box_point(nlp, rng, uniform_angles=bool(task.index % 2))
    return nlp.solve(pd, qd, start=Start(kind, x0), options=OPTION_SETS[task.index % len(OPTION_SETS)])


def _objective(nlp: ACOPF, task: Task, pd, qd, rng, kind) -> SolveResult:
    net = nlp.net
    c = np.zeros(nlp.nx)
    c[nlp.i_pg] = rng.standard_normal(net.n_gen)
    if task.index % 2:
        c[nlp.i_vm] = rng.standard_normal(net.n_bus)
        c[nlp.i_qg] = rng.standard_normal(net.n_gen)
    out = nlp.run(_modified_solver(nlp, "objective"), x0=flat_start(nlp).x0, p=np.r_[pd, qd, c], lbx=nlp.lbx,
                  ubx=nlp.ubx, lbg=nlp.lbg, ubg=nlp.ubg)
    return _finish(nlp, out, pd, qd, kind)


def _perturb(nlp: ACOPF, task: Task, pd, qd, rng, kind) -> SolveResult:
    net = nlp.net
    va, vm, pg, qg = nlp.unpack(np.asarray(task.refs[0], float))
    s = PERTURB_SIGMAS[task.index % len(PERTURB_SIGMAS)]
    va = va + s * rng.standard_normal(net.n_bus)
    va[net.ref] = net.va0[net.ref]
    vm = vm + 0.02 * rng.standard_normal(net.n_bus)
    out = [va, vm]
    for v, lo, hi in ((pg, net.pmin, net.pmax), (qg, net.qmin, net.qmax)):
        width = np.diff(np.array(_finite_box(lo, hi)), axis=0)[0]
        out.append(v + 0.2 * width * rng.standard_normal(len(v)))
    return nlp.solve(pd, qd, start=Start(kind, np.clip(nlp.pack(*out), nlp.lbx, nlp.ubx)))


def _limits(nlp: ACOPF, task: Task, pd, qd, rng, kind) -> SolveResult:
    ref = np.asarray(task.refs[0], float)
    lbx, ubx = limit_pattern(nlp, ref, rng, toggles=1 + task.index % 3, sparse=bool(task.index % 2))
    x0 = box_point(nlp, rng, uniform_angles=False) if task.index % 3 else ref
    out = nlp.run(nlp.solver({"max_iter": MODIFIED_MAX_ITER}), x0=np.clip(x0, lbx, ubx), p=np.r_[pd, qd],
                  lbx=lbx, ubx=ubx, lbg=nlp.lbg, ubg=nlp.ubg)
    return _finish(nlp, out, pd, qd, kind)


def _walk(nlp: ACOPF, task: Task, pd, qd, rng, kind) -> SolveResult:
    x = np.asarray(task.refs[0], float)
    at = dispatch_pattern(nlp.net, x[nlp.i_pg])
    j, v = task.toggle
    at[j] = v
    lbx, ubx = nlp.lbx.copy(), nlp.ubx.copy()
    ip = np.arange(nlp.i_pg.start, nlp.i_pg.stop)
    for k in np.flatnonzero(at):
        lbx[ip[k]] = ubx[ip[k]] = nlp.lbx[ip[k]] if at[k] < 0 else nlp.ubx[ip[k]]
    out = nlp.run(nlp.solver({"max_iter": MODIFIED_MAX_ITER}), x0=np.clip(x, lbx, ubx), p=np.r_[pd, qd],
                  lbx=lbx, ubx=ubx, lbg=nlp.lbg, ubg=nlp.ubg)
    return _finish(nlp, out, pd, qd, kind)


def _exclude(nlp: ACOPF, task: Task, pd, qd, rng, kind) -> SolveResult:
    refs = [np.asarray(r, float) for r in task.refs]
    x0 = box_point(nlp, rng, uniform_angles=False)
    r = EXCLUDE_RADII[(task.index // 2) % len(EXCLUDE_RADII)]
    n = len(refs)
    out = nlp.run(_modified_solver(nlp, "exclude_pg" if task.index % 2 else "exclude", n), x0=x0,
                  p=np.r_[pd, qd, np.concatenate(refs)], lbx=nlp.lbx, ubx=nlp.ubx,
                  lbg=np.r_[nlp.lbg, np.full(n, r * r)], ubg=np.r_[nlp.ubg, np.full(n, np.inf)])
    return _finish(nlp, out, pd, qd, kind)


#: strategy -> its start function ``(nlp, task, pd, qd, rng, kind) -> SolveResult``; the base
#: search's angle strategies share :func:`_angles` (their angles come with the task).
START_FUNCTIONS = {"flat": _flat, "gaussian": _angles, "uniform": _angles, "winding": _angles,
                   "winding_pair": _angles, "box": _box, "objective": _objective, "perturb": _perturb,
                   "limits": _limits, "exclude": _exclude, "walk": _walk}


def run_task(nlp: ACOPF, task: Task, pd, qd) -> SolveResult:
    """Solve ``task`` on ``nlp`` at loads (pd, qd); the result is always one of the unmodified ACOPF."""
    if task.strategy not in STRATEGIES:
        raise ValueError(f"unknown discovery strategy {task.strategy!r}; valid: {', '.join(STRATEGIES)}")
    rng = np.random.default_rng([task.seed, STRATEGIES.index(task.strategy), task.index])
    start = _angles if task.va is not None and task.strategy != "flat" else START_FUNCTIONS[task.strategy]
    return start(nlp, task, pd, qd, rng, task.label)
