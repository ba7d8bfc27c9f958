"""Topologies of a dataset: the network as given for every sample, or one element out per sample (N-1).

A topology is one class, as a load sampler is (:mod:`acopfbench.data.samplers`): it declares its
parameters and their checks (:meth:`Topology.check`, a
:class:`~acopfbench.core.errors.ConfigError` naming ``data.topology.<key>``), draws the outage of
sample ``k`` from ``numpy.random.default_rng([seed, k, TOPOLOGY_STREAM])`` alone (so shards,
sizes and workers never change a sample's outage, and the loads' stream ``[seed, k]`` is not
touched), and gives its content for the cache key (:meth:`Topology.content`, None for ``fixed``:
every key made before topologies existed is unchanged) and its sentence for the data card.

=============  ====================================================================================
``fixed``      every sample on the network as given (the default)
``n-1``        sample k has exactly one branch out of service, drawn uniformly among the branches whose
               outage cuts no bus off (:func:`acopfbench.grid.outage.eligible_branches`)
``n-1-gen``    sample k has exactly one generator out, drawn uniformly among those whose outage keeps
               a generator at each reference bus that has one and in each island with load, and
               total Pmax >= total nominal load (:func:`acopfbench.grid.outage.eligible_generators`)
=============  ====================================================================================

The samples table of a dataset whose topology varies carries ``br_out`` and ``gen_out`` per sample
(internal indices of the branch and generator out, ``-1`` for none; ``net.branch_rows[i]`` is
the row of ``mpc.branch``), and each sample is labelled, and certified, on its own network.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from acopfbench.core import checks
from acopfbench.core.errors import ConfigError
from acopfbench.grid.network import Network
from acopfbench.grid.outage import Outage, eligible_branches, eligible_generators

#: The setting a topology's refusals name.
KEY = "data.topology"

#: The third entry of every outage draw's seed, ``default_rng([seed, k, TOPOLOGY_STREAM])``: a
#: stream apart from the loads' ``[seed, k]`` and the labelling's random starts ``[seed, k, 7919, i]``.
TOPOLOGY_STREAM = 104729

#: Version of the eligibility rules and of the draw; in the key of a dataset whose topology varies.
TOPOLOGY_VERSION = 1


@dataclass(frozen=True)
class Topology:
    """The network as given for every sample (``fixed``); subclasses take one element out."""

    name = "fixed"
    #: the element a subclass takes out: "branch" or "gen" (None: none); a class attribute, no parameter
    element = None

    @property
    def varies(self) -> bool:
        """Whether samples differ in topology (any topology but ``fixed``)."""
        return self.element is not None

    def check(self, key: str = KEY) -> None:
        """:class:`ConfigError` naming the first parameter out of its range (``<key>.<parameter>``)."""

    def params(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self) if f.repr}

    def eligible(self, net: Network) -> np.ndarray:
        """Internal indices of the elements that may be out (empty for ``fixed``)."""
        if self.element == "branch":
            return eligible_branches(net)
        if self.element == "gen":
            return eligible_generators(net)
        return np.zeros(0, dtype=int)

    def draw(self, net: Network, indices, seed: int,
             eligible: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(br_out, gen_out)``, each (len(indices),) of internal indices (-1: none), of the samples
        ``indices``; ``eligible``: :meth:`eligible` where the caller has it."""
        indices = np.atleast_1d(np.asarray(indices, dtype=int))
        none = np.full(len(indices), -1, dtype=int)
        if not self.varies:
            return none, none.copy()
        pool = self.check_network(net, eligible)
        out = np.array([pool[np.random.default_rng([int(seed), int(k), TOPOLOGY_STREAM]).integers(len(pool))]
                        for k in indices], dtype=int)
        return (out, none) if self.element == "branch" else (none, out)

    def outages(self, net: Network, indices, seed: int, eligible: np.ndarray | None = None) -> list[Outage]:
        """The :class:`Outage` of each sample of ``indices``."""
        br, gen = self.draw(net, indices, seed, eligible)
        return [Outage(branch=int(b), gen=int(g)) for b, g in zip(br, gen)]

    def content(self, net: Network, seed: int, eligible: np.ndarray | None = None) -> dict | None:
        """What defines the draws, for the cache key: None for ``fixed`` (absent from the key), else
        ``kind``, parameters, ``seed``, the eligible elements (:meth:`eligible`, or ``eligible``
        where the caller has it) and :data:`TOPOLOGY_VERSION`."""
        if not self.varies:
            return None
        pool = self.eligible(net) if eligible is None else eligible
        return {"kind": self.name, **self.params(), "element": self.element, "seed": int(seed),
                "eligible": [int(i) for i in pool], "stream": TOPOLOGY_STREAM, "version": TOPOLOGY_VERSION}

    def check_network(self, net: Network, eligible: np.ndarray | None = None) -> np.ndarray:
        """The eligible elements of ``net``; :class:`ConfigError` naming ``data.topology`` where there
        is none (every branch a bridge, as on a radial network; no generator the rule allows)."""
        pool = self.eligible(net) if eligible is None else np.asarray(eligible, int)
        if self.varies and not len(pool):
            why = ("every branch is a bridge (a radial network)" if self.element == "branch"
                   else "every generator is the last of its reference bus or island, or the rest cannot cover the load")
            raise ConfigError(f"{KEY}={self.name}: no {self.element} of {net.name} can be taken out: {why}")
        return pool

    def sentence(self) -> str:
        """One sentence for the data card."""
        return "every sample is solved on the network as given (acopfbench's `fixed` topology)"


@dataclass(frozen=True)
class BranchOutage(Topology):
    """N-1 on the branches: one branch out per sample, never one whose outage cuts a bus off."""

    name = "n-1"
    element = "branch"

    def sentence(self) -> str:
        return ("every sample has exactly one branch out of service, drawn uniformly (per sample, from its seed "
                "and index alone) among the branches whose outage cuts no bus off the network (no bridge); "
                "the sample is labelled and certified on that network (acopfbench's `n-1` topology)")


@dataclass(frozen=True)
class GeneratorOutage(Topology):
    """N-1 on the generators: one generator out per sample, among those the rule allows."""

    name = "n-1-gen"
    element = "gen"

    def sentence(self) -> str:
        return ("every sample has exactly one generator out of service, drawn uniformly (per sample, from its "
                "seed and index alone) among the generators whose outage leaves a generator at every reference "
                "bus that had one and in every island with load, and total Pmax at least the total nominal load; "
                "the sample is labelled and certified on that network (acopfbench's `n-1-gen` topology)")


#: The topologies by name (``data/topology=<name>``).
TOPOLOGIES: dict[str, type[Topology]] = {c.name: c for c in (Topology, BranchOutage, GeneratorOutage)}

#: The fixed topology (the default).
FIXED = Topology()


def make_topology(cfg, key: str = KEY) -> Topology:
    """The checked topology of the ``data.topology`` mapping (``name`` plus its parameters; None or
    empty: ``fixed``), every refusal naming ``<key>.<parameter>``."""
    d = dict(cfg or {})
    name = d.pop("name", "fixed")
    if name not in TOPOLOGIES:
        raise ConfigError(f"{key}.name={name!r}: no such topology{checks.did_you_mean(name, TOPOLOGIES)}; "
                          f"valid: {', '.join(TOPOLOGIES)} (data/topology=<name>)")
    cls = TOPOLOGIES[name]
    known = {f.name for f in fields(cls) if f.repr}
    unknown = sorted(set(d) - known)
    if unknown:
        raise ConfigError(f"{key}.{unknown[0]}: not a parameter of the {name} topology; its parameters: "
                          f"{', '.join(sorted(known)) or 'none'}")
    t = cls(**d)
    t.check(key)
    return t


def from_content(content: dict | None) -> Topology:
    """The topology of a dataset's recorded ``content.get("topology")`` (None: ``fixed``)."""
    if not content:
        return FIXED
    c = {k: v for k, v in content.items() if k not in ("kind", "element", "seed", "eligible", "stream", "version")}
    return make_topology({"name": content.get("kind"), **c})
