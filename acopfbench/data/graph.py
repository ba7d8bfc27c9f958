"""The graph view of a network in the schema of PyTorch Geometric's ``OPFDataset`` (OPFData, Lovett
et al. 2024): the load-independent node and edge tables an export writes as ``graph/<type>.parquet``
and from which :mod:`acopfbench.learning.heterodata` and the shipped reader
(:mod:`acopfbench.data.load_graphs`) build ``HeteroData``, and the card's section that documents them.
The mapping is written once here; the node and edge types and their feature order are the
reader's (:data:`~acopfbench.data.load_graphs.NODE_FEATURES`, :data:`~acopfbench.data.load_graphs.EDGE_FEATURES`),
the columns' types, units and meanings ``columns.toml``'s ``graph_*`` tables.

Per unit on baseMVA and radians.  A branch is a ``transformer`` where the file gives a tap ratio or
a phase shift (MATPOWER's TAP column nonzero, or SHIFT nonzero), else an ``ac_line``; a load is a bus
with a nonzero nominal pd or qd, a shunt a bus with a nonzero gs or bs.  The angle-difference
features are the file's (``deg2rad`` of ANGMIN, ANGMAX: -2 pi / 2 pi where it gives -360 / 360), with
the limits acopfbench enforces (MATPOWER's rule) and PowerModels' clamped ones beside them;
``rate_a`` is ``|RATE_A| / baseMVA``, 0 where the file has 0 (unlimited, as in MATPOWER).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from acopfbench.data.columns import GRAPH
from acopfbench.data.load_graphs import ADMITTANCES, EDGE_FEATURES, GRAPH_FILES, NODE_FEATURES
from acopfbench.grid import matpower as mp

#: The columns of the branch edge tables before their features, and those only a transformer has.
BRANCH_INDEX = ("branch", "file_row", "from_bus", "to_bus")
TRANSFORMER_ONLY = ("tap", "shift", "has_tap")

#: PowerModels' ``correct_voltage_angle_differences!`` default pad (rad, about 60 degrees).
PM_ANGLE_PAD = 1.0472


def graph_columns(kind: str) -> tuple:
    """The columns of ``graph/<kind>.parquet`` in file order (:class:`~acopfbench.data.columns.Column`):
    ``columns.toml``'s ``graph_<kind>``; a branch edge table takes from ``graph_branch`` the index
    columns, its features in OPFData's order, then the rest (tap, shift, has_tap for a transformer
    only)."""
    if kind not in EDGE_FEATURES:
        return GRAPH[kind]
    pool = {c.name: c for c in GRAPH["branch"]}
    first = (*BRANCH_INDEX, *EDGE_FEATURES[kind])
    rest = [n for n in pool if n not in first and (kind == "transformer" or n not in TRANSFORMER_ONLY)]
    return tuple(pool[n] for n in (*first, *rest))


def powermodels_angles(angmin: np.ndarray, angmax: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The angle-difference limits (rad) as PowerModels corrects them, whose data OPFData holds: a
    limit at or beyond -+90 degrees becomes -+:data:`PM_ANGLE_PAD`, and a branch with both limits 0
    gets -+:data:`PM_ANGLE_PAD`."""
    lo = np.where(angmin <= -np.pi / 2, -PM_ANGLE_PAD, angmin)
    hi = np.where(angmax >= np.pi / 2, PM_ANGLE_PAD, angmax)
    both_zero = (lo == 0) & (hi == 0)
    return np.where(both_zero, -PM_ANGLE_PAD, lo), np.where(both_zero, PM_ANGLE_PAD, hi)


def branch_flows(net, vm: np.ndarray, va: np.ndarray) -> tuple[np.ndarray, ...]:
    """(pf, qf, pt, qt) per branch, p.u., of the voltages (vm, va) (MATPOWER's branch model)."""
    yff, yft, ytf, ytt = net.branch_admittances()
    v = vm * np.exp(1j * va)
    vf, vt = v[net.f_bus], v[net.t_bus]
    sf = vf * np.conj(yff * vf + yft * vt)
    st = vt * np.conj(ytf * vf + ytt * vt)
    return sf.real, sf.imag, st.real, st.imag


def _cost(net) -> np.ndarray:
    """(n_gen, 3): the squared, linear and constant cost coefficients (pg in p.u.)."""
    c = np.zeros((net.n_gen, 3))
    k = min(3, net.cost.shape[1])
    c[:, :k] = net.cost[:, :k]
    return c[:, ::-1]


def load_buses(net) -> np.ndarray:
    """The buses with a load node: a nonzero nominal pd or qd."""
    return np.flatnonzero((net.pd != 0) | (net.qd != 0))


def shunt_buses(net) -> np.ndarray:
    return np.flatnonzero((net.gs != 0) | (net.bs != 0))


def _branches(net) -> pd.DataFrame:
    """Every branch in service with the columns of both branch edge types."""
    br = net.case.branch[net.branch_rows]
    deg = br[:, [mp.ANGMIN, mp.ANGMAX]] if br.shape[1] > mp.ANGMAX else np.tile([-360.0, 360.0], (len(br), 1))
    angmin, angmax = np.deg2rad(deg[:, 0]), np.deg2rad(deg[:, 1])
    pm_lo, pm_hi = powermodels_angles(angmin, angmax)
    base, half_b = net.base_mva, net.b / 2
    y = dict(zip(("yff", "yft", "ytf", "ytt"), net.branch_admittances()))
    out = {"branch": np.arange(net.n_branch), "file_row": net.branch_rows, "from_bus": net.f_bus, "to_bus": net.t_bus,
           "angmin": angmin, "angmax": angmax, "b_fr": half_b, "b_to": half_b, "br_r": net.r, "br_x": net.x,
           "rate_a": np.abs(br[:, mp.RATE_A]) / base, "rate_b": br[:, mp.RATE_B] / base,
           "rate_c": br[:, mp.RATE_C] / base, "tap": net.tap, "shift": net.shift, "has_tap": br[:, mp.TAP] != 0,
           "angmin_pm": pm_lo, "angmax_pm": pm_hi, "angmin_opf": net.angmin, "angmax_opf": net.angmax,
           "flow_limited": net.has_flow_limits, "angle_limited": net.has_angle_limits}
    out.update({name: getattr(y[name[:3]], "imag" if name.endswith("_im") else "real") for name in ADMITTANCES})
    return pd.DataFrame(out)


def graph_frames(net) -> dict[str, pd.DataFrame]:
    """The topology tables (``graph/<type>.parquet``) of ``net``, each in its ``columns.toml``
    column order: node tables ``bus``, ``generator``, ``load``, ``shunt``; branch edge tables
    ``ac_line``, ``transformer``; links ``generator_link``, ``load_link``, ``shunt_link``."""
    bus_t, gen_t = net.case.bus[net.bus_rows], net.case.gen[net.gen_rows]
    cost = _cost(net)
    loads, shunts = load_buses(net), shunt_buses(net)
    br = _branches(net)
    trafo = ((net.case.branch[net.branch_rows][:, [mp.TAP, mp.SHIFT]]) != 0).any(axis=1)
    frames = {
        "bus": {"bus": np.arange(net.n_bus), "bus_id": net.bus_ids, "base_kv": bus_t[:, mp.BASE_KV],
                "bus_type": net.bus_type, "vmin": net.vmin, "vmax": net.vmax},
        "generator": {"generator": np.arange(net.n_gen), "file_row": net.gen_rows, "mbase": gen_t[:, mp.MBASE],
                      "pg0": net.pg0, "pmin": net.pmin, "pmax": net.pmax, "qg0": net.qg0, "qmin": net.qmin,
                      "qmax": net.qmax, "vg": net.vg, "cost_squared": cost[:, 0], "cost_linear": cost[:, 1],
                      "cost_offset": cost[:, 2]},
        "load": {"load": np.arange(len(loads)), "pd_nominal": net.pd[loads], "qd_nominal": net.qd[loads]},
        "shunt": {"shunt": np.arange(len(shunts)), "bs": net.bs[shunts], "gs": net.gs[shunts]},
        "ac_line": br[~trafo], "transformer": br[trafo],
        "generator_link": {"generator": np.arange(net.n_gen), "bus": net.gen_bus},
        "load_link": {"load": np.arange(len(loads)), "bus": loads},
        "shunt_link": {"shunt": np.arange(len(shunts)), "bus": shunts},
    }
    out = {}
    for t in GRAPH_FILES:
        df = pd.DataFrame(frames[t]).reset_index(drop=True)
        out[t] = df[[c.name for c in graph_columns(t)]]
    return out


def features(frames: dict[str, pd.DataFrame], kind: str) -> np.ndarray:
    """The ``x`` (node type) or ``edge_attr`` (branch edge type) matrix of ``kind``, float64, in
    OPFData's feature order (the loads' ``x`` is a sample's and not in the frames)."""
    names = NODE_FEATURES.get(kind) or EDGE_FEATURES[kind]
    return frames[kind][list(names)].to_numpy(np.float64).reshape(len(frames[kind]), len(names))


GRAPH_RECIPE = '''```python
import sys
sys.dont_write_bytecode = True                    # no __pycache__ in the checked folder
sys.path.insert(0, ".")                           # this folder (pandas, pyarrow, torch, torch_geometric)
from load_graphs import load_graphs
from torch_geometric.loader import DataLoader
train = load_graphs(".", "train")                 # one HeteroData per sample's global label
val = load_graphs(".", "val")                     # OPFDataset's split name: this folder's validation
batch = next(iter(DataLoader(train, batch_size=32)))
```'''


def _columns_table(columns) -> str:
    rows = ["| column | type | unit | description |", "|---|---|---|---|"]
    return "\n".join(rows + [f"| `{c.name}` | {c.dtype} | {c.unit} | {c.description} |" for c in columns])


def graph_section(info: dict) -> str:
    """The graph view: its files, what a graph holds, how to build one, the columns."""
    g = info["graph"]
    types = ["| type | file | rows | x / edge_attr, in order | target |", "|---|---|---|---|---|"]
    for t, names in g["node_features"].items():
        target = ", ".join(g["node_targets"].get(t, [])) or "-"
        types.append(f"| `{t}` | `{g['files'][t]}` | {g['rows'][t]} | {', '.join(names)} | {target} |")
    for t, names in g["edge_features"].items():
        types.append(f"| `(bus, {t}, bus)` | `{g['files'][t]}` | {g['rows'][t]} | {', '.join(names)} | "
                     f"edge_label: {', '.join(g['edge_targets'])} |")
    for t, node in g["links"].items():
        types.append(f"| `({node}, {t}, bus)` and `(bus, {t}, {node})` | `{g['files'][t]}` | {g['rows'][t]} "
                     f"| - | - |")
    cols = "\n\n".join(f"### `{g['files'][t]}`\n\n" + _columns_table(graph_columns(t)) for t in g["files"])
    return f"""## Graph view

The same labels as graphs in the schema of PyTorch Geometric's `OPFDataset` (OPFData, Lovett et al. 2024): its
node types, edge types and feature order. The topology every sample shares is in `graph/<type>.parquet`, one row
per node or edge; a graph of one solution is that topology with its sample's `pd`, `qd`, `br_status`, `gen_status`
(the samples table) and its label's `va`, `vm`, `pg`, `qg` and `objective` (the solutions table).
`load_graphs.py` (in this folder; pandas, pyarrow, torch and torch_geometric, no acopfbench) builds one
`HeteroData` per labelled solution; `python load_graphs.py --split val` prints their count and sizes.

{GRAPH_RECIPE}

{chr(10).join(types)}

By hand: `bus.x` is `graph/bus.parquet`'s feature columns in the order above, `bus.y` = [va, vm] of the label;
generator nodes are the rows of `graph/generator.parquet` whose `gen_status[file_row]` is 1 in the sample,
`generator.y` = [pg, qg] at `generator`; `load.x` = [pd, qd] of the sample at each load's
bus (`load_link`); branch edges are the rows whose `br_status[file_row]` is 1, `edge_index` = [from_bus, to_bus],
and `edge_label` = [pt, qt, pf, qf] of the label's voltages V = vm e^(j va) with the admittance columns:
S_f = V_f conj(y_ff V_f + y_ft V_t), S_t = V_t conj(y_tf V_f + y_tt V_t); the links go both ways. Graph level:
`x` = [baseMVA] = [{info['network']['base_mva']}], `objective` a 0-d tensor ($/h), and `sample`, `branch`,
`is_global`, `f_global`, `lower_bound`, `gap`, `certified`. Per unit on baseMVA, radians.
`load_graphs(..., label="worst_local")` gives each sample's costliest local label, `label="all"` every label.

{cols}"""
