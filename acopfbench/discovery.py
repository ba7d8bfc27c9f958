"""Finding the distinct local optima of an ACOPF at a given load.

Random restarts alone miss most local optima of the loop-flow kind: on case118mod, Gaussian and
uniform angle restarts reach only the global solution.  The other optima are loop flows, whose
angles wind once round a cycle of the network (the mechanism of Nguyen and Turitsyn's multiple
power-flow solutions).  So the starts are:

``flat``        the flat start;
``gaussian``    angles ``N(0, sigma^2)`` (``sigma`` in :data:`GAUSSIAN_SIGMAS`: 0.2 and 1 rad), vm = 1;
``uniform``     angles ``U(-pi, pi)``, vm = 1;
``winding``     for each fundamental cycle of a BFS spanning tree rooted at the reference bus (one
                per branch not in the tree), angles that wind ``+-2 pi`` (and, with
                ``windings=(1, 2)``, ``+-4 pi``) along the cycle, in equal steps, every other bus
                taking the angle of its nearest cycle bus;
``winding_pair`` two cycles wound at once (a seeded sample of pairs).

Every start is solved with IPOPT (generation at mid-range).  Converged solutions are grouped by
objective (agreeing to ``obj_rtol``): each group is one optimum.  Within a group, solutions whose
voltages differ (by more than ``v_atol`` on vm, or on angles modulo 2 pi) are counted as
``variants``: on the 22-bus ring the loop flow can circulate either way, two distinct KKT points
of equal cost (mirror images), which are one optimum for labelling.  Each optimum records how it
was first found, how many starts reached it, and its variants.

How many starts of each kind, and the seed, are a :class:`DiscoverySettings` (its defaults are
the one definition, used by :func:`discover`, the dataset's ``data.discovery`` and the
``discover`` command).  Command: ``python -m acopfbench.discover CASE [--json]``.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from .acopf import ACOPF, SolveResult, Start, flat_start
from .errors import ConfigError
from .network import Network
from .progress import Progress, emit_metrics
from .tolerances import SAME_POINT_OBJ_RTOL as OBJ_RTOL
from .tolerances import SAME_POINT_V_ATOL as V_ATOL

log = logging.getLogger(__name__)

#: Standard deviations (rad) of the Gaussian angle restarts, ``n_gaussian // 2`` starts each.
GAUSSIAN_SIGMAS = (0.2, 1.0)


@dataclass
class DiscoverySettings:
    """The starts of the search (see the module docstring) and their defaults.

    ``seed`` seeds the random starts; ``n_gaussian`` Gaussian and ``n_uniform`` uniform angle
    restarts; ``windings``: the numbers of turns wound round each fundamental cycle (``[1]``:
    +-2 pi; ``[1, 2]`` adds +-4 pi); ``n_pairs`` two-cycle winding starts."""

    seed: int = 0
    n_gaussian: int = 20
    n_uniform: int = 20
    windings: list[int] = field(default_factory=lambda: [1])
    n_pairs: int = 0

    def as_dict(self) -> dict:
        """The settings as a JSON-serialisable dict (the form of ``data.discovery``)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping, where: str = "data.discovery") -> "DiscoverySettings":
        """The settings of ``d`` (a ``data.discovery`` dict); absent keys take the defaults, an
        unknown one raises :class:`ConfigError` naming it."""
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(d) - set(names))
        if unknown:
            raise ConfigError(f"{where}.{unknown[0]}: unknown discovery setting; valid: {', '.join(names)}")
        out = cls(**{k: d[k] for k in names if k in d})
        out.windings = list(out.windings)
        return out

    def kwargs(self) -> dict:
        """Keyword arguments of :func:`discover` (``windings`` as a tuple)."""
        return self.as_dict() | {"windings": tuple(self.windings)}


#: The default settings (the defaults of :func:`discover` and :func:`generate_starts`).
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
        }


# ---------------------------------------------------------------------------------------------
# graph helpers
# ---------------------------------------------------------------------------------------------

def adjacency(net: Network) -> list[set[int]]:
    adj: list[set[int]] = [set() for _ in range(net.n_bus)]
    for f, t in zip(net.f_bus.tolist(), net.t_bus.tolist()):
        if f != t:
            adj[f].add(t)
            adj[t].add(f)
    return adj


def fundamental_cycles(net: Network) -> list[list[int]]:
    """Fundamental cycles of the BFS spanning tree rooted at the reference bus, each as the list
    of buses along it (one cycle per distinct bus pair not in the tree; parallel branches add none)."""
    adj = adjacency(net)
    root = int(net.ref[0])
    parent = np.full(net.n_bus, -1)
    depth = np.zeros(net.n_bus, dtype=int)
    seen = {root}
    queue = deque([root])
    while queue:
        u = queue.popleft()
        for v in sorted(adj[u]):
            if v not in seen:
                seen.add(v)
                parent[v], depth[v] = u, depth[u] + 1
                queue.append(v)
    tree = {(min(v, int(parent[v])), max(v, int(parent[v]))) for v in range(net.n_bus) if parent[v] >= 0}
    pairs = sorted({(min(f, t), max(f, t)) for f, t in zip(net.f_bus.tolist(), net.t_bus.tolist()) if f != t})
    cycles = []
    for u, v in pairs:
        if (u, v) in tree:
            continue
        if u not in seen or v not in seen:
            continue
        pu, pv, a, b = [u], [v], u, v
        while a != b:
            if depth[a] >= depth[b]:
                a = int(parent[a])
                pu.append(a)
            else:
                b = int(parent[b])
                pv.append(b)
        cycles.append(pu + pv[::-1][1:])
    return cycles


def winding_angles(net: Network, cycles_signs: list[tuple[list[int], float]], adj=None) -> np.ndarray:
    """Angles (rad) winding ``sign * 2 pi`` along each given cycle in equal steps; buses off a cycle
    take the angle of their nearest cycle bus (BFS); contributions of several cycles add."""
    adj = adjacency(net) if adj is None else adj
    root = int(net.ref[0])
    va = np.zeros(net.n_bus)
    for cyc, turns in cycles_signs:
        w = np.full(net.n_bus, np.nan)
        n = len(cyc)
        for j, bus in enumerate(cyc):
            w[bus] = turns * 2 * np.pi * j / n
        queue = deque(cyc)
        while queue:
            u = queue.popleft()
            for v in adj[u]:
                if np.isnan(w[v]):
                    w[v] = w[u]
                    queue.append(v)
        w = np.nan_to_num(w)
        va += w - w[root]
    return va + net.va0[root]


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

def generate_starts(nlp: ACOPF, seed: int = DEFAULTS.seed, n_gaussian: int = DEFAULTS.n_gaussian,
                    n_uniform: int = DEFAULTS.n_uniform, windings: tuple[int, ...] = tuple(DEFAULTS.windings),
                    n_pairs: int = DEFAULTS.n_pairs):
    """Yield (kind, Start) for every start of the search (see module docstring)."""
    net = nlp.net
    rng = np.random.default_rng(seed)
    base = flat_start(nlp)
    _, vm0, pg0, qg0 = nlp.unpack(base.x0)
    root = int(net.ref[0])

    def mk(kind, va):
        va = np.asarray(va, float).copy()
        va[net.ref] = net.va0[net.ref]
        return kind, Start(kind, nlp.pack(va, vm0, pg0, qg0))

    yield "flat", base
    for sigma in GAUSSIAN_SIGMAS:
        for _ in range(n_gaussian // 2):
            yield mk("gaussian", net.va0[root] + sigma * rng.standard_normal(net.n_bus))
    for _ in range(n_uniform):
        yield mk("uniform", rng.uniform(-np.pi, np.pi, net.n_bus))
    adj = adjacency(net)
    cycles = fundamental_cycles(net)
    for k in windings:
        for cyc in cycles:
            for sign in (1, -1):
                yield mk("winding" if k == 1 else f"winding{k}", winding_angles(net, [(cyc, sign * k)], adj))
    if n_pairs and len(cycles) >= 2:
        for _ in range(n_pairs):
            i, j = rng.choice(len(cycles), 2, replace=False)
            s1, s2 = rng.choice([-1, 1], 2)
            yield mk("winding_pair", winding_angles(net, [(cycles[i], s1), (cycles[j], s2)], adj))


def discover(net: Network, pd=None, qd=None, seed: int = DEFAULTS.seed, n_gaussian: int = DEFAULTS.n_gaussian,
             n_uniform: int = DEFAULTS.n_uniform, windings: tuple[int, ...] = tuple(DEFAULTS.windings),
             n_pairs: int = DEFAULTS.n_pairs, nlp: ACOPF | None = None,
             progress: bool | None = False) -> DiscoveryResult:
    """Search the distinct local optima of the ACOPF of ``net`` at loads (pd, qd) (nominal when None).
    Progress: a bar when ``progress`` (None: when stderr is a terminal), log lines in any case."""
    nlp = ACOPF(net) if nlp is None else nlp
    t0 = time.perf_counter()
    optima: list[Optimum] = []
    by_kind: dict[str, int] = {}
    n = conv = 0
    starts = list(generate_starts(nlp, seed, n_gaussian, n_uniform, windings, n_pairs))
    log.info("discover %s: %d starts (%s)", net.name, len(starts),
             ", ".join(f"{k} {sum(1 for s in starts if s[0] == k)}" for k in dict.fromkeys(s[0] for s in starts)))
    it = Progress(len(starts), desc=f"discover {net.name}", unit="start", logger=log, bar=progress).iterate(starts)
    for kind, st in it:
        n += 1
        by_kind[kind] = by_kind.get(kind, 0) + 1
        res = nlp.solve(pd, qd, start=st)
        if not res.success:
            continue
        conv += 1
        for opt in optima:
            if abs(res.objective - opt.objective) <= OBJ_RTOL * max(1.0, abs(opt.objective)):
                opt.hits += 1
                if not any(same_point(res, v) for v in [opt.result, *opt.variants]):
                    opt.variants.append(res)
                break
        else:
            optima.append(Optimum(objective=res.objective, found_by=kind, hits=1, result=res))
    optima.sort(key=lambda o: o.objective)
    if optima:
        best = optima[0].objective
        for o in optima:
            o.gap = (o.objective - best) / abs(best)
    out = DiscoveryResult(case=net.name, optima=optima, starts=n, starts_by_kind=by_kind, converged=conv,
                          time_s=time.perf_counter() - t0)
    log.info("discover %s: %d distinct optima from %d starts (%d converged) in %.1f s: %s", net.name, len(optima), n,
             conv, out.time_s, "; ".join(f"{o.objective:.2f} $/h (+{100 * o.gap:.2f} %, first by {o.found_by}, "
                                         f"{o.hits} hits)" for o in optima) or "none")
    emit_metrics({"time.discovery_s": out.time_s, "discovery.optima": len(optima)})
    return out
