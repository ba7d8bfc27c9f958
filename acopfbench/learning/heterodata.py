"""One labelled solution of an exported dataset as PyTorch Geometric ``HeteroData`` in the schema of
``torch_geometric.datasets.OPFDataset`` (OPFData, Lovett et al. 2024): node types ``bus``,
``generator``, ``load``, ``shunt``; edge types ``(bus, ac_line, bus)`` and ``(bus, transformer,
bus)`` with features, and the links ``generator_link``, ``load_link``, ``shunt_link`` both ways.
Feature order as OPFData's (per unit on baseMVA, radians):

=========================  ====================================================================
``bus.x``                  base_kv, bus_type, vmin, vmax;  ``bus.y``: va, vm
``generator.x``            mbase, pg, pmin, pmax, qg, qmin, qmax, vg, cost_squared, cost_linear,
                           cost_offset (the file's setpoints pg, qg; costs for pg in p.u.);
                           ``generator.y``: pg, qg
``load.x``                 pd, qd of the sample (one load per bus with a nominal load)
``shunt.x``                bs, gs (one shunt per bus with a nonzero one)
``ac_line.edge_attr``      angmin, angmax, b_fr, b_to, br_r, br_x, rate_a, rate_b, rate_c
``transformer.edge_attr``  angmin, angmax, br_r, br_x, rate_a, rate_b, rate_c, tap, shift, b_fr, b_to
``*.edge_label``           pt, qt, pf, qf of the label (computed from its voltages)
=========================  ====================================================================

The mapping is :mod:`acopfbench.data.graph`'s, the one the export's graph view (``graph/*.parquet``,
read by the shipped ``load_graphs.py``) is written with: a branch is a transformer where the file
gives a tap ratio or a phase shift; ``rate_a`` is ``|RATE_A| / baseMVA``, 0 (unlimited) staying 0;
the angle limits are the file's.  Graph level: ``x`` = [baseMVA] (OPFData's context),
``objective`` ($/h, 0-d), and what only acopfbench has: ``is_global`` (the label), ``branch``,
``f_global``, ``lower_bound``, ``gap``, ``certified``, ``sample``.

Needs ``torch_geometric`` (``pip install acopfbench[graph]``); imports no solver.
"""

from __future__ import annotations

import numpy as np
import torch

from acopfbench.data.folder import ExportedFolder
from acopfbench.data.graph import branch_flows, features, graph_frames, load_buses
from acopfbench.data.load_graphs import EDGE_FEATURES as _EDGE_FEATURES


#: Features per edge of each branch edge type (OPFData's).
EDGE_FEATURES = {kind: len(names) for kind, names in _EDGE_FEATURES.items()}


def _network(folder: ExportedFolder):
    """The folder's network, read only from a plain file inside it (:meth:`ExportedFolder.network_path`)."""
    from acopfbench.grid.network import read_network
    return read_network(folder.network_path())


def grid_features(net) -> dict:
    """The load-independent features: bus, generator, shunt nodes and the two branch edge types
    (:func:`acopfbench.data.graph.graph_frames`, OPFData's feature order)."""
    f = graph_frames(net)
    return {"bus": features(f, "bus"), "generator": features(f, "generator"), "shunt": features(f, "shunt"),
            "shunt_bus": f["shunt_link"]["bus"].to_numpy(), "line": f["ac_line"]["branch"].to_numpy(),
            "trafo": f["transformer"]["branch"].to_numpy(), "line_x": features(f, "ac_line"),
            "trafo_x": features(f, "transformer")}


def _t(a) -> torch.Tensor:
    return torch.tensor(np.asarray(a, np.float32))


def _links(data, kind: str, node: str, src: np.ndarray, bus: np.ndarray) -> None:
    e = torch.as_tensor(np.vstack([src, bus]).astype(np.int64)).reshape(2, -1)
    data[node, kind, "bus"].edge_index = e
    data["bus", kind, node].edge_index = e.flip(0)


def to_heterodata(root, sample: int, branch: int | None = None, folder: ExportedFolder | None = None,
                  net=None):
    """The ``HeteroData`` of ``sample``'s label in the exported folder ``root``: its global label,
    or the solution of ``branch`` (any status; NaN targets where the solve returned none).
    ``folder`` and ``net`` may be given to reuse them over many samples; a folder opened here is
    verified first (:meth:`ExportedFolder.verify`)."""
    from torch_geometric.data import HeteroData
    if folder is None:
        folder = ExportedFolder(root)
        folder.verify()
    net = net if net is not None else _network(folder)
    smp = folder.frame("samples")
    s = smp[smp["sample"] == sample].iloc[0]
    sol = folder.frame("solutions", s["split"])
    rows = sol[sol["sample"] == sample]
    row = rows[rows.label == "global"].iloc[0] if branch is None else rows[rows.branch == branch].iloc[0]
    g = grid_features(net)
    data = HeteroData()
    data.x = _t([net.base_mva])
    data.objective = _t(row["objective"])
    data.is_global = torch.tensor(row["label"] == "global")
    data.branch, data.sample = torch.tensor(int(row["branch"])), torch.tensor(int(sample))
    for k in ("f_global", "lower_bound", "gap"):
        data[k] = _t(s[k] if k in s else np.nan)
    data.certified = torch.tensor(bool(s["certified"]) if "certified" in s else False)
    data["bus"].x, data["bus"].y = _t(g["bus"]), _t(np.c_[row["va"], row["vm"]])
    data["generator"].x, data["generator"].y = _t(g["generator"]), _t(np.c_[row["pg"], row["qg"]])
    loads = load_buses(net)
    data["load"].x = _t(np.c_[np.asarray(s["pd"])[loads], np.asarray(s["qd"])[loads]])
    data["shunt"].x = _t(g["shunt"].reshape(-1, 2))
    pf, qf, pt, qt = branch_flows(net, np.asarray(row["vm"]), np.asarray(row["va"]))
    label = np.c_[pt, qt, pf, qf]
    for kind, idx, attr in (("ac_line", g["line"], g["line_x"]), ("transformer", g["trafo"], g["trafo_x"])):
        ends = np.vstack([net.f_bus[idx], net.t_bus[idx]]).astype(np.int64)
        data["bus", kind, "bus"].edge_index = torch.as_tensor(ends)
        data["bus", kind, "bus"].edge_attr = _t(attr.reshape(len(idx), EDGE_FEATURES[kind]))
        data["bus", kind, "bus"].edge_label = _t(label[idx].reshape(len(idx), 4))
    _links(data, "generator_link", "generator", np.arange(net.n_gen), net.gen_bus)
    _links(data, "load_link", "load", np.arange(len(loads)), loads)
    _links(data, "shunt_link", "shunt", np.arange(len(g["shunt_bus"])), g["shunt_bus"])
    return data
