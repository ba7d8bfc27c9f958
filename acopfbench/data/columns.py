"""The schema of an exported dataset (:mod:`acopfbench.data.export`): every column of its three
tables with its type, unit and meaning, written once here and carried into the Parquet files (Arrow
field metadata ``unit``, ``description``, ``length``), the data card's column tables and its
``dataset_info.features`` (Hugging Face ``datasets``), and the Croissant record sets.

Tables: ``samples`` (one row per sampled load), ``solutions`` (one row per sample and branch, the
Lagrangian targets of each variant joined in) and ``branches`` (the nominal optima).  Array columns
have a fixed length, named by a dimension of :func:`dimensions` (``n_bus``, ``n_gen``, ``nx``,
``ng``, ...): ``fixed_size_list<float64>[n]`` in Arrow, NaN-padded where a solve returned nothing.
A frame column that no :class:`Column` documents is refused (:func:`table_columns`), so nothing
ships undocumented.

Imports numpy and pyarrow only (the views over an exported folder use it without the solver stack).
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import pyarrow as pa

#: Version of the exported layout and schema (semantic versioning; the card's changelog).
FORMAT_VERSION = "1.0.0"

TABLES = ("samples", "solutions", "branches")

#: Splits of the samples and solutions tables, in the order the files list them; ``branches``
#: has the one split ``nominal``.
SPLITS = ("train", "validation", "test", "no_global")
BRANCH_SPLIT = "nominal"

_ARROW = {"int64": pa.int64(), "int8": pa.int8(), "float64": pa.float64(), "bool": pa.bool_(),
          "string": pa.string()}

PU = "p.u. (on baseMVA)"
PER_PU = "$/h per p.u."


@dataclass(frozen=True)
class Column:
    """One column: its name, element type (``int64``, ``int8``, ``float64``, ``bool``, ``string``),
    unit (``-`` for none), meaning, and for an array its length's dimension name."""

    name: str
    dtype: str
    unit: str
    description: str
    length: str | None = None

    def arrow_type(self, dims: dict[str, int]) -> pa.DataType:
        t = _ARROW[self.dtype]
        return pa.list_(t, int(dims[self.length])) if self.length else t

    def field(self, dims: dict[str, int]) -> pa.Field:
        """The Arrow field, its unit, description and length name in the field metadata."""
        meta = {"unit": self.unit, "description": self.description}
        if self.length:
            meta["length"] = self.length
        return pa.field(self.name, self.arrow_type(dims), metadata=meta)

    def feature(self, dims: dict[str, int]) -> dict:
        """The column in ``dataset_info.features`` (Hugging Face YAML: ``sequence`` + ``length``
        for a fixed-length array, read as ``List(..., length=n)`` by ``datasets`` >= 4)."""
        if self.length:
            return {"name": self.name, "sequence": self.dtype, "length": int(dims[self.length])}
        return {"name": self.name, "dtype": self.dtype}


def _c(name, dtype, unit, description, length=None) -> Column:
    return Column(name, dtype, unit, description, length)



SAMPLES = (
    _c("sample", "int64", "-", "Load sample index k: the per-bus load factors are numpy.random.default_rng([sampler "
       "seed, k]).uniform(1 - v, 1 + v, n_bus), the same factor on pd and qd of a bus."),
    _c("split", "string", "-", "Split of the sample: train, validation, test (as acopfbench's training_set draws them "
       "for the card's seed and test_frac; validation is the training rows the models hold out for early stopping) "
       "or no_global (no global label)."),
    _c("draw", "int64", "-", "Position of the sample in the seeded permutation of the samples with a global label: "
       "test holds draws 0 .. n_test - 1, train and validation the rest (their order is the training set's row "
       "order); -1 in no_global."),
    _c("pd", "float64", PU, "Active load of each bus (internal bus order).", "n_bus"),
    _c("qd", "float64", PU, "Reactive load of each bus (internal bus order).", "n_bus"),
    _c("br_status", "int8", "-", "1 where the row of the network file's branch table is in service (all rows in this "
       "version).", "n_branch_file"),
    _c("gen_status", "int8", "-", "1 where the row of the network file's gen table is in service (all rows in this "
       "version).", "n_gen_file"),
    _c("n_ok", "int64", "-", "Number of branches (nominal optima continued to this load) with status ok."),
    _c("global_branch", "int64", "-", "Branch of the global label (the cheapest ok solution); -1 where the nominal "
       "global branch 0 is not ok, so that no label of the sample is called global."),
    _c("f_global", "float64", "$/h", "Objective of the global label; NaN without one."),
)
CERTIFICATE = (
    _c("lower_bound", "float64", "$/h", "Lower bound on the ACOPF's optimum at this load from the relaxation "
       "cert_relaxation (rigorous where cert_rigorous); NaN where none was obtained."),
    _c("gap", "float64", "1", "(f_global - lower_bound) / f_global: the global label's optimality gap, proved where "
       "cert_rigorous."),
    _c("certified", "bool", "-", "gap <= certified_gap (the card's threshold, 1e-4): the global label is globally "
       "optimal to that relative tolerance."),
    _c("cert_relaxation", "string", "-", "soc (Jabr SOC) or sdp (chordal SDP), each bound proved from the conic dual "
       "in exact arithmetic; soc_ipopt: the legacy IPOPT SOC objective (not rigorous)."),
    _c("cert_rigorous", "bool", "-", "Whether lower_bound is proved (soc, sdp) rather than a solver's approximate "
       "optimum (soc_ipopt)."),
    _c("cert_status", "string", "-", "The relaxation solver's status."),
    _c("cert_time_s", "float64", "s", "Time of the relaxation's solve plus its proof."),
)
LEGACY_CERTIFICATE = (
    _c("soc_status", "string", "-", "Legacy bound: IPOPT's status on the SOC relaxation (as cert_status)."),
    _c("soc_time_s", "float64", "s", "Legacy bound: its solve time (as cert_time_s)."),
)

_LAM_P = ("Multiplier of the active power balance P_i(V) + pd_i - sum of pg at bus i = 0 in the Lagrangian "
          "f + lam_g'g + lam_x'x: positive where more load costs more; the LMP in $/MWh (MATPOWER's LAM_P) is "
          "lam_p / baseMVA.")
_STATE = "NaN-padded where the solve returned none."

SOLUTIONS = (
    _c("sample", "int64", "-", "Sample of the row (samples.sample)."),
    _c("split", "string", "-", "Split of the row's sample (samples.split)."),
    _c("branch", "int64", "-", "Nominal optimum continued to this load (branches.branch; 0 is the nominal global)."),
    _c("status", "string", "-", "ok; failed (IPOPT did not reach a feasible point, see ipopt_status); merged_with_<j> "
       "(the same KKT point as cheaper branch j: the branch vanished); landed_on_branch_<j> (a retry reached branch "
       "j's point, not its own)."),
    _c("ipopt_status", "string", "-", "IPOPT's return status."),
    _c("success", "bool", "-", "IPOPT converged to a point feasible to 1e-5 p.u. (FEASIBILITY_TOL; before the merge "
       "and landing checks)."),
    _c("attempt", "string", "-", "Start of the solve: warm (primal-dual continuation from the branch's nominal "
       "optimum), primal (its nominal voltages) or flat (branch 0 only)."),
    _c("label", "string", "-", "global (the sample's cheapest ok solution), local (another ok solution: proved "
       "suboptimal), none (not ok, or the sample has no global label)."),
    _c("objective", "float64", "$/h", "Generation cost at the returned point; NaN where the point is not finite."),
    _c("iterations", "int64", "-", "IPOPT iterations."),
    _c("solve_time_s", "float64", "s", "IPOPT's own wall time."),
    _c("max_violation", "float64", "p.u.", "Largest constraint or bound violation at the returned point."),
    _c("vm", "float64", "p.u.", "Voltage magnitude of each bus.", "n_bus"),
    _c("va", "float64", "rad", "Voltage angle of each bus.", "n_bus"),
    _c("pg", "float64", PU, "Active output of each generator (internal generator order).", "n_gen"),
    _c("qg", "float64", PU, "Reactive output of each generator.", "n_gen"),
    _c("lam_p", "float64", PER_PU, _LAM_P, "n_bus"),
    _c("lam_q", "float64", PER_PU, "Multiplier of the reactive power balance (sign as lam_p).", "n_bus"),
    _c("x", "float64", "rad, p.u.", "Full primal point [va (n_bus), vm (n_bus), pg (n_gen), qg (n_gen)] (layout x in "
       "the card); " + _STATE, "nx"),
    _c("lam_g", "float64", PER_PU, "Constraint multipliers [lam_p (n_bus), lam_q (n_bus), from-end flow limits "
       "(n_lim), to-end flow limits (n_lim), angle-difference limits (n_ang)] (layout lam_g in the card); "
       + _STATE, "ng"),
    _c("lam_x", "float64", "$/h per unit of x", "Bound multipliers of x (layout x): negative at an active lower bound, "
       "positive at an active upper bound; " + _STATE, "nx"),
)
SOLUTION_BOUNDS = (
    _c("bound_gap", "float64", "1", "(objective - lower_bound) / objective: an upper bound on this solution's "
       "suboptimality; NaN where not ok or no bound."),
    _c("suboptimality_at_least", "float64", "1", "(objective - f_global) / objective: a lower bound on its "
       "suboptimality, > 0 for a local label (proved suboptimal), 0 for the global."),
)


def variant_columns(v: str) -> tuple[Column, ...]:
    """The partial-Lagrangian target columns of variant ``v`` (``lag_<v>_*``)."""
    what = f"the partial Lagrangian L_mu (variant {v}) at this solution's own multipliers (lam_p, lam_q)"
    return (
        _c(f"lag_{v}_status", "string", "-",
           f"IPOPT's status minimising {what}; not_solved where the solution is not ok."),
        _c(f"lag_{v}_success", "bool", "-", "Whether that minimisation succeeded."),
        _c(f"lag_{v}_iterations", "int64", "-",
           "Its IPOPT iterations (summed over the starts tried; -1 where not solved)."),
        _c(f"lag_{v}_time_s", "float64", "s", "Its IPOPT time (summed over the starts tried)."),
        _c(f"lag_{v}_start", "string", "-",
           "Start that gave the target: the variant's fixed start, or anchor<i> (continuation solve)."),
        _c(f"lag_{v}_vm", "float64", "p.u.",
           f"Minimiser of {what}: voltage magnitudes (the second network's target).", "n_bus"),
        _c(f"lag_{v}_va", "float64", "rad", "Its voltage angles.", "n_bus"),
        _c(f"lag_{v}_pg", "float64", PU, "Its active outputs.", "n_gen"),
        _c(f"lag_{v}_qg", "float64", PU, "Its reactive outputs.", "n_gen"),
    )


BRANCHES = (
    _c("branch", "int64", "-", "Index of the nominal optimum, by increasing cost (0 is the global at nominal load)."),
    _c("split", "string", "-", "nominal (the network file's own load)."),
    _c("objective", "float64", "$/h", "Its cost at nominal load."),
    _c("found_by", "string", "-", "Discovery strategy of the first start that reached it (flat, gaussian, uniform, "
       "winding, ...)."),
    _c("hits", "int64", "-", "Discovery starts that reached it (-1 where not recorded)."),
    _c("vm", "float64", "p.u.", "Voltage magnitudes.", "n_bus"),
    _c("va", "float64", "rad", "Voltage angles.", "n_bus"),
    _c("pg", "float64", PU, "Active outputs.", "n_gen"),
    _c("qg", "float64", PU, "Reactive outputs.", "n_gen"),
    _c("lam_p", "float64", PER_PU, _LAM_P, "n_bus"),
    _c("lam_q", "float64", PER_PU, "Multiplier of the reactive power balance.", "n_bus"),
    _c("x", "float64", "rad, p.u.", "Full primal point (layout x); the start of every continuation.", "nx"),
    _c("lam_g", "float64", PER_PU, "Constraint multipliers (layout lam_g).", "ng"),
    _c("lam_x", "float64", "$/h per unit of x", "Bound multipliers (layout x).", "nx"),
)


def table_columns(table: str, variants=(), certificate: str = "soc") -> tuple[Column, ...]:
    """The columns of ``table`` for a dataset with Lagrangian ``variants`` and certificate kind
    ``certificate`` (``soc``, ``sdp``, ``soc_ipopt`` or ``""`` for none), in file order."""
    if table == "branches":
        return BRANCHES
    if table == "samples":
        cert = CERTIFICATE + (LEGACY_CERTIFICATE if certificate == "soc_ipopt" else ()) if certificate else ()
        return SAMPLES + cert
    if table == "solutions":
        out = SOLUTIONS + (SOLUTION_BOUNDS if certificate else ())
        for v in variants:
            out += variant_columns(v)
        return out
    raise ValueError(f"unknown table {table!r}; tables: {', '.join(TABLES)}")


def arrow_schema(columns, dims: dict[str, int], table_meta: dict | None = None) -> pa.Schema:
    """The Arrow schema of ``columns``, with ``table_meta`` as JSON under the key ``acopfbench``."""
    meta = {"acopfbench": json.dumps(table_meta, sort_keys=True)} if table_meta else None
    return pa.schema([c.field(dims) for c in columns], metadata=meta)


def dimensions(n_bus: int, n_gen: int, n_branch: int, n_lim: int, n_ang: int, n_branch_file: int,
               n_gen_file: int) -> dict[str, int]:
    """The array lengths of a network: buses, generators, branches in service, the flow-limited
    (``n_lim``) and angle-limited (``n_ang``) branches, ``nx = 2 n_bus + 2 n_gen`` and
    ``ng = 2 n_bus + 2 n_lim + n_ang``, and the rows of the file's branch and gen tables."""
    return {"n_bus": n_bus, "n_gen": n_gen, "n_branch": n_branch, "n_lim": n_lim, "n_ang": n_ang,
            "nx": 2 * n_bus + 2 * n_gen, "ng": 2 * n_bus + 2 * n_lim + n_ang,
            "n_branch_file": n_branch_file, "n_gen_file": n_gen_file}
