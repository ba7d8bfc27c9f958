"""Read an exported acopfbench dataset folder as PyTorch Geometric graphs, one ``HeteroData`` per
labelled solution, in the schema of ``torch_geometric.datasets.OPFDataset`` (OPFData, Lovett et
al. 2024).  Shipped in every exported folder as ``load_graphs.py``; needs pandas, pyarrow, torch
and torch_geometric, nothing of acopfbench:

    python load_graphs.py [FOLDER] [--split train|val|validation|test|no_global] [--label global]

prints the graphs' count, node and edge counts as JSON; from Python::

    import sys; sys.path.insert(0, FOLDER)
    from load_graphs import load_graphs        # its bytecode (__pycache__/) is the one file check_labels.py allows
    graphs = load_graphs(FOLDER, "val")        # list[HeteroData]; "val" is OPFDataset's name of "validation"

A graph is the folder's shared topology (``graph/<type>.parquet``: the node tables ``bus``,
``generator``, ``load``, ``shunt``, the edge tables ``ac_line``, ``transformer`` and the links
``generator_link``, ``load_link``, ``shunt_link``) with one sample's loads (``load.x``) and element
statuses (a branch or generator whose ``br_status``/``gen_status`` is 0 in the sample is left out
of its graph) and one solution's label (``bus.y`` = va, vm; ``generator.y`` = pg, qg; each branch's
``edge_label`` = pt, qt, pf, qf, computed from the label's voltages with the branch's two-port
admittances ``y*_re``/``y*_im``, MATPOWER's model).  Graph level: ``x`` = [baseMVA], ``objective``
($/h, a 0-d tensor as OPFDataset's), and ``sample``, ``branch``, ``is_global``, ``f_global``,
``lower_bound``, ``gap``, ``certified``.  Per unit on baseMVA, radians.

``angles="powermodels"`` gives the edges PowerModels' angle-difference limits (``angmin_pm``,
``angmax_pm``: beyond +-90 degrees, or both 0, clamped to +-60 degrees, as OPFData's) in place of the
file's.  Every file read is first checked against ``SHA256SUMS`` (``verify=False`` skips it;
``python check_labels.py`` checks the whole folder).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

#: Node types and their feature columns (``x``), in OPFData's order; ``load.x`` is the sample's.
NODE_FEATURES = {
    "bus": ("base_kv", "bus_type", "vmin", "vmax"),
    "generator": ("mbase", "pg0", "pmin", "pmax", "qg0", "qmin", "qmax", "vg", "cost_squared", "cost_linear",
                  "cost_offset"),
    "load": ("pd", "qd"),
    "shunt": ("bs", "gs"),
}
#: Node targets (``y``) of a label.
NODE_TARGETS = {"bus": ("va", "vm"), "generator": ("pg", "qg")}
#: Branch edge types (bus -> bus) and their feature columns (``edge_attr``), in OPFData's order.
EDGE_FEATURES = {
    "ac_line": ("angmin", "angmax", "b_fr", "b_to", "br_r", "br_x", "rate_a", "rate_b", "rate_c"),
    "transformer": ("angmin", "angmax", "br_r", "br_x", "rate_a", "rate_b", "rate_c", "tap", "shift", "b_fr",
                    "b_to"),
}
#: A branch's ``edge_label``: the flows of the label at its to and from ends.
EDGE_TARGETS = ("pt", "qt", "pf", "qf")
#: The link edge types: element -> bus (and bus -> element, the same edges reversed).
LINKS = {"generator_link": "generator", "load_link": "load", "shunt_link": "shunt"}
#: The two-port admittance entries of a branch (p.u.): I_f = y_ff V_f + y_ft V_t, I_t = y_tf V_f + y_tt V_t.
ADMITTANCES = ("yff_re", "yff_im", "yft_re", "yft_im", "ytf_re", "ytf_im", "ytt_re", "ytt_im")
#: The angle-difference limits each ``angles`` choice puts in the features' angmin, angmax slots.
ANGLES = {"file": ("angmin", "angmax"), "powermodels": ("angmin_pm", "angmax_pm")}
#: Other names of this folder's splits: OPFDataset's ``val`` is ``validation`` here.
SPLIT_ALIASES = {"val": "validation"}
SPLITS = ("train", "validation", "test", "no_global")
LABELS = ("global", "worst_local", "all")
GRAPH_FILES = (*NODE_FEATURES, *EDGE_FEATURES, *LINKS)

_SAMPLE_COLUMNS = ("sample", "pd", "qd", "br_status", "gen_status")
_SAMPLE_OPTIONAL = ("f_global", "lower_bound", "gap", "certified")
_SOLUTION_COLUMNS = ("sample", "branch", "status", "label", "objective", "va", "vm", "pg", "qg")


class Folder:
    """An exported folder: its ``dataset.json``, ``SHA256SUMS`` and files, each checked against
    ``SHA256SUMS`` when first read (``verify``)."""

    def __init__(self, root, verify: bool = True):
        self.root = Path(root)
        self.info = json.loads((self.root / "dataset.json").read_text(encoding="utf-8"))
        if "graph" not in self.info:
            raise ValueError(f"{self.root}: export format {self.info.get('format_version')} has no graph view "
                             f"(graph/*.parquet, format 1.2.0 and later); export the dataset again")
        self.verify = verify
        self.sums = {}
        if verify:
            for line in (self.root / "SHA256SUMS").read_text(encoding="utf-8").splitlines():
                if line.strip():
                    digest, name = line.split(None, 1)
                    self.sums[name.lstrip("*")] = digest

    def path(self, rel: str) -> Path:
        if self.verify:
            h = hashlib.sha256((self.root / rel).read_bytes()).hexdigest()
            if self.sums.get(rel) != h:
                raise ValueError(f"{self.root}/{rel}: SHA-256 differs from SHA256SUMS (or not listed); the folder is "
                                 f"altered or incomplete: run check_labels.py")
        return self.root / rel

    def table(self, rel: str, columns=None):
        return pq.read_table(self.path(rel), columns=None if columns is None else list(columns))

    def topology(self) -> dict[str, pd.DataFrame]:
        """The shared topology: ``graph/<type>.parquet`` per node, edge and link type (:class:`Topology`
        puts it in arrays)."""
        return {t: self.table(f"graph/{t}.parquet").to_pandas() for t in GRAPH_FILES}

    def split_files(self, table: str, split: str) -> list[str]:
        n = (self.info["files_per_split"].get(table) or {}).get(split, 0)
        return [f"{table}/{split}-{k:05d}-of-{n:05d}.parquet" for k in range(n)]


def _arrays(tab, name: str) -> np.ndarray:
    """A fixed-length array column of an Arrow table as a (rows, n) float64 array."""
    col = tab.column(name).combine_chunks()
    return np.asarray(col.flatten().to_numpy(zero_copy_only=False), np.float64).reshape(len(col), -1)


def _read(folder: Folder, table: str, split: str, columns) -> dict:
    """The ``columns`` (those the files have) of ``table``'s ``split``: name -> array, (rows, n) for
    an array column."""
    files = folder.split_files(table, split)
    if not files:
        return {}
    have = pq.read_schema(folder.root / files[0]).names
    tab = pa.concat_tables([folder.table(f, [c for c in columns if c in have]) for f in files])
    return {c: _arrays(tab, c) if pa.types.is_fixed_size_list(tab.schema.field(c).type)
            else tab.column(c).to_numpy(zero_copy_only=False) for c in tab.column_names}


def _label_rows(sol: dict, label: str) -> np.ndarray:
    """Row indices of the solutions that are graphs: each sample's global label, its costliest
    strictly local one (``worst_local``), or every global and local label (``all``)."""
    ok = (sol["status"] == "ok") & np.isin(sol["label"], ["global", "local"])
    if label == "global":
        return np.flatnonzero(ok & (sol["label"] == "global"))
    if label == "all":
        return np.flatnonzero(ok)
    local = np.flatnonzero(ok & (sol["label"] == "local"))
    worst = {}
    for i in local[np.argsort(sol["objective"][local], kind="stable")]:
        worst[int(sol["sample"][i])] = i
    return np.array(sorted(worst.values()), dtype=np.int64)


def branch_flows(ends: np.ndarray, y: tuple, vm: np.ndarray, va: np.ndarray) -> np.ndarray:
    """(n_edges, 4): pt, qt, pf, qf (p.u.) of the branches from ``ends[0]`` to ``ends[1]`` with the
    two-port admittances ``y`` = (y_ff, y_ft, y_tf, y_tt) at the voltages (vm, va):
    ``S_f = V_f conj(y_ff V_f + y_ft V_t)``, ``S_t = V_t conj(y_tf V_f + y_tt V_t)``."""
    yff, yft, ytf, ytt = y
    v = vm * np.exp(1j * va)
    vf, vt = v[ends[0]], v[ends[1]]
    sf = vf * np.conj(yff * vf + yft * vt)
    st = vt * np.conj(ytf * vf + ytt * vt)
    return np.c_[st.real, st.imag, sf.real, sf.imag]


class Topology:
    """The shared topology as arrays, read once: features (float64, OPFData's order; the branches'
    angle limits those of ``angles``), file rows, edge ends, admittances and links."""

    def __init__(self, frames: dict[str, pd.DataFrame], angles: str = "file"):
        lo, hi = ANGLES[angles]
        self.x = {t: frames[t][list(names)].to_numpy(np.float64).reshape(len(frames[t]), len(names))
                  for t, names in NODE_FEATURES.items() if t != "load"}
        gens = frames["generator"]
        self.gen_row, self.gen_index = gens["file_row"].to_numpy(), gens["generator"].to_numpy()
        self.load_bus = frames["load_link"].sort_values("load")["bus"].to_numpy()
        self.edges = {}
        for kind, names in EDGE_FEATURES.items():
            e = frames[kind]
            attr = e[list(names)].assign(angmin=e[lo], angmax=e[hi]).to_numpy(np.float64).reshape(len(e), len(names))
            y = tuple(e[f"{k}_re"].to_numpy() + 1j * e[f"{k}_im"].to_numpy() for k in ("yff", "yft", "ytf", "ytt"))
            ends = np.vstack([e["from_bus"].to_numpy(), e["to_bus"].to_numpy()]).astype(np.int64).reshape(2, -1)
            self.edges[kind] = (e["file_row"].to_numpy(), ends, attr, y)
        self.links = {kind: np.vstack([frames[kind][node].to_numpy(), frames[kind]["bus"].to_numpy()])
                      .astype(np.int64).reshape(2, -1) for kind, node in LINKS.items()}


def _edges(data, kind: str, src: str, dst: str, index: np.ndarray) -> None:
    import torch
    e = torch.as_tensor(np.ascontiguousarray(index, np.int64).reshape(2, -1))
    data[src, kind, dst].edge_index = e
    if src != dst:
        data[dst, kind, src].edge_index = e.flip(0)


def build_graph(topo: Topology, sample: dict, solution: dict, base_mva: float, dtype=None):
    """One ``HeteroData``: the topology ``topo`` with one sample's columns (``sample``: name ->
    value, arrays for pd, qd, br_status, gen_status; f_global, lower_bound, gap, certified where
    recorded) and one solution's (``solution``: sample, branch, label, objective, va, vm, pg, qg)."""
    import torch
    from torch_geometric.data import HeteroData
    dtype = dtype or torch.float32
    t = lambda a: torch.tensor(np.asarray(a, np.float64), dtype=dtype)  # noqa: E731
    data = HeteroData()
    data.x = t([base_mva])
    data.objective = t(solution["objective"]).reshape(())
    data.sample, data.branch = torch.tensor(int(solution["sample"])), torch.tensor(int(solution["branch"]))
    data.is_global = torch.tensor(solution["label"] == "global")
    for k in ("f_global", "lower_bound", "gap"):
        data[k] = t(sample.get(k, np.nan)).reshape(())
    data.certified = torch.tensor(bool(sample.get("certified", False)))
    on = np.asarray(sample["gen_status"])[topo.gen_row] == 1
    vm, va = np.asarray(solution["vm"], np.float64), np.asarray(solution["va"], np.float64)
    data["bus"].x, data["bus"].y = t(topo.x["bus"]), t(np.c_[va, vm])
    data["generator"].x = t(topo.x["generator"][on])
    data["generator"].y = t(np.c_[solution["pg"], solution["qg"]][topo.gen_index[on]]).reshape(-1, 2)
    data["load"].x = t(np.c_[sample["pd"][topo.load_bus], sample["qd"][topo.load_bus]]).reshape(-1, 2)
    data["shunt"].x = t(topo.x["shunt"])
    for kind, (rows, ends, attr, y) in topo.edges.items():
        keep = np.asarray(sample["br_status"])[rows] == 1
        _edges(data, kind, "bus", "bus", ends[:, keep])
        data["bus", kind, "bus"].edge_attr = t(attr[keep])
        flows = branch_flows(ends[:, keep], tuple(a[keep] for a in y), vm, va)
        data["bus", kind, "bus"].edge_label = t(flows).reshape(int(keep.sum()), len(EDGE_TARGETS))
    for kind, node in LINKS.items():
        link = topo.links[kind]
        if node == "generator":  # the generators in service, numbered in order
            link = np.vstack([np.cumsum(on)[link[0]] - 1, link[1]])[:, on[link[0]]]
        _edges(data, kind, node, "bus", link)
    return data


def load_graphs(root=".", split: str = "train", label: str = "global", angles: str = "file", dtype=None,
                verify: bool = True) -> list:
    """The ``HeteroData`` of every labelled solution of ``split`` (``val`` = ``validation``) in the
    exported folder ``root``: each sample's global label (``label="global"``), its costliest strictly
    local one (``"worst_local"``) or every global and local label (``"all"``), in file order."""
    split = SPLIT_ALIASES.get(split, split)
    if split not in SPLITS:
        raise ValueError(f"split={split!r}: expected one of {', '.join((*SPLITS, *SPLIT_ALIASES))}")
    if label not in LABELS or angles not in ANGLES:
        raise ValueError(f"label={label!r}, angles={angles!r}: expected a label of {', '.join(LABELS)} and "
                         f"angles of {', '.join(ANGLES)}")
    folder = Folder(root, verify)
    topo = Topology(folder.topology(), angles)
    smp = _read(folder, "samples", split, (*_SAMPLE_COLUMNS, *_SAMPLE_OPTIONAL))
    sol = _read(folder, "solutions", split, _SOLUTION_COLUMNS)
    if not sol:
        return []
    at = {int(s): i for i, s in enumerate(smp["sample"])}
    base = float(folder.info["network"]["base_mva"])
    graphs = []
    for i in _label_rows(sol, label):
        j = at[int(sol["sample"][i])]
        graphs.append(build_graph(topo, {k: v[j] for k, v in smp.items()}, {k: v[i] for k, v in sol.items()},
                                  base, dtype))
    return graphs


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Build OPFDataset-schema HeteroData graphs from this exported folder.")
    ap.add_argument("folder", nargs="?", default=str(Path(__file__).resolve().parent))
    ap.add_argument("--split", default="train", help="train, val (= validation), validation, test or no_global")
    ap.add_argument("--label", default="global", choices=LABELS)
    ap.add_argument("--angles", default="file", choices=tuple(ANGLES))
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    graphs = load_graphs(args.folder, args.split, args.label, args.angles)
    first = graphs[0] if graphs else None
    print(json.dumps({
        "graphs": len(graphs), "split": SPLIT_ALIASES.get(args.split, args.split), "label": args.label,
        "nodes": {t: int(first[t].num_nodes) for t in first.node_types} if first else {},
        "edges": {"/".join(e): int(first[e].num_edges) for e in first.edge_types} if first else {},
    }))
    return 0
