"""The schema of an exported dataset (:mod:`acopfbench.data.export`): every column of its three
tables with its type, unit and meaning, written once (``columns.toml``, read here) and carried into the Parquet files (Arrow
field metadata ``unit``, ``description``, ``length``), the data card's column tables and its
``dataset_info.features`` (Hugging Face ``datasets``), and the Croissant record sets.

The fixed columns are the data file ``columns.toml`` beside this module; the Lagrangian target
columns, one set per variant, are made here (:func:`variant_columns`).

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
import tomllib
from dataclasses import dataclass
from pathlib import Path

import pyarrow as pa

#: Version of the exported layout and schema (semantic versioning; the card's changelog).
FORMAT_VERSION = "1.2.0"  # 1.1.0: samples.status, samples.n_optima; load_profile.csv for a profile sampler
# 1.2.0: the graph view (graph/<type>.parquet, load_graphs.py; dataset.json "graph"), Croissant's splits
# record set and responsible-AI fields, the card's "Graph view" and "Conventions and differences"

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




def _read_tables() -> dict[str, tuple[Column, ...]]:
    """The fixed tables of ``columns.toml`` (beside this module), each a tuple of columns."""
    text = (Path(__file__).with_name("columns.toml")).read_text(encoding="utf-8")
    return {name: tuple(Column(**row) for row in rows) for name, rows in tomllib.loads(text).items()}


_TABLES = _read_tables()
SAMPLES, CERTIFICATE, LEGACY_CERTIFICATE = _TABLES["samples"], _TABLES["certificate"], _TABLES["legacy_certificate"]
SOLUTIONS, SOLUTION_BOUNDS, BRANCHES = _TABLES["solutions"], _TABLES["solution_bounds"], _TABLES["branches"]
#: The graph view's tables as ``columns.toml`` gives them (``graph_<name>``), composed per file by
#: :func:`acopfbench.data.graph.graph_columns`.
GRAPH = {name.removeprefix("graph_"): cols for name, cols in _TABLES.items() if name.startswith("graph_")}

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
