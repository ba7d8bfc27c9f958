"""The run settings checked before any work: every value of a composed run config that no run can
serve, refused with the key, the value and what is expected (one pass, before the network is read,
the dataset built or anything trained; the keys no schema knows are the entry points' check,
:mod:`acopfbench.app.settings`)."""

from __future__ import annotations

from acopfbench.core import checks
from acopfbench.core.errors import ConfigError
from acopfbench.data.checks import (LAGRANGIAN_SOLVES, LOCAL_SHORTFALL, certificate_choice, check_count, check_local_frac,
                                    check_test_frac, min_samples)
from acopfbench.discovery.settings import DiscoverySettings
from acopfbench.opf.start import BASELINE_KINDS

#: ``parallel.backend``: joblib's local processes or a Dask cluster.
BACKENDS = ("loky", "dask")


def check_run_settings(cfg, n_samples: int | None = None) -> None:
    """Refuse, before any work, settings no run can serve (each a :class:`ConfigError` naming the
    key, the value and what is expected): ``seed`` and ``data.seed`` not integers >= 0;
    ``local_frac`` outside [0, 1]; the ``data`` group (:func:`check_data_settings`); a
    ``solver.baselines`` entry that is no baseline start (:data:`acopfbench.opf.start.BASELINE_KINDS`);
    ``parallel``; and ``data.n_samples`` (or the resolved size ``n_samples``) too small for a
    training and a test split.  The ``model``, ``method`` and ``solver.ipopt`` values are checked by
    :func:`check_run_values`, which imports torch and IPOPT."""
    checks.integer("seed", cfg.seed, lo=0)
    check_local_frac(cfg.local_frac)
    tf = check_data_settings(cfg.data)
    bad = [b for b in (cfg.solver.baselines or []) if b not in BASELINE_KINDS]
    if bad:
        raise ConfigError(f"solver.baselines={list(cfg.solver.baselines)}: {bad[0]!r} is no paired baseline; "
                          f"expected a list of {', '.join(BASELINE_KINDS)}")
    checks.choice("parallel.backend", cfg.parallel.backend, BACKENDS)
    if not isinstance(cfg.parallel.n_jobs, int) or isinstance(cfg.parallel.n_jobs, bool) or cfg.parallel.n_jobs == 0:
        raise ConfigError(f"parallel.n_jobs={cfg.parallel.n_jobs!r}: expected an integer other than 0 "
                          f"(the number of processes; -1: one per core)")
    check_size(cfg.data.n_samples if n_samples is None else n_samples, tf)


def check_size(n_samples, test_frac: float) -> None:
    """``data.n_samples`` (or the case's resolved size) large enough for a training and a test split."""
    if n_samples is not None:
        need = min_samples(test_frac)
        if int(n_samples) < need:
            raise ConfigError(
                f"data.n_samples={n_samples}: too few loads for a training and a test split with "
                f"data.test_frac={test_frac} (round({test_frac} * n) test loads, the rest training); expected "
                f"data.n_samples >= {need}")


#: Digests of the composed configs whose settings pass (:func:`check_run`) has run in this process.
_CHECKED: set[str] = set()


def check_run(cfg) -> None:
    """A run's settings pass, :func:`check_run_settings` then :func:`check_run_values`, once per
    composed config: the entry point runs it before anything is loaded, and the run layer's later
    call on the same (unchanged) config returns at once.  The checks are functions of the config's
    content, so its digest is the memo's key; a config changed since (``data.source`` adopting the
    folder's settings) is checked again."""
    import hashlib
    import json

    from omegaconf import OmegaConf
    c = OmegaConf.to_container(cfg, resolve=True) if OmegaConf.is_config(cfg) else cfg
    digest = hashlib.sha1(json.dumps(c, sort_keys=True, default=str).encode()).hexdigest()
    if digest in _CHECKED:
        return
    check_run_settings(cfg)
    check_run_values(cfg)
    _CHECKED.add(digest)


def data_sampler(data, variation: float | None = None, which: str = "sampler"):
    """The checked load sampler of ``data.sampler`` (:func:`acopfbench.data.samplers.make_sampler`),
    ``uniform_per_bus``'s null variation as ``variation`` (the case's default; its class default when
    None, for checking before the case is known).  ``which="test_sampler"``: the sampler of
    ``data.test_sampler`` (the test loads' own, out of distribution), each refusal naming
    ``data.test_sampler.<key>`` (a name alone is that sampler with its defaults); None where it is
    null (the test loads are the dataset's own split)."""
    from omegaconf import OmegaConf

    from acopfbench.data.samplers import make_sampler
    node = data.get(which)
    if node is None and which != "sampler":
        return None
    node = {} if node is None else node
    d = OmegaConf.to_container(node, resolve=True) if OmegaConf.is_config(node) else node
    if isinstance(d, str) and which != "sampler":
        d = {"name": d}  # a name alone: that sampler with its defaults (data.test_sampler=glocal)
    if not isinstance(d, dict):
        raise ConfigError(f"data.{which}={d!r}: expected a sampler mapping, its name and parameters as in "
                          f"data.sampler (e.g. data.{which}={{name: glocal, l: 0.8, u: 1.2}} or "
                          f"+data/sampler@data.{which}=glocal), or null")
    d = dict(d)
    if d.get("name", "uniform_per_bus") == "uniform_per_bus" and d.get("variation") is None and variation is not None:
        d["variation"] = variation
    return make_sampler(d, key=f"data.{which}")


def data_topology(data):
    """The checked topology of ``data.topology`` (:func:`acopfbench.data.topology.make_topology`;
    absent or null: ``fixed``), each refusal naming ``data.topology.<key>``."""
    from omegaconf import OmegaConf

    from acopfbench.data.topology import make_topology
    node = data.get("topology")
    d = OmegaConf.to_container(node, resolve=True) if OmegaConf.is_config(node) else node
    if isinstance(d, str):
        d = {"name": d}  # a name alone: that topology (data.topology=n-1 where the group is not used)
    if d is not None and not isinstance(d, dict):
        raise ConfigError(f"data.topology={d!r}: expected a topology mapping (data/topology=fixed|n-1|n-1-gen)")
    return make_topology(d)


def check_data_settings(data) -> float:
    """The ``data`` group: ``n_samples`` (None or >= 1), the load sampler and the test loads' one
    (``test_sampler``, None or a sampler: its class's checks), the ``topology`` (its class's checks),
    ``random_starts`` (None or >= 0),
    ``seed`` >= 0, ``test_frac`` in (0, 1), ``local_choice``, the Lagrangian variants, the
    certificate, ``lagrangian_solve``, ``shard_size`` >= 1 and ``discovery``; returns ``test_frac``."""
    from acopfbench.opf.lagrangian import VARIANTS
    checks.integer("data.n_samples", data.n_samples, none_ok=True)  # its lower bound: check_run_settings
    data_sampler(data)
    data_sampler(data, which="test_sampler")
    data_topology(data)
    checks.integer("data.random_starts", data.get("random_starts"), lo=0, none_ok=True)
    checks.integer("data.seed", data.seed, lo=0)
    tf = check_test_frac(data.test_frac)
    checks.choice("data.local_choice", data.local_choice, ("worst", "random"))
    checks.choice("data.local_shortfall", data.get("local_shortfall"), (None, *LOCAL_SHORTFALL))
    checks.boolean("data.keep_infeasible", data.get("keep_infeasible", False))
    for v in data.lagrangian_variants or []:
        checks.choice("data.lagrangian_variants", v, tuple(VARIANTS))
    certificate_choice(data.certificate)
    checks.choice("data.lagrangian_solve", data.lagrangian_solve, (None, *LAGRANGIAN_SOLVES))
    check_count("data.shard_size", data.shard_size)
    DiscoverySettings.from_dict(dict(data.discovery))
    return tf


def check_method_topology(cfg) -> None:
    """A method that neither takes the topology nor needs none (its class's ``takes_topology``,
    ``topology_agnostic``: :func:`acopfbench.learning.methods.registry.check_topology`) refused
    on a dataset whose topology varies (``data/topology=n-1``), in one line; a plugin's class is
    imported only where the topology varies.  A run's check (the ``acopfbench`` entry point's
    settings pass, then :func:`acopfbench.bench.experiment.run_job`), not the dataset tools' (they
    run no method)."""
    topology = data_topology(cfg.data)
    if not topology.varies:
        return
    from acopfbench.learning.methods.registry import check_topology, get_method
    check_topology(get_method(str(cfg.method.name)), str(cfg.method.name), topology.name)


def check_run_values(cfg) -> None:
    """The ``model`` group (:func:`acopfbench.learning.train_config.check_train_config`;
    ``model.seed`` is the run's ``seed``), the ``method`` group (its name, the settings it reads and
    their values, as its class declares them: :func:`acopfbench.learning.method_params.check_method`), the IPOPT options
    ``solver.ipopt`` (set on IPOPT itself: :func:`acopfbench.opf.ipopt_options.check_ipopt_options`)
    and the keys of ``modify`` (:func:`acopfbench.grid.modify.normalise`)."""
    from acopfbench.learning.method_params import check_method
    from acopfbench.learning.train_config import check_train_config
    from acopfbench.opf.acopf import ACOPF_IPOPT_OPTIONS
    from acopfbench.opf.ipopt_options import check_ipopt_options
    model = dict(cfg.model)
    if model.get("seed", cfg.seed) != cfg.seed:
        raise ConfigError(f"model.seed={model['seed']!r}: the networks are seeded with the run's seed={cfg.seed}; "
                          f"set seed={model['seed']} instead")
    check_train_config(model)
    check_method(dict(cfg.method))
    user = dict(cfg.solver.ipopt or {})
    if user:
        check_ipopt_options({**ACOPF_IPOPT_OPTIONS, **user})
    from acopfbench.grid.modify import normalise
    normalise(cfg.get("modify"))  # the modifications' keys (their values are checked on the network)
