"""The contract between a method and the harness (:func:`acopfbench.bench.harness.evaluate`);
the one-page version for plugin authors is ``docs/METHOD_CONTRACT.md``.

A method is built with its parameters and the run's :class:`Context`, then

1. ``fit(train)`` trains it on the training set and returns its training info (numbers become
   ``train_<key>`` metrics, ``curves`` the training curves);
2. ``predict(test)`` makes its prediction for every test load at once (timed: the per-load
   inference time) and returns a :class:`Prediction`.  ``test`` holds the test loads only
   (``sample``, ``pd``, ``qd``: no label), and IPOPT may not be called here; an ``oracle`` method
   is exempt from both.  The harness checks the prediction before any test load is solved
   (:func:`acopfbench.bench.contract.check_prediction`): one start per load, each ``None`` or a
   :class:`Start` of the problem's dimensions without NaN or inf, else the run fails;
3. ``solve_instance(i, row, pred)`` runs its final step on test load ``i`` and returns one
   :class:`InstanceRecord`.  The default solves the ACOPF from the predicted start
   ``pred.starts[i]`` with the run's IPOPT options; a missing start (``None``) is solved from the
   flat start instead and counted as a fallback.  A method whose final step is something else
   overrides it (``iterative``: several solves; ``baker2020``: a power flow, no ACOPF).

An exception raised in any of them fails the run with a message naming the method
(:class:`acopfbench.core.errors.MethodError`).

``kind`` says what the final step is and so which metrics describe the method
(:data:`acopfbench.bench.metrics.KINDS`): ``"acopf"`` (an ACOPF solve, the default) or
``"power_flow"`` (predicted set-points recovered by an AC power flow).

A method declares its parameters on its class, built in or plugin alike: ``param_defaults`` (each
parameter and its default) and ``param_checks`` (a parameter -> a check of its value, from
:mod:`acopfbench.core.checks`); its config ``conf/method/<name>.yaml`` lists the same keys with the
same defaults (``tests/test_method_registry.py`` holds them equal for every built-in method).  A built-in
method's parameters are keys of its ``method`` group (``method.variant=box``), a plugin's go under
``method.params``; the class checks both (:meth:`Method.check_params`), before any dataset is built.
What the method needs of the dataset beyond the labels (the Lagrangian targets of a variant) it says
in :meth:`Method.dataset_needs`.

**Topology.**  On a dataset whose topology varies (``data/topology=n-1``: one branch or generator
out per sample, :mod:`acopfbench.data.topology`) every test row carries its outage (``br_out``,
``gen_out``; -1 for none) and every ACOPF of it is solved under that outage (:func:`outage_of`,
the context's ACOPF built with the statuses as parameters).  A method says on its class whether it
may run there: ``takes_topology`` (it reads ``br_out``/``gen_out`` as inputs; no built-in yet) or
``topology_agnostic`` (its start depends on nothing learned on one topology: ``flat``, ``default``,
``random``, and the oracles ``oracle``, ``oracle_label``, whose starts are the test load's own
solution).  Any other method (a start regressed on the loads alone, a partial-Lagrangian method:
the Lagrangian takes no topology yet) is refused before any dataset is built, in one line
(:func:`acopfbench.learning.methods.registry.check_topology`).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from acopfbench.core.checks import nearest_hint
from acopfbench.core.errors import ConfigError
from acopfbench.opf.acopf import ACOPF, SolveResult
from acopfbench.opf.start import Start, StartError, default_start, flat_start, primal_start, random_start
from acopfbench.opf.start import BASELINE_KINDS
from acopfbench.learning.train_config import TrainConfig
from acopfbench.grid.network import Network
from acopfbench.grid.outage import Outage

@dataclass
class Context:
    """Built once per run: the network, its pre-built NLPs and the run's settings."""

    net: Network
    acopf: ACOPF
    seed: int = 0
    train: TrainConfig = field(default_factory=TrainConfig)
    ipopt_options: dict = field(default_factory=dict)  # harness options on top of the defaults
    lagrangians: dict = field(default_factory=dict)  # variant -> PartialLagrangian (built on demand)
    topology: str = "fixed"  # the dataset's topology (data.topology.name); n-1, n-1-gen: one element out per row

    def lagrangian(self, variant: str):
        if variant not in self.lagrangians:
            from acopfbench.opf.lagrangian import make_lagrangian
            self.lagrangians[variant] = make_lagrangian(self.net, variant)
        return self.lagrangians[variant]


@dataclass
class Prediction:
    """A method's output for the test loads: one start per load (None: no usable start) and
    whatever else its final step needs (``extra``)."""

    starts: list
    inference_time_s: float  # wall time of the prediction step for all loads (batched)
    extra: dict = field(default_factory=dict)


def solve_columns(prefix: str, res: SolveResult) -> dict:
    """The per-instance columns of one ACOPF solve: status, success, objective ($/h; NaN unless
    it succeeded), IPOPT iterations and IPOPT's own time (s), each name after ``prefix``."""
    return {f"{prefix}status": res.status, f"{prefix}success": bool(res.success),
            f"{prefix}objective": res.objective if res.success else np.nan,
            f"{prefix}iterations": res.iterations, f"{prefix}time_s": res.solve_time_s}


@dataclass
class InstanceRecord:
    """A method's outcome on one test load: the method's columns of its row in
    ``instances.parquet`` (:meth:`columns`; ``record[name]`` reads one of them).

    ``result`` is the final ACOPF solve (None for a method that ends without one); ``time_s`` and
    ``iterations`` replace its IPOPT time and iterations where the method charges more than that
    solve (the sums over several solves).  ``start`` is the start ``result`` was solved from: a
    paired baseline with the same start and options reuses ``result`` instead of repeating the
    solve; ``start_kind`` names the start where ``start`` is not given.  ``extra`` holds the
    method's own columns."""

    result: SolveResult | None = None
    start: Start | None = None
    fallback: bool = False  # the prediction held NaN or inf: solved from flat instead
    time_s: float | None = None
    iterations: int | None = None
    start_kind: str | None = None
    extra: dict = field(default_factory=dict)

    def columns(self) -> dict:
        cols: dict = {"fallback": self.fallback}
        if self.result is not None:
            cols.update(solve_columns("", self.result))
            if self.time_s is not None:
                cols["time_s"] = self.time_s
            if self.iterations is not None:
                cols["iterations"] = self.iterations
        cols.update(self.extra)
        if self.start_kind is not None or self.start is not None:
            cols["start_kind"] = self.start_kind if self.start_kind is not None else self.start.kind
        if self.start is not None:
            cols["start_options"] = json.dumps(self.start.options, sort_keys=True)
        return cols

    def __getitem__(self, name: str):
        return self.columns()[name]

    def reuses(self, start: Start) -> SolveResult | None:
        """``result`` when it was solved from ``start`` (same point, no duals, no options of its
        own; IPOPT would repeat the same solve), else None."""
        if self.result is None or self.start is None:
            return None
        return self.result if _same_start(self.start, start) else None


def _same_start(a: Start, b: Start) -> bool:
    return (a.lam_x0 is None and a.lam_g0 is None and not a.options and b.lam_x0 is None and b.lam_g0 is None
            and not b.options and np.array_equal(a.x0, b.x0))


def paired_random_start(nlp, run_seed: int, sample: int) -> Start:
    """The random Gaussian start of a test load: seed ``1_000_003 * run_seed + sample``, the same for
    the ``random`` method and the paired baseline."""
    return random_start(nlp, seed=1_000_003 * run_seed + int(sample))


def baseline_start(nlp, name: str, run_seed: int, sample: int) -> Start:
    """The start of the paired baseline ``name`` (:data:`BASELINE_KINDS`: ``flat``, ``default``,
    IPOPT's own, or ``random``) for test load ``sample``."""
    if name == "flat":
        return flat_start(nlp)
    if name == "default":
        return default_start(nlp)
    if name == "random":
        return paired_random_start(nlp, run_seed, sample)
    raise ValueError(f"unknown paired baseline {name!r}; expected one of {', '.join(BASELINE_KINDS)}")


#: The keys of a method group that are no parameter of the method: its name, the harness's time
#: limit on it and the mapping of a plugin's parameters.
NOT_PARAMS = ("name", "timeout_s", "params")


class Method:
    """Interface: ``fit(train)``, ``predict(test)``, then ``solve_instance`` per test load (see the
    module's docstring for the contract)."""

    name = "method"
    kind = "acopf"  # the final step: which metrics describe the method (acopfbench.bench.metrics.KINDS)
    oracle = False  # True: reads the test labels and may solve test loads in predict (a bound, not a method)
    # the method's parameters and their defaults (a built-in's: keys of its method group; a plugin's:
    # method.params); None: undeclared, unchecked (a plugin's choice; every built-in declares them)
    param_defaults: dict | None = None
    param_checks: dict = {}  # parameter -> check(key, value) -> None (acopfbench.core.checks), where it has one
    curve_prefix = ""  # before the model names in the training curves (curve.<prefix>nn1.train_loss)
    #: True: reads each row's outage (``br_out``, ``gen_out``) as an input, so it may run where the
    #: topology varies per sample (module docstring)
    takes_topology: bool = False
    #: True: its start depends on nothing learned on one topology (flat, default, random, the
    #: oracles), so it may run where the topology varies, solved under each row's outage
    topology_agnostic: bool = False

    @classmethod
    def given_params(cls, group: Mapping) -> dict:
        """The parameters set in the method group ``group`` (its keys but ``name``, ``timeout_s``
        and ``params``, then those of ``params``), by the dotted key they were given under."""
        own = {f"params.{k}": v for k, v in dict(group.get("params") or {}).items()}
        return {**{k: v for k, v in group.items() if k not in NOT_PARAMS}, **own}

    @classmethod
    def resolve_params(cls, group: Mapping) -> dict:
        """The parameters the method is built with: ``param_defaults`` where declared, then the
        parameters set in the method group ``group`` (None kept: a parameter set to null)."""
        given = {k.rpartition(".")[2]: v for k, v in cls.given_params(group).items()}
        return {**(cls.param_defaults or {}), **given}

    @classmethod
    def check_params(cls, group: Mapping, key: str = "method") -> None:
        """Refuse, before any work, a parameter this method does not declare (where it declares
        ``param_defaults``) or a value its ``param_checks`` refuse: a :class:`ConfigError` naming the
        key (``method.variant``, ``method.params.k``)."""
        known = cls.param_defaults
        for k, v in cls.given_params(group).items():
            p = k.rpartition(".")[2]
            if known is not None and p not in known:
                raise ConfigError(f"{key}.{k}={v!r}: not a setting of method={group.get('name', cls.name)} "
                                  f"(its settings: {', '.join(sorted(known)) or 'none'}){nearest_hint(p, known)}")
            cls.check_value(f"{key}.{k}", p, v)

    @classmethod
    def check_value(cls, key: str, param: str, value) -> None:
        """The check of parameter ``param`` (:attr:`param_checks`), where it has one."""
        check = cls.param_checks.get(param)
        if check is not None:
            check(key, value)

    @classmethod
    def dataset_needs(cls, params: Mapping) -> dict:
        """What the dataset must hold for this method with parameters ``params`` (resolved, as it is
        built with): ``{"lagrangian_variants": [...]}`` for the partial-Lagrangian targets of those
        variants, computed with the labels; nothing (``{}``) by default."""
        return {}

    def __init__(self, params: dict, ctx: Context):
        self.params = {**(type(self).param_defaults or {}), **dict(params or {})}
        for k, v in self.params.items():
            type(self).check_value(f"method.{k}", k, v)
        self.ctx = ctx
        self.training_info: dict = {}
        self.models: dict = {}

    def fit(self, train: pd.DataFrame) -> dict:
        return {}

    def predict(self, test: pd.DataFrame) -> Prediction:
        raise NotImplementedError

    def solve_instance(self, i: int, row, pred: Prediction) -> InstanceRecord:
        """The ACOPF of test load ``row`` from ``pred.starts[i]`` with the run's IPOPT options (the
        start may add options of its own); no start (``None``): the flat start, counted as a
        fallback (the harness has refused a start holding NaN or inf before; one that reaches here
        is treated as missing)."""
        nlp = self.ctx.acopf
        st = pred.starts[i]
        if st is not None:
            try:
                nlp.check_start(st)
            except StartError:
                st = None
        fallback = st is None
        if fallback:
            st = flat_start(nlp)
        res = nlp.solve(row.pd, row.qd, start=st, options=self.ctx.ipopt_options, outage=outage_of(row))
        return InstanceRecord(result=res, start=st, fallback=fallback)

    def start_from_voltages(self, vm, va, pd_, qd_, kind, options=None) -> Start | None:
        """Primal start at predicted voltages (pg, qg completed from the power-flow equations);
        ``None`` when the prediction holds NaN or inf (the harness then falls back to flat)."""
        vm, va = np.asarray(vm, float), np.asarray(va, float)
        if not (np.all(np.isfinite(vm)) and np.all(np.isfinite(va))):
            return None
        return primal_start(self.ctx.acopf, vm, va, pd=pd_, qd=qd_, kind=kind, options=options)


def outage_of(row) -> Outage | None:
    """The outage of a test row (its ``br_out``, ``gen_out``: a dataset whose topology varies), None
    for a row without them (a fixed topology)."""
    br, gen = getattr(row, "br_out", None), getattr(row, "gen_out", None)
    if br is None and gen is None:
        return None
    return Outage(branch=int(-1 if br is None else br), gen=int(-1 if gen is None else gen))


def loads_matrix(df: pd.DataFrame) -> np.ndarray:
    """Inputs (pd, qd) of every row as one (n, 2 n_bus) array (p.u.)."""
    return np.hstack([np.stack(df["pd"].to_numpy()), np.stack(df["qd"].to_numpy())])


def col(df: pd.DataFrame, name: str) -> np.ndarray:
    return np.stack([np.asarray(v, float) for v in df[name].to_numpy()])
