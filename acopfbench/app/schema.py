"""Structured-config schemas (Hydra 1.3): a wrong key or type fails at start-up, before any solve
(and a key added with ``+``/``++`` that no schema here knows, in :mod:`acopfbench.app.settings`).

The primary config ``conf/config.yaml`` starts from :class:`RunConfig` (registered as
``base_config``); its groups mirror the modules: ``method/``, ``model/``, ``data/``, ``solver/``,
``tracking/``, ``parallel/``, and ``experiment/`` files that hold only their differences.

``case`` is a plain string key, not a config group, so ``case=118`` (which Hydra would refuse as an
integer override of a group) works; it names a bundled network or a path to a MATPOWER file.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Optional

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING

from acopfbench.discovery.settings import DiscoverySettings
from acopfbench.learning.train_config import TrainConfig


@dataclass
class MethodConfig:
    """The keys every ``method`` group has.  The rest of a group are the method's own parameters,
    with their defaults, as ``conf/method/<name>.yaml`` lists them: no schema here knows them, the
    method's class declares and checks them (``param_defaults``, ``param_checks``:
    :meth:`acopfbench.learning.methods.base.Method.check_params`, before any work), so the
    ``method`` node of :class:`RunConfig` is an open mapping that starts from these keys."""

    name: str = "lagrangian"
    # any method: the most seconds its fit and predict may take together (None: no limit); past it
    # the run fails (acopfbench/bench/contract.py, TimeLimit)
    timeout_s: Optional[float] = None
    # a plugin's own parameters (docs/METHOD_CONTRACT.md): its config's ``params:`` mapping,
    # checked against the class's ``param_defaults`` where it declares them
    params: dict[str, Any] = field(default_factory=dict)


def method_group() -> dict[str, Any]:
    """The ``method`` node's start (:class:`MethodConfig`'s keys), before its group's file is merged."""
    return dataclasses.asdict(MethodConfig())


#: The ``model`` group's schema is the training configuration itself.
ModelConfig = TrainConfig


#: The ``data.discovery`` group's schema is the discovery's settings themselves.
DiscoveryConfig = DiscoverySettings


@dataclass
class DataConfig:
    n_samples: Optional[int] = None  # None: the case's default (case_defaults)
    # the load sampler (conf/data/sampler/, acopfbench/data/samplers.py): its name and parameters,
    # checked by the sampler's class; uniform_per_bus's variation None: the case's default
    sampler: dict[str, Any] = field(default_factory=dict)  # filled by the data/sampler group (uniform_per_bus)
    # the test loads' own sampler (out of distribution), a mapping of data.sampler's schema:
    # data.test_sampler={name: glocal, l: 0.8, u: 1.2}, +data/sampler@data.test_sampler=glocal (the
    # group's file, then data.test_sampler.u=...) or a name alone; None: the test loads are the
    # dataset's own split (acopfbench/bench/run_data.py, ood_spec).  Any, not a dict type:
    # OmegaConf cannot merge a mapping into a None-valued Optional[Dict] node
    test_sampler: Any = None
    # the topology of each sample (conf/data/topology/, acopfbench/data/topology.py): fixed (the
    # default) | n-1 (one branch out per sample) | n-1-gen (one generator out), checked by its class
    topology: dict[str, Any] = field(default_factory=dict)  # filled by the data/topology group (fixed)
    # None: continuation labelling (uniform_per_bus) or every start, 0 random (the wide samplers); k: every start, k random
    random_starts: Optional[int] = None
    seed: int = 0
    test_frac: float = 0.1
    local_choice: str = "worst"
    # too few training samples with a local solution for local_frac: shrink (the share exact on a
    # smaller training set) | keep (every one labelled local, the achieved share logged); None:
    # shrink for uniform_per_bus, keep for the wide samplers (acopfbench.data.checks.LOCAL_SHORTFALL)
    local_shortfall: Optional[str] = None
    keep_infeasible: bool = False  # hand the infeasible / failed samples to the method apart (never evaluated)
    lagrangian_variants: list[str] = field(default_factory=lambda: ["faithful"])
    certificate: Any = "soc"  # soc | sdp (rigorous bounds) | false | true (legacy IPOPT SOC, not rigorous)
    lagrangian_solve: Optional[str] = None  # flat | continuation; None: the case's default
    shard_size: int = 100
    cache_dir: Optional[str] = None  # None: runs/datasets (or $ACOPFBENCH_CACHE)
    source: Optional[str] = None  # an exported dataset folder (acopfbench-export) to run on instead of the cache
    source_sha256: Optional[str] = None  # the SHA-256 of that folder's SHA256SUMS (acopfbench-export prints it): pins it
    discovery: DiscoveryConfig = field(default_factory=DiscoveryConfig)


@dataclass
class SolverConfig:
    ipopt: dict[str, Any] = field(default_factory=dict)  # on top of acopf.ACOPF_IPOPT_OPTIONS
    baselines: list[str] = field(default_factory=lambda: ["flat", "random"])


@dataclass
class TrackingConfig:
    enabled: bool = True
    uri: str = "sqlite:///runs/mlflow.db"
    experiment: str = "acopfbench"
    artifact_location: Optional[str] = None  # None: runs/mlartifacts
    # a job whose configuration matches a FINISHED run of the experiment is skipped (its metrics
    # reused): a rerun of an interrupted sweep runs only what is missing
    skip_finished: bool = False


@dataclass
class ParallelConfig:
    backend: str = "loky"  # loky (local processes) | dask
    n_jobs: int = -1
    scheduler_address: Optional[str] = None


@dataclass
class ExportConfig:
    """``acopfbench-export``: where to write the dataset's folder and what its card states (the
    split is the run's: ``seed``, ``data.test_frac``, ``model.val_frac``)."""

    dir: Optional[str] = None  # the folder to write (required)
    license: str = "mit"  # the labels' licence (a Hugging Face id: mit, cc-by-4.0, cc-by-sa-4.0, cc0-1.0, odc-by)
    version: str = "1.0.0"  # the dataset's version (the card's changelog and errata refer to it)
    rows_per_file: int = 50000  # most rows per Parquet file (a split of more rows is sharded)


@dataclass
class CaseDefaults:
    """A network's dataset size and load variation where ``data.n_samples`` / ``data.variation``
    are null; the values live in ``conf/config.yaml`` only (``case_defaults``, ``other_case_defaults``)."""

    n_samples: int = MISSING
    variation: float = MISSING
    lagrangian_solve: str = "flat"  # how the Lagrangian targets are minimised (data.lagrangian_solve)


@dataclass
class RunConfig:
    case: str = "22"
    #: network modifications (acopfbench.grid.modify), e.g. 'modify=[{vm: [0.9, 1.1]}]'
    modify: list[Any] = field(default_factory=list)
    local_frac: float = 0.0
    seed: int = 0
    # the method's name, timeout_s, params and its own parameters (an open mapping: MethodConfig)
    method: dict[str, Any] = field(default_factory=method_group)
    model: ModelConfig = field(default_factory=ModelConfig)
    data: DataConfig = field(default_factory=DataConfig)
    solver: SolverConfig = field(default_factory=SolverConfig)
    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    parallel: ParallelConfig = field(default_factory=ParallelConfig)
    export: ExportConfig = field(default_factory=ExportConfig)
    case_defaults: dict[str, CaseDefaults] = field(default_factory=dict)  # per network name
    other_case_defaults: CaseDefaults = field(default_factory=CaseDefaults)  # any other network
    progress: Optional[bool] = None  # None: a bar when stderr is a terminal
    grid: list[dict[str, Any]] = field(default_factory=list)  # experiment=paper: the jobs of the grid
    grid_point: Optional[int] = None  # experiment=paper: which job of ``grid`` this run is
    # free-form values kept with the run (its config.yaml and MLflow params), never read by the code:
    # ``++extra.note=baseline``; any other key no schema here knows is refused (acopfbench/app/settings.py)
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass
class ReportSettings:
    out_dir: str = "reports"
    experiment: str = "acopfbench"
    sweep: Optional[str] = None  # restrict to sweeps: parent run ids or names, comma-separated; None: all
    n_boot: int = 1000  # bootstrap replicates of each interval over seeds and test loads (acopfbench/reporting/intervals.py)
    level: float = 0.95  # the intervals' confidence level
    boot_seed: int = 0  # seed of the bootstrap (the report is reproducible from the same runs)
    # all | paper (REPORT.md and its figures) | leaderboard (LEADERBOARD.md and its figure) |
    # regime_map (REGIME_MAP.md and its figure: global rates against the load factor)
    kind: str = "all"
    min_seeds: int = 5  # the leaderboard marks a cell with fewer seeds, and lists it as missing
    bins: int = 8  # the regime map's equal-width load-factor bins per network (acopfbench/reporting/regime_map.py)


@dataclass
class ReportConfig:
    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    report: ReportSettings = field(default_factory=ReportSettings)


@dataclass
class AtlasConfig:
    """The settings of ``python -m acopfbench.atlas`` (``key=value`` arguments)."""

    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    report: ReportSettings = field(default_factory=ReportSettings)
    certify: bool = True  # certify each network's global at nominal load (SOC, then chordal SDP)


def register() -> None:
    cs = ConfigStore.instance()
    cs.store(name="base_config", node=RunConfig)
    cs.store(name="base_report", node=ReportConfig)
