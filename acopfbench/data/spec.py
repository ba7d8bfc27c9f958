"""What defines a labelled dataset's content, and its cache keys.

A :class:`DatasetSpec` holds every setting that changes what a dataset contains (network, load
sampler, topology, solver options, relaxation, discovery settings, schema and package version) plus its size;
:meth:`DatasetSpec.key` hashes the content (not the size, so a larger dataset reuses the shards of a
smaller one) and names the dataset's folder in the cache; each Lagrangian variant's targets have
their own key (:meth:`DatasetSpec.variant_key`), which covers the labels' key.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field

import numpy as np

from acopfbench.core.versions import __version__
from acopfbench.opf import lagrangian
from acopfbench.certify import relaxation
from acopfbench.opf.acopf import ACOPF_IPOPT_OPTIONS
from acopfbench.opf.start import WARM_START_OPTIONS
from acopfbench.discovery.settings import DiscoverySettings
from acopfbench.core.errors import ConfigError
from acopfbench.data.checks import LAGRANGIAN_SOLVES, certificate_choice, check_count
from acopfbench.grid.network import Network
from acopfbench.data.samplers import Sampler, UniformPerBus
from acopfbench.data.topology import FIXED, Topology
from acopfbench.certify.relaxation import RELAXATION_VERSION  # read by the key (defined with the relaxation)

#: ``data.certificate=true``: the historical bound, IPOPT's primal objective of the SOC relaxation
#: (:mod:`acopfbench.certify.relaxation`) -- *not rigorous* (an approximately optimal primal point's cost);
#: kept so that datasets cached with it keep their key, and recorded with ``cert_rigorous=False``.
LEGACY_CERTIFICATE = "soc_ipopt"

#: Samples whose own flat-start minimisers join the nominal one as anchors of the continuation
#: solve (``data.lagrangian_solve=continuation``): the first ones of every dataset of the network,
#: so every worker computes the same anchors, whatever shard it labels and whatever the size.
ANCHOR_SAMPLES = 4

#: How much lower (relative) a candidate anchor's L_mu must be than what the anchors kept so far
#: reach from it by continuation, for it to add a basin.
ANCHOR_RTOL = 1e-6

#: 2: page checksums and manifest.json (files of schema 1 carry neither and are not reused)
SCHEMA_VERSION = 2


@dataclass
class DatasetSpec:
    """Everything that defines a dataset's content (its hash is the cache key), plus its size."""

    net: Network = field(repr=False)
    n_samples: int = 4000
    variation: float = 0.01
    seed: int = 0
    lagrangian_variants: tuple[str, ...] = ("faithful",)
    #: "soc" | "sdp": a rigorous bound (:mod:`acopfbench.certify.certificate`); False: none; True: the legacy
    #: non-rigorous IPOPT SOC bound (:data:`acopfbench.data.labelling.LEGACY_CERTIFICATE`)
    certificate: bool | str = "soc"
    discovery: dict = field(default_factory=lambda: DiscoverySettings().as_dict())
    acopf_options: dict = field(default_factory=lambda: dict(ACOPF_IPOPT_OPTIONS))
    warm_options: dict = field(default_factory=lambda: dict(WARM_START_OPTIONS))
    shard_size: int = 100
    #: how the Lagrangian targets are minimised: "flat" (each from the variant's fixed start) or
    #: "continuation" (from anchors, :func:`acopfbench.data.targets.lagrangian_targets`)
    lagrangian_solve: str = "flat"
    #: the load sampler (:mod:`acopfbench.data.samplers`); None: ``uniform_per_bus`` with ``variation``
    #: (the paper's draw, whose content, hence every key made before samplers existed, is unchanged;
    #: a ``UniformPerBus`` given here is held as its ``variation``)
    sampler: Sampler | None = None
    #: how each sample is labelled: None, by continuation of the nominal optima (the nominal global
    #: branch falling back to the flat start; every dataset made before this setting); an integer
    #: ``k >= 0``, from every start: each nominal optimum's continuation, the flat start and ``k``
    #: random starts, equal optima merged (:func:`acopfbench.data.labelling.label_samples`)
    random_starts: int | None = None
    #: the topology of each sample (:mod:`acopfbench.data.topology`); None: ``fixed`` (absent from the
    #: content, so every key made before topologies existed is unchanged)
    topology: Topology | None = None
    #: the elements the topology may take out (computed once per spec, :meth:`Topology.eligible`)
    eligible: np.ndarray | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self):
        if self.lagrangian_solve not in LAGRANGIAN_SOLVES:
            raise ConfigError(f"data.lagrangian_solve={self.lagrangian_solve!r}: valid: {', '.join(LAGRANGIAN_SOLVES)}")
        check_count("data.n_samples", self.n_samples)
        check_count("data.shard_size", self.shard_size)
        self.certificate = certificate_choice(self.certificate)
        if self.random_starts is not None:
            k = self.random_starts
            if isinstance(k, bool) or not isinstance(k, int) or k < 0:
                raise ConfigError(f"data.random_starts={k!r}: expected an integer >= 0 (random starts per sample, "
                                  f"besides the flat start and the nominal optima), or null (continuation only)")
        if isinstance(self.sampler, UniformPerBus):  # the paper's sampler is held as ``variation`` alone
            self.variation, self.sampler = self.sampler.variation, None
        if self.sampler is None:
            if not 0 <= self.variation < 1:
                raise ConfigError(f"data.variation={self.variation!r}: the per-bus load factor is U(1 - v, 1 + v), "
                                  f"so v must be in [0, 1)")
        else:
            self.sampler.check()
        if self.topology is not None and not self.topology.varies:
            self.topology = None  # ``fixed`` is held as None, as the paper's sampler is held as ``variation``
        if self.topology is not None:
            self.topology.check()
            self.eligible = self.topology.check_network(self.net)
            if self.lagrangian_variants:
                raise ConfigError(f"data.lagrangian_variants={list(self.lagrangian_variants)}: the partial Lagrangian "
                                  f"takes no topology yet, so a dataset with data.topology={self.topology.name} has no "
                                  f"Lagrangian targets: data.lagrangian_variants=[]")

    @property
    def sample_topology(self) -> Topology:
        """The topology of the samples (``fixed`` by default)."""
        return self.topology if self.topology is not None else FIXED

    def outages(self, indices) -> tuple[np.ndarray, np.ndarray]:
        """``(br_out, gen_out)``, each (len(indices),) of internal indices (-1: none), of the sample
        ``indices`` (the topology's draw)."""
        return self.sample_topology.draw(self.net, indices, self.seed, self.eligible)

    @property
    def load_sampler(self) -> Sampler:
        """The sampler that draws this dataset's loads (``uniform_per_bus`` with ``variation`` by default)."""
        return self.sampler if self.sampler is not None else UniformPerBus(variation=self.variation)

    def loads(self, indices):
        """Loads (pd, qd), each (len(indices), n_bus) p.u., of the sample ``indices`` (the sampler's draw)."""
        return self.load_sampler.draw(self.net.pd, self.net.qd, indices, self.seed)

    def content(self) -> dict:
        """The content-defining settings (JSON-serialisable)."""
        return {
            "schema": SCHEMA_VERSION,
            "package_version": __version__,
            "network": self.net.fingerprint(),
            "case": self.net.name,
            "sampler": self.load_sampler.content(self.seed),
            "acopf_options": self.acopf_options,
            "warm_options": self.warm_options,
            "certificate": self.certificate,
            "relaxation": self._relaxation_content(),
            "discovery": self.discovery,
            "shard_size": self.shard_size,
        } | ({"modifications": self.net.modifications} if self.net.modifications else {}) | (
            {"topology": self.topology.content(self.net, self.seed, self.eligible)} if self.topology is not None
            else {}) | (
            {"label_starts": {"continuation": True, "flat": True, "random": self.random_starts,
                              "random_sigma": "acopfbench.opf.start.RANDOM_START_SIGMA",
                              # 2: no flat retry of the global branch (the flat start is a start);
                              # a load the relaxation proves infeasible first runs no start
                              "version": 2}}
            if self.random_starts is not None else {})

    @property
    def every_start(self) -> bool:
        """Each sample labelled from every start (``random_starts`` set), not by continuation alone."""
        return self.random_starts is not None

    @property
    def certificate_kind(self) -> str:
        """"soc", "sdp", "soc_ipopt" (the legacy bound of ``certificate=True``) or "" (none)."""
        if self.certificate is True:
            return LEGACY_CERTIFICATE
        return self.certificate or ""

    def _relaxation_content(self):
        if self.certificate is True:  # the legacy bound: its historical content, so old caches keep their key
            return _relaxation_settings()
        if not self.certificate:
            return None
        from acopfbench.certify.conic import relaxation_settings
        return {**relaxation_settings(self.certificate), "formulation_version": RELAXATION_VERSION}

    def key(self) -> str:
        """Cache key of the labels (ACOPF branches and certificates); Lagrangian targets have their own."""
        return _hash(self.content(), 16)

    def variant_content(self, variant: str) -> dict:
        if variant not in lagrangian.VARIANTS:
            raise ValueError(f"unknown Lagrangian variant {variant!r}; valid: {', '.join(lagrangian.VARIANTS)}")
        out = {"labels": self.key(), "variant": variant, "settings": _jsonable(lagrangian.VARIANTS[variant]),
               "ipopt": lagrangian.LAGRANGIAN_IPOPT_OPTIONS}
        if self.lagrangian_solve != "flat":  # absent for the flat solve: its keys keep their value
            out["solve"] = {"kind": self.lagrangian_solve, "anchor_samples": ANCHOR_SAMPLES,
                            "anchor_rtol": ANCHOR_RTOL, "options": lagrangian.CONTINUATION_OPTIONS}
        return out
        # lagrangian.LAGRANGIAN_VERSION joins this content when a dataset can choose the split solve
        # (opt-in, not a dataset setting yet): the default joint solve gives the targets as before

    def variant_key(self, variant: str) -> str:
        """Cache key of one variant's Lagrangian targets (covers the labels' key)."""
        return _hash(self.variant_content(variant), 12)


def _hash(content: dict, n: int) -> str:
    """First ``n`` hex digits of the SHA-256 of ``content`` as sorted-key JSON."""
    return hashlib.sha256(json.dumps(content, sort_keys=True, default=str).encode()).hexdigest()[:n]


def _relaxation_settings() -> dict:
    return {"kind": "soc_jabr", "ipopt": relaxation.SOC_IPOPT_OPTIONS, "version": RELAXATION_VERSION}


def _jsonable(obj):
    return json.loads(json.dumps(obj, default=lambda o: list(o) if isinstance(o, tuple) else str(o)))
