"""Single outages of a network: which branch or generator may be taken out (N-1), and the network
without it.

An :class:`Outage` names at most one in-service branch and at most one in-service generator by
their internal indices (positions in the network's branch and generator arrays; ``-1``: none);
``net.branch_rows[i]`` / ``net.gen_rows[i]`` is the element's row of ``mpc.branch`` /
``mpc.gen``.  The eligible sets are precomputed once per network:

* :func:`eligible_branches`: the branches whose removal leaves as many islands as the network has
  (no bus cut off): every branch but the bridges of the bus graph (a branch in parallel with
  another between the same buses is never a bridge), found by a search of the bus graph without
  each candidate in turn;
* :func:`eligible_generators`: the generators whose removal leaves (a) a generator at every
  reference bus that has one, (b) a generator in every island that has load (the rule
  :func:`acopfbench.grid.validation.validate_network` checks of any network), and (c) total Pmax
  of the remaining generators at least the network's total nominal active load ``sum(pd)``
  (a necessary condition of feasibility at the nominal load; a sampled load above it may still
  be infeasible, which its label then says).

:func:`without` is the network with the outage applied as MATPOWER applies one: the element's
status column (``BR_STATUS``, ``GEN_STATUS``) set to 0 in a copy of the parsed case, and the
network built and validated from it (:func:`~acopfbench.grid.network.from_case`), as
:mod:`acopfbench.grid.modify` does for its modifications.  The ACOPF takes the statuses as
parameters instead (:class:`acopfbench.opf.acopf.ACOPF` with ``outages=True``); this network is the
reference it is tested against and the one the certificate's relaxation is built on.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np

from acopfbench.core.errors import NetworkError
from acopfbench.grid import matpower as mp
from acopfbench.grid.network import Network, from_case


@dataclass(frozen=True)
class Outage:
    """At most one branch and one generator out of service (internal indices, ``-1``: none)."""

    branch: int = -1
    gen: int = -1

    @property
    def none(self) -> bool:
        return self.branch < 0 and self.gen < 0

    def branch_status(self, n_branch: int) -> np.ndarray:
        """1.0 for every in-service branch, 0.0 for the one out (n_branch,)."""
        on = np.ones(n_branch)
        if self.branch >= 0:
            on[self.branch] = 0.0
        return on

    def gen_status(self, n_gen: int) -> np.ndarray:
        """1.0 for every in-service generator, 0.0 for the one out (n_gen,)."""
        on = np.ones(n_gen)
        if self.gen >= 0:
            on[self.gen] = 0.0
        return on

    def check(self, net: Network) -> "Outage":
        """``self`` when its indices are elements of ``net``, else :class:`ValueError` naming them."""
        if not -1 <= self.branch < net.n_branch or not -1 <= self.gen < net.n_gen:
            raise ValueError(f"{net.name}: outage {self} names no element (branches 0..{net.n_branch - 1}, "
                             f"generators 0..{net.n_gen - 1}, -1 for none)")
        return self

    def label(self) -> str:
        """A short name: ``br3``, ``gen2``, ``br3+gen2`` or ``intact``."""
        parts = ([f"br{self.branch}"] if self.branch >= 0 else []) + ([f"gen{self.gen}"] if self.gen >= 0 else [])
        return "+".join(parts) or "intact"


def _components(n_bus: int, f_bus, t_bus) -> tuple[int, np.ndarray]:
    """(number of connected components, component of each bus) of ``n_bus`` buses joined by the
    branches ``(f_bus[l], t_bus[l])`` (a breadth-first search: scipy's ``connected_components``)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    f, t = np.asarray(f_bus, int), np.asarray(t_bus, int)
    adj = coo_matrix((np.ones(len(f)), (f, t)), shape=(n_bus, n_bus))
    return connected_components(adj, directed=False)


def islands(n_bus: int, f_bus, t_bus, skip: int = -1) -> int:
    """The number of islands of ``n_bus`` buses joined by the branches ``(f_bus[l], t_bus[l])``,
    branch ``skip`` left out (none where -1)."""
    keep = np.arange(len(f_bus)) != skip
    return int(_components(n_bus, np.asarray(f_bus)[keep], np.asarray(t_bus)[keep])[0])


def eligible_branches(net: Network) -> np.ndarray:
    """Internal indices of the branches whose outage cuts no bus off (module docstring), ascending:
    one search of the bus graph per branch, that branch left out."""
    base = islands(net.n_bus, net.f_bus, net.t_bus)
    return np.array([l for l in range(net.n_branch) if islands(net.n_bus, net.f_bus, net.t_bus, skip=l) == base],
                    dtype=int)


def eligible_generators(net: Network) -> np.ndarray:
    """Internal indices of the generators whose outage keeps a generator at each reference bus that
    has one and in each island with load, and total Pmax >= total nominal load (module docstring)."""
    label = _components(net.n_bus, net.f_bus, net.t_bus)[1]
    load = float(np.sum(net.pd))
    island_load = {int(i): float(np.sum(net.pd[label == i])) for i in np.unique(label)}
    refs = set(int(r) for r in net.ref)
    out = []
    for g in range(net.n_gen):
        rest = np.arange(net.n_gen) != g
        bus = int(net.gen_bus[g])
        if bus in refs and not np.any(net.gen_bus[rest] == bus):
            continue  # the reference bus's only generator
        isl = int(label[bus])
        if island_load[isl] > 0 and not np.any(label[net.gen_bus[rest]] == isl):
            continue  # the last generator of an island with load
        if float(np.sum(net.pmax[rest])) < load:
            continue  # the others cannot cover the nominal load
        out.append(g)
    return np.array(out, dtype=int)


def without(net: Network, outage: Outage) -> Network:
    """The network with ``outage``'s elements out of service: their status set to 0 in a copy of the
    parsed case, then built and validated from it (module docstring); its name says what is out."""
    outage.check(net)
    if outage.none:
        return net
    if net.case is None:
        raise NetworkError(f"{net.name}: no parsed case to take an element out of (a network built by from_case "
                           f"has one)")
    case = copy.deepcopy(net.case)
    if outage.branch >= 0:
        case.tables["branch"][net.branch_rows[outage.branch], mp.BR_STATUS] = 0
    if outage.gen >= 0:
        case.tables["gen"][net.gen_rows[outage.gen], mp.GEN_STATUS] = 0
    out = from_case(case)
    out.source, out.warnings = net.source, list(net.warnings)
    out.modified_from, out.modifications = net.modified_from, list(net.modifications)
    out.name = f"{net.name}-{outage.label()}"
    return out
