"""Finding the distinct local optima of an ACOPF at a given load.

Random restarts alone miss most local optima of the loop-flow kind: on case118mod, Gaussian and
uniform angle restarts reach only the global solution.  The other optima are loop flows, whose
angles wind once round a cycle of the network (the mechanism of Nguyen and Turitsyn's multiple
power-flow solutions).  So the **base search** is:

``flat``        the flat start;
``gaussian``    angles ``N(0, sigma^2)`` (``sigma`` in :data:`GAUSSIAN_SIGMAS`: 0.2 and 1 rad), vm = 1;
``uniform``     angles ``U(-pi, pi)``, vm = 1;
``winding``     for each fundamental cycle of a BFS spanning tree rooted at the reference bus (one
                per branch not in the tree), angles that wind ``+-2 pi`` (and, with
                ``windings=(1, 2)``, ``+-4 pi``) along the cycle, in equal steps, every other bus
                taking the angle of its nearest cycle bus;
``winding_pair`` two cycles wound at once (a seeded sample of pairs).

**Escalation** (``escalate_below=0.8``, the default of :func:`discover`, of a dataset's
``data.discovery`` and of the ``discover`` command; negative, or ``--no-escalate``: off).  Where the base search looks unreliable, fewer than ``escalate_below`` (e.g. 80 %) of
its starts converged or some optimum was reached by a single start (judged only on a base of at
least :data:`MIN_BASE_STARTS` starts), rounds of the other strategies of
:mod:`acopfbench.discovery.strategies` follow: ``box`` (every variable uniform in its bounds, IPOPT
option sets by turns), ``objective`` (random linear objectives, then polished), and, from the
optima found so far, ``perturb``, ``limits`` (generator bounds flipped, then released),
``walk`` (the dispatch patterns one toggle away from each new optimum) and
``exclude`` (the found optima excluded by a distance constraint, then polished).  A round follows
another only while the last one found a new optimum, at most ``max_rounds``.  Every solution of a
modified problem is polished on the unmodified ACOPF and counts only when IPOPT succeeds there.

Converged solutions are grouped by objective (agreeing to ``obj_rtol``): each group is one
optimum.  Within a group, solutions whose voltages differ (by more than ``v_atol`` on vm, or on
angles modulo 2 pi) are counted as ``variants``: on the 22-bus ring the loop flow can circulate
either way, two distinct KKT points of equal cost (mirror images), which are one optimum for
labelling.  Each optimum records the strategy that first found it, how many starts reached it and
its variants; the result records, per strategy, its starts, converged starts, hits per optimum and
time (:attr:`DiscoveryResult.strategies`).

How many starts of each kind, and the seed, are a :class:`DiscoverySettings` (its defaults are
the one definition, used by :func:`discover`, the dataset's ``data.discovery`` and the
``discover`` command).  Starts run in ``n_jobs`` processes (:mod:`acopfbench.discovery.runner`) and,
with a ``cache`` folder, resume from the per-start results already there.
Command: ``python -m acopfbench.discover CASE [--json] [--cache DIR] [--jobs N]``.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from acopfbench.opf.acopf import ACOPF, SolveResult
from acopfbench.discovery.runner import run_tasks
from acopfbench.discovery.strategies import GAUSSIAN_SIGMAS, Task, base_tasks, walk_toggles
from acopfbench.discovery.settings import DiscoverySettings
from acopfbench.grid.network import Network
from acopfbench.core.progress import Progress, emit_metrics
from acopfbench.core.tolerances import SAME_POINT_OBJ_RTOL as OBJ_RTOL
from acopfbench.core.tolerances import SAME_POINT_V_ATOL as V_ATOL

log = logging.getLogger(__name__)

#: A base search of fewer starts never escalates: its convergence rate says little, and so small a
#: search is a request for a quick one (e.g. 5 starts in tests).
MIN_BASE_STARTS = 20

#: The default settings (the defaults of :func:`discover`).
DEFAULTS = DiscoverySettings()


@dataclass
class Optimum:
    objective: float
    found_by: str
    hits: int
    result: SolveResult = field(repr=False)
    gap: float = 0.0  # (objective - best) / best
    variants: list[SolveResult] = field(default_factory=list, repr=False)  # equal cost, other voltages


@dataclass
class DiscoveryResult:
    case: str
    optima: list[Optimum]
    starts: int
    starts_by_kind: dict
    converged: int
    time_s: float
    strategies: dict = field(default_factory=dict)  # name -> starts, converged, hits {optimum index: n}, time_s
    rounds: int = 0  # escalation rounds run
    cached: int = 0  # starts read from the cache

    def to_dict(self) -> dict:
        return {
            "case": self.case,
            "optima": [{"objective": o.objective, "gap": o.gap, "found_by": o.found_by, "hits": o.hits,
                        "variants": 1 + len(o.variants)}
                       for o in self.optima],
            "starts": self.starts,
            "starts_by_kind": self.starts_by_kind,
            "converged": self.converged,
            "time_s": self.time_s,
            "strategies": self.strategies,
            "rounds": self.rounds,
            "cached": self.cached,
        }


def same_point(a: SolveResult, b: SolveResult, obj_rtol=OBJ_RTOL, v_atol=V_ATOL) -> bool:
    """True when two solutions are the same KKT point: equal objectives (relative ``obj_rtol``)
    and equal voltages (``v_atol`` on vm and on angles modulo 2 pi)."""
    if abs(a.objective - b.objective) > obj_rtol * max(1.0, abs(b.objective)):
        return False
    if np.max(np.abs(a.vm - b.vm)) > v_atol:
        return False
    dva = np.angle(np.exp(1j * (a.va - b.va)))
    return bool(np.max(np.abs(dva)) <= v_atol)


# ---------------------------------------------------------------------------------------------
# discovery
# ---------------------------------------------------------------------------------------------

class _Search:
    """The optima found so far and each strategy's record."""

    def __init__(self):
        self.optima: list[Optimum] = []
        self.strategies: dict[str, dict] = {}
        self.starts = self.converged = self.cached = 0
        self.by_kind: dict[str, int] = {}

    def add(self, task: Task, res: SolveResult, from_cache: bool) -> bool:
        """Record one start; True when it found a new optimum."""
        self.starts += 1
        self.cached += from_cache
        self.by_kind[task.label] = self.by_kind.get(task.label, 0) + 1
        rec = self.strategies.setdefault(task.strategy, {"starts": 0, "converged": 0, "new": 0, "hits": {},
                                                          "ipopt_time_s": 0.0})
        rec["starts"] += 1
        rec["ipopt_time_s"] += float(res.solve_time_s) if np.isfinite(res.solve_time_s) else 0.0
        if not res.success:
            return False
        self.converged += 1
        rec["converged"] += 1
        for i, opt in enumerate(self.optima):
            if abs(res.objective - opt.objective) <= OBJ_RTOL * max(1.0, abs(opt.objective)):
                opt.hits += 1
                rec["hits"][i] = rec["hits"].get(i, 0) + 1
                if not any(same_point(res, v) for v in [opt.result, *opt.variants]):
                    opt.variants.append(res)
                return False
        rec["hits"][len(self.optima)] = 1
        rec["new"] += 1
        self.optima.append(Optimum(objective=res.objective, found_by=task.label, hits=1, result=res))
        return True


def _round_tasks(s: DiscoverySettings, counters: dict, new: list[Optimum], found: list[Optimum],
                 net: Network) -> list[Task]:
    """One escalation round: box, objective, exclude starts, and perturb / limits / walk starts from ``new``."""
    tasks = []

    def add(strategy, n, refs=(), toggles=None):
        for i in range(n):
            tasks.append(Task(strategy, counters.get(strategy, 0), s.seed, refs=refs,
                              toggle=toggles[i] if toggles else ()))
            counters[strategy] = counters.get(strategy, 0) + 1

    add("box", s.n_box)
    add("objective", s.n_objective)
    for o in new:
        add("perturb", s.n_perturb, (o.result.x,))
        add("limits", s.n_limits, (o.result.x,))
        if s.n_walk:
            toggles = walk_toggles(net, o.result.pg)[: s.n_walk]
            add("walk", len(toggles), (o.result.x,), toggles)
    if found:
        add("exclude", s.n_exclude, tuple(o.result.x for o in found))
    return tasks


def should_escalate(s: DiscoverySettings, search: _Search) -> bool:
    """The escalation rule (module docstring) applied to the base search's outcome."""
    if s.escalate_below < 0 or s.max_rounds == 0 or search.starts < MIN_BASE_STARTS:
        return False
    rate = search.converged / max(search.starts, 1)
    return rate < s.escalate_below or any(o.hits < 2 for o in search.optima)


def discover(net: Network, pd=None, qd=None, seed: int = DEFAULTS.seed, n_gaussian: int = DEFAULTS.n_gaussian,
             n_uniform: int = DEFAULTS.n_uniform, windings: tuple[int, ...] = tuple(DEFAULTS.windings),
             n_pairs: int = DEFAULTS.n_pairs, nlp: ACOPF | None = None, progress: bool | None = False,
             n_jobs: int | None = None, cache=None, **escalation) -> DiscoveryResult:
    """Search the distinct local optima of the ACOPF of ``net`` at loads (pd, qd) (nominal when None).
    ``escalation``: the other fields of :class:`DiscoverySettings`.  ``n_jobs`` processes (None: 1
    below 30 buses, where starting processes costs more than it saves, else every core); ``cache``:
    a folder of per-start results to resume from.  Progress: a bar when ``progress`` (None: when
    stderr is a terminal), log lines in any case."""
    s = DiscoverySettings.from_dict(dict(seed=seed, n_gaussian=n_gaussian, n_uniform=n_uniform,
                                         windings=list(windings), n_pairs=n_pairs, **escalation), where="discover")
    nlp = ACOPF(net) if nlp is None else nlp
    pd, qd = nlp.loads(pd, qd)
    n_jobs = (1 if net.n_bus < 30 else -1) if n_jobs is None else n_jobs
    t0 = time.perf_counter()
    search = _Search()

    def run(tasks, what):
        log.info("discover %s: %s, %d starts (%s)", net.name, what, len(tasks),
                 ", ".join(f"{k} {sum(1 for t in tasks if t.strategy == k)}" for k in dict.fromkeys(t.strategy for t in tasks)))
        bar = Progress(len(tasks), desc=f"discover {net.name} {what}", unit="start", logger=log, bar=progress)
        t1 = time.perf_counter()
        results = run_tasks(nlp, tasks, pd, qd, n_jobs=n_jobs, cache=cache, on_done=bar.update)
        bar.close()
        share = (time.perf_counter() - t1) / max(len(tasks), 1)
        new = []
        for task, (res, cached) in zip(tasks, results):
            if search.add(task, res, cached):
                new.append(search.optima[-1])
            rec = search.strategies[task.strategy]
            rec["time_s"] = rec.get("time_s", 0.0) + share
        return new

    new = run(base_tasks(net, s.seed, s.n_gaussian, s.n_uniform, tuple(s.windings), s.n_pairs), "base")
    rounds, counters = 0, {}
    if should_escalate(s, search):
        new = list(search.optima)
        while rounds < s.max_rounds:
            rounds += 1
            new = run(_round_tasks(s, counters, new, search.optima, net), f"round {rounds}")
            if not new:
                break
    return _finish(net, search, rounds, t0)


def _finish(net: Network, search: _Search, rounds: int, t0: float) -> DiscoveryResult:
    """Sort the optima, set their gaps, renumber the strategies' hits by the sorted order, log."""
    order = sorted(range(len(search.optima)), key=lambda i: search.optima[i].objective)
    rank = {old: new for new, old in enumerate(order)}
    optima = [search.optima[i] for i in order]
    if optima:
        best = optima[0].objective
        for o in optima:
            o.gap = (o.objective - best) / abs(best)
    for rec in search.strategies.values():
        rec["hits"] = {rank[i]: n for i, n in sorted(rec["hits"].items(), key=lambda kv: rank[kv[0]])}
        rec["time_s"] = round(rec.get("time_s", 0.0), 3)
        rec["ipopt_time_s"] = round(rec["ipopt_time_s"], 3)
    out = DiscoveryResult(case=net.name, optima=optima, starts=search.starts, starts_by_kind=search.by_kind,
                          converged=search.converged, time_s=time.perf_counter() - t0, strategies=search.strategies,
                          rounds=rounds, cached=search.cached)
    log.info("discover %s: %d distinct optima from %d starts (%d converged, %d escalation rounds) in %.1f s: %s",
             net.name, len(optima), out.starts, out.converged, rounds, out.time_s,
             "; ".join(f"{o.objective:.2f} $/h (+{100 * o.gap:.2f} %, first by {o.found_by}, {o.hits} hits)"
                       for o in optima) or "none")
    emit_metrics({"time.discovery_s": out.time_s, "discovery.optima": len(optima)})
    return out
