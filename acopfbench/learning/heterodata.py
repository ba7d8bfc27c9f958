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

A branch is a transformer where the file gives a tap ratio or a phase shift (MATPOWER's ratio
column nonzero, or shift nonzero); a rate of 0 (unlimited) stays 0.  Graph level: ``x`` =
[baseMVA] (OPFData's context), ``objective`` ($/h), and what only acopfbench has: ``is_global``
(the label), ``branch``, ``f_global``, ``lower_bound``, ``gap``, ``certified``, ``sample``.

Needs ``torch_geometric`` (``pip install acopfbench[graph]``); imports no solver.
"""

from __future__ import annotations

import numpy as np
import torch

from acopfbench.data.folder import ExportedFolder
from acopfbench.grid import matpower as mp


#: Features per edge of each branch edge type (OPFData's).
EDGE_FEATURES = {"ac_line": 9, "transformer": 11}


def _network(folder: ExportedFolder):
    """The folder's network, read only from a plain file inside it (:meth:`ExportedFolder.network_path`)."""
    from acopfbench.grid.network import read_network
    return read_network(folder.network_path())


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


def grid_features(net) -> dict:
    """The load-independent features: bus, generator, shunt nodes and the two branch edge types."""
    base = net.base_mva
    bus_t, gen_t, br_t = net.case.bus[net.bus_rows], net.case.gen[net.gen_rows], net.case.branch[net.branch_rows]
    bus_x = np.c_[bus_t[:, mp.BASE_KV], bus_t[:, mp.BUS_TYPE], net.vmin, net.vmax]
    gen_x = np.c_[gen_t[:, mp.MBASE], net.pg0, net.pmin, net.pmax, net.qg0, net.qmin, net.qmax, net.vg, _cost(net)]
    shunt = np.flatnonzero((net.gs != 0) | (net.bs != 0))
    angmin, angmax = np.deg2rad(br_t[:, mp.ANGMIN]), np.deg2rad(br_t[:, mp.ANGMAX])
    rates = br_t[:, [mp.RATE_A, mp.RATE_B, mp.RATE_C]] / base
    half_b = net.b / 2
    trafo = (br_t[:, mp.TAP] != 0) | (br_t[:, mp.SHIFT] != 0)
    line_x = np.c_[angmin, angmax, half_b, half_b, net.r, net.x, rates]
    trafo_x = np.c_[angmin, angmax, net.r, net.x, rates, net.tap, net.shift, half_b, half_b]
    return {"bus": bus_x, "generator": gen_x, "shunt": np.c_[net.bs[shunt], net.gs[shunt]], "shunt_bus": shunt,
            "line": np.flatnonzero(~trafo), "trafo": np.flatnonzero(trafo), "line_x": line_x[~trafo],
            "trafo_x": trafo_x[trafo]}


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
    loads = np.flatnonzero((net.pd != 0) | (net.qd != 0))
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
