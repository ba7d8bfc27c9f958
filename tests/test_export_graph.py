"""The export's graph view (acopfbench/data/graph.py, load_graphs.py and their part of export.py,
check_labels.py, imported.py and the card): the topology tables in OPFDataset's node and edge types
and feature order, recorded and checked like every other file; the shipped reader builds, without
acopfbench, the graphs the project's own view builds; the conventions the card states."""

from __future__ import annotations

import ast
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from tests.conftest import EXPORT22_SOFTWARE
from tests.test_export_integrity import reseal, set_cell

#: OPFData's feature counts per node and edge type (torch_geometric.datasets.OPFDataset's schema).
OPFDATA = {"bus": 4, "generator": 11, "load": 2, "shunt": 2, "ac_line": 9, "transformer": 11}
GRAPH_FILES = ("bus", "generator", "load", "shunt", "ac_line", "transformer", "generator_link", "load_link",
               "shunt_link")
#: What the shipped reader may import: the standard library's modules it uses and its four packages.
ALLOWED = {"__future__", "argparse", "hashlib", "json", "sys", "pathlib", "numpy", "pandas", "pyarrow", "torch",
           "torch_geometric"}


def _sums(folder: Path) -> dict[str, str]:
    return {ln.split("  ", 1)[1]: ln.split("  ", 1)[0] for ln in (folder / "SHA256SUMS").read_text().splitlines()}


def _reader(folder: Path):
    """The folder's ``load_graphs.py`` as a module (no bytecode written into the folder)."""
    import importlib.util
    spec = importlib.util.spec_from_file_location("exported_load_graphs", folder / "load_graphs.py")
    mod = importlib.util.module_from_spec(spec)
    dont, sys.dont_write_bytecode = sys.dont_write_bytecode, True
    try:
        spec.loader.exec_module(mod)
    finally:
        sys.dont_write_bytecode = dont
    return mod


@pytest.fixture
def copy22(export22, tmp_path) -> Path:
    out = tmp_path / "copy"
    shutil.copytree(export22.folder, out)
    return out


def test_the_graph_files_are_recorded_like_every_other_file(export22):
    """graph/<type>.parquet and load_graphs.py: in SHA256SUMS, dataset.json's data_files (with rows)
    and graph record, croissant.json's FileObjects; load_graphs.py is the package's template run as
    a script; the format is 1.2.0."""
    from acopfbench.data import check_labels, load_graphs
    folder, info = export22.folder, export22.info
    sums, files = _sums(folder), {f"graph/{t}.parquet" for t in GRAPH_FILES}
    assert {p.relative_to(folder).as_posix() for p in (folder / "graph").iterdir()} == files
    assert files | {"load_graphs.py"} <= set(sums) and files | {"load_graphs.py"} <= set(info["data_files"])
    assert info["graph"]["files"] == {t: f"graph/{t}.parquet" for t in GRAPH_FILES}
    for t, path in info["graph"]["files"].items():
        rows = pq.read_metadata(folder / path).num_rows
        assert info["graph"]["rows"][t] == info["data_files"][path]["rows"] == rows, t
    doc = json.loads((folder / "croissant.json").read_text())
    assert files <= {o["contentUrl"] for o in doc["distribution"] if o["@type"] == "cr:FileObject"}
    import yaml
    front = yaml.safe_load((folder / "README.md").read_text().split("---\n", 2)[1])
    infos = {d["config_name"]: d for d in front["dataset_info"]}
    with_rows = [t for t in GRAPH_FILES if info["graph"]["rows"][t]]  # datasets cannot read a file of no rows
    assert [c["config_name"] for c in front["configs"] if c["config_name"].startswith("graph_")] == \
        [f"graph_{t}" for t in with_rows]
    for t in with_rows:
        schema = pq.read_schema(folder / "graph" / f"{t}.parquet")
        assert [f["name"] for f in infos[f"graph_{t}"]["features"]] == schema.names
        assert infos[f"graph_{t}"]["splits"] == [{"name": "topology", "num_bytes": info["graph"]["arrow_bytes"][t],
                                                  "num_examples": info["graph"]["rows"][t]}]
    shipped = (folder / "load_graphs.py").read_text()
    assert shipped == Path(load_graphs.__file__).read_text() + check_labels.SCRIPT_FOOTER
    assert info["format_version"] == "1.2.0" and "1.2.0" in (folder / "README.md").read_text()


def test_the_tables_have_opfdatas_types_feature_order_and_documented_columns(export22):
    """Each file's columns are graph_columns' with their unit and description in the field
    metadata; the node and edge types and feature counts are OPFData's, and the feature columns
    are the reader's, in its order."""
    from acopfbench.data.graph import graph_columns
    from acopfbench.data.load_graphs import EDGE_FEATURES, NODE_FEATURES
    assert {t: len(f) for t, f in {**NODE_FEATURES, **EDGE_FEATURES}.items()} == OPFDATA
    for t in GRAPH_FILES:
        schema = pq.read_schema(export22.folder / "graph" / f"{t}.parquet")
        cols = graph_columns(t)
        assert schema.names == [c.name for c in cols], t
        for f, c in zip(schema, cols):
            assert f.metadata[b"unit"].decode() == c.unit and f.metadata[b"description"].decode() == c.description
        names = NODE_FEATURES.get(t) or EDGE_FEATURES.get(t) or ()
        if t != "load":  # the loads' features are the sample's pd, qd
            assert [n for n in schema.names if n in names] == list(names), t
    ac = pd.read_parquet(export22.folder / "graph" / "ac_line.parquet")
    assert ac.columns[4:13].tolist() == ["angmin", "angmax", "b_fr", "b_to", "br_r", "br_x", "rate_a", "rate_b",
                                         "rate_c"]


def test_the_topology_is_the_network_and_its_admittances_give_the_labels_flows(export22):
    """Rows per type are the 22-bus loop's (22 buses, 11 generators, 11 loads, 22 lines, no
    transformer or shunt); the reader's flows from the admittance columns are the project's
    branch flows, and with them the power balance of a global label closes at every bus."""
    from acopfbench.data import load_graphs
    from acopfbench.data.graph import branch_flows
    from acopfbench.data.load_graphs import Topology
    folder, net = export22.folder, export22.net
    frames = {t: pd.read_parquet(folder / "graph" / f"{t}.parquet") for t in GRAPH_FILES}
    assert {t: len(f) for t, f in frames.items()} == {"bus": 22, "generator": 11, "load": 11, "shunt": 0,
                                                     "ac_line": 22, "transformer": 0, "generator_link": 11,
                                                     "load_link": 11, "shunt_link": 0}
    assert frames["bus"]["bus_id"].tolist() == net.bus_ids.tolist()
    assert frames["generator_link"]["bus"].tolist() == net.gen_bus.tolist()
    assert (frames["ac_line"]["rate_a"] == 25.0).all() and frames["ac_line"]["flow_limited"].all()
    assert not frames["ac_line"]["angle_limited"].any() and np.isinf(frames["ac_line"]["angmin_opf"]).all()
    row = export22.ds.solutions.query("branch == 0 and status == 'ok'").iloc[0]
    vm, va = np.asarray(row.vm), np.asarray(row.va)
    _, ends, _, y = Topology(frames).edges["ac_line"]
    pt, qt, pf, qf = load_graphs.branch_flows(ends, y, vm, va).T
    want = branch_flows(net, vm, va)
    assert np.allclose(np.c_[pf, qf, pt, qt], np.c_[want], rtol=0, atol=1e-12)
    inj = np.bincount(ends[0], pf, net.n_bus) + np.bincount(ends[1], pt, net.n_bus)
    gen = np.bincount(frames["generator_link"]["bus"], np.asarray(row.pg), net.n_bus)
    load = export22.ds.samples.set_index("sample").at[row["sample"], "pd"]
    assert np.abs(inj + load - gen).max() < 1e-6


def test_powermodels_clamps_the_angle_limits_as_opfdata_holds_them():
    """Beyond -+90 degrees, and both limits 0, become -+1.0472 rad; a limit inside stays, and so
    does a lone 0 (a real limit for PowerModels, none for MATPOWER)."""
    from acopfbench.data.graph import powermodels_angles
    lo, hi = powermodels_angles(np.array([-2 * np.pi, -np.pi / 2, -0.5, 0.0, 0.0]),
                                np.array([2 * np.pi, 0.3, np.pi / 2, 0.0, 0.2]))
    assert lo.tolist() == [-1.0472, -1.0472, -0.5, -1.0472, 0.0]
    assert hi.tolist() == [1.0472, 0.3, 1.0472, 1.0472, 0.2]


def test_a_samples_element_out_is_0_in_its_statuses():
    """br_out / gen_out (an N-1 sample's internal index, -1: none) zero that element's file row."""
    from acopfbench.data.export_tables import sample_statuses, status_flags
    flags = status_flags(5, [0, 1, 3, 4])  # file row 2 out of service in the file
    smp = pd.DataFrame({"br_out": [-1, 2, 0]})
    got = sample_statuses(smp, "br_out", flags, [0, 1, 3, 4])
    assert [g.tolist() for g in got] == [[1, 1, 0, 1, 1], [1, 1, 0, 0, 1], [0, 1, 0, 1, 1]]
    assert [g.tolist() for g in sample_statuses(pd.DataFrame({"x": [0]}), "gen_out", flags, [])] == [flags.tolist()]


def test_the_shipped_reader_imports_only_its_four_packages(export22):
    """By its source: every import of load_graphs.py (at module level and inside functions) is of
    the standard library modules it names or numpy, pandas, pyarrow, torch, torch_geometric."""
    tree = ast.parse((export22.folder / "load_graphs.py").read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, "a relative import"
            names.add(node.module.split(".")[0])
    assert names <= ALLOWED and "acopfbench" not in names, names - ALLOWED
    assert not [n for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, "id", "") == "__import__"]


def _check_labels(folder: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-I", str(folder / "check_labels.py")], cwd=folder, capture_output=True,
                          text=True, timeout=120)


def test_an_edited_graph_cell_passes_the_checksums_but_not_the_import(copy22):
    """A line's reactance doubled, every record rewritten: the in-folder checks pass (they cannot
    tell), the import refuses it from the network file, naming file, row and column."""
    from acopfbench.core.errors import DatasetError
    from acopfbench.data.imported import read_exported
    set_cell(copy22 / "graph" / "ac_line.parquet", "br_x", 3, lambda v: 2 * v)
    reseal(copy22, records=True)
    assert _check_labels(copy22).returncode == 0
    with pytest.raises(DatasetError, match=r"graph/ac_line.parquet row 3: br_x is not the network file's"):
        read_exported(copy22)


def test_a_graph_file_removed_from_every_digest_record_is_still_missed(copy22):
    """graph/shunt.parquet deleted and dropped from data_files, croissant.json and the card (every
    digest record consistent): dataset.json's graph record names it, in check_labels and the import."""
    from acopfbench.core.errors import DatasetError
    from acopfbench.data.imported import read_exported
    gone = "graph/shunt.parquet"
    (copy22 / gone).unlink()
    info = json.loads((copy22 / "dataset.json").read_text())
    del info["data_files"][gone]
    (copy22 / "dataset.json").write_text(json.dumps(info, indent=1, sort_keys=True))
    doc = json.loads((copy22 / "croissant.json").read_text())
    doc["distribution"] = [o for o in doc["distribution"] if o.get("contentUrl") != gone]
    (copy22 / "croissant.json").write_text(json.dumps(doc, indent=1) + "\n")
    card = (copy22 / "README.md").read_text().splitlines()
    (copy22 / "README.md").write_text("\n".join(ln for ln in card if not ln.startswith(f"| `{gone}`")) + "\n")
    reseal(copy22, records=True)
    p = _check_labels(copy22)
    assert p.returncode == 1 and f"{gone}: absent, not rows, dataset.json (graph) records 0" in p.stderr, p.stderr
    with pytest.raises(DatasetError, match=f"{gone}: absent, not rows"):
        read_exported(copy22)


def test_the_scripts_bytecode_is_allowed_and_replaced_with_the_export(export22, copy22):
    """Importing load_graphs.py from the folder writes __pycache__/load_graphs.*.pyc: the checks
    allow it and a new export replaces it; any other file there is still the user's."""
    from acopfbench.core.errors import ConfigError
    from acopfbench.data.check_labels import check_files
    from acopfbench.data.export import export_dataset
    (copy22 / "__pycache__").mkdir()
    (copy22 / "__pycache__" / "load_graphs.cpython-311.pyc").write_bytes(b"\0" * 16)
    assert check_files(copy22) == []
    (copy22 / "__pycache__" / "notes.cpython-311.pyc").write_bytes(b"mine")
    assert check_files(copy22) == ["__pycache__/notes.cpython-311.pyc: not listed in SHA256SUMS"]
    with pytest.raises(ConfigError, match=r"\(__pycache__/notes.cpython-311.pyc\): they would be lost"):
        export_dataset(export22.ds, export22.net, copy22, software=EXPORT22_SOFTWARE)
    (copy22 / "__pycache__" / "notes.cpython-311.pyc").unlink()
    export_dataset(export22.ds, export22.net, copy22, software=EXPORT22_SOFTWARE)
    assert not (copy22 / "__pycache__").exists()
    assert (copy22 / "SHA256SUMS").read_bytes() == (export22.folder / "SHA256SUMS").read_bytes()


def test_the_card_documents_the_graph_view_and_the_conventions(export22):
    """The card's Graph view lists every graph file and column with its unit and how to build a
    graph; Conventions and differences names each convention; the install line for Croissant."""
    from acopfbench.data.graph import graph_columns
    card = (export22.folder / "README.md").read_text()
    graph = card.split("## Graph view", 1)[1].split("\n## ", 1)[0]
    assert "python load_graphs.py --split val" in graph and 'load_graphs(".", "val")' in graph
    for t in GRAPH_FILES:
        block = graph.split(f"### `graph/{t}.parquet`", 1)[1].split("###", 1)[0]
        for c in graph_columns(t):
            assert f"| `{c.name}` | {c.dtype} | {c.unit} | {c.description} |" in block, (t, c.name)
    conv = card.split("## Conventions and differences", 1)[1].split("\n## ", 1)[0]
    for topic in ("angle-difference limits", "transformers", "zero ratings", "split names", "objective"):
        assert f"| {topic} |" in conv, topic
    assert "1.0472" in conv and "`angmin_pm`" in conv and "unlimited" in conv and "`val`" in conv
    assert "0 of 22 branches have a limit here" in conv and "22 of 22 branches differ" in conv
    assert 'pip install "mlcroissant[parquet]"' in card


@pytest.mark.slow  # torch_geometric's first import, 5-10 s on a 2-core machine: in make test-slow
def test_the_shipped_reader_builds_the_projects_graphs(export22):
    """The folder's load_graphs.py gives, for every validation sample ("val"), the graph
    to_heterodata builds from the network file (every tensor); the PowerModels angles, the other
    labels, and a sample's element out (left out of its graph) as documented."""
    pytest.importorskip("torch_geometric", exc_type=ImportError)
    import torch

    from acopfbench.data.folder import ExportedFolder
    from acopfbench.learning.heterodata import to_heterodata
    folder, reader = ExportedFolder(export22.folder), _reader(export22.folder)
    graphs = reader.load_graphs(export22.folder, "val")
    assert len(graphs) == export22.info["counts"]["samples"]["validation"] == 5
    for g in graphs:
        want = to_heterodata(None, int(g.sample), folder=folder, net=export22.net)
        assert set(g.node_types) == set(want.node_types) and set(g.edge_types) == set(want.edge_types)
        for key in ("x", "objective", "f_global", "lower_bound"):
            assert torch.allclose(g[key], want[key]) and g[key].shape == want[key].shape, key
        assert g.objective.dim() == 0 and bool(g.is_global) and bool(g.certified)
        for t in g.node_types:
            for k in ("x", "y"):
                if k in want[t]:
                    assert torch.allclose(g[t][k], want[t][k], rtol=1e-6, atol=1e-6), (t, k)
        for e in g.edge_types:
            assert torch.equal(g[e].edge_index, want[e].edge_index), e
            for k in ("edge_attr", "edge_label"):
                if k in want[e]:
                    assert torch.allclose(g[e][k], want[e][k], rtol=1e-6, atol=1e-5), (e, k)
    pm = reader.load_graphs(export22.folder, "val", angles="powermodels")[0]
    assert pm["bus", "ac_line", "bus"].edge_attr[:, :2].abs().sub(1.0472).abs().max() < 1e-6
    sol = export22.ds.solutions.set_index("sample").loc[[int(g.sample) for g in graphs]]
    assert len(reader.load_graphs(export22.folder, "validation", label="all")) == int(
        (sol.status.eq("ok") & sol.label.isin(["global", "local"])).sum())
    assert len(reader.load_graphs(export22.folder, "val", label="worst_local")) == 5

    frames = {t: pd.read_parquet(export22.folder / "graph" / f"{t}.parquet") for t in GRAPH_FILES}
    row = sol.reset_index().query("label == 'global'").iloc[0]
    smp = export22.ds.samples.set_index("sample").loc[row["sample"]]
    br, gen = np.ones(22, np.int8), np.ones(11, np.int8)
    br[3], gen[2] = 0, 0  # branch file row 3 and generator file row 2 out in this sample
    g = reader.build_graph(reader.Topology(frames), {"pd": smp.pd, "qd": smp.qd, "br_status": br, "gen_status": gen},
                           row.to_dict(), 100.0)
    assert g["bus", "ac_line", "bus"].num_edges == 21 and g["generator"].num_nodes == 10
    link = g["generator", "generator_link", "bus"].edge_index
    assert link[0].tolist() == list(range(10)) and 4 not in link[1].tolist()  # generator 2 sits at bus 4
    assert torch.allclose(g["generator"].y[:, 0], torch.tensor(np.delete(row.pg, 2), dtype=torch.float32))


_ISOLATED = r"""
import contextlib, io, json, sys
sys.modules["acopfbench"] = None          # any import of acopfbench (installed in this venv) now fails
sys.dont_write_bytecode = True
folder = sys.argv[1]
sys.path.insert(0, folder)
import load_graphs
import torch
from torch_geometric.loader import DataLoader
from torch_geometric.nn import GraphConv, to_hetero

graphs = load_graphs.load_graphs(folder, "val")
g = graphs[0]

class GNN(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.c1, self.c2 = GraphConv((-1, -1), 16), GraphConv((-1, -1), 2)

    def forward(self, x, edge_index):
        return self.c2(self.c1(x, edge_index).relu(), edge_index)

torch.manual_seed(0)
model = to_hetero(GNN(), g.metadata(), aggr="sum")
batch = next(iter(DataLoader(graphs, batch_size=len(graphs))))
out = model(batch.x_dict, batch.edge_index_dict)
cli = io.StringIO()
with contextlib.redirect_stdout(cli):
    load_graphs.main([folder, "--split", "val"])
print(json.dumps({
    "file": load_graphs.__file__, "n": len(graphs), "nodes": {t: g[t].num_nodes for t in g.node_types},
    "out": {t: list(v.shape) for t, v in out.items()},
    "finite": all(bool(torch.isfinite(v).all()) for v in out.values()),
    "objective": [list(batch.objective.shape), g.objective.dim()], "cli": json.loads(cli.getvalue()),
    "loaded": sorted(m for m, mod in sys.modules.items() if m.split(".")[0] in ("acopfbench", "casadi") and mod),
}))
"""


@pytest.mark.slow  # a subprocess importing torch_geometric (about 10 s): in make test-slow
def test_the_shipped_reader_runs_without_acopfbench(export22):
    """``python -I`` with acopfbench made unimportable: the folder's load_graphs.py gives the
    validation graphs, their node counts, a to_hetero GraphConv model for OPFDataset's metadata
    runs forward on a batch of them, the command prints the same counts; no module of acopfbench
    or casadi is loaded."""
    pytest.importorskip("torch_geometric", exc_type=ImportError)
    p = subprocess.run([sys.executable, "-I", "-c", _ISOLATED, str(export22.folder)], capture_output=True, text=True,
                       env={"OMP_NUM_THREADS": "1", "PATH": "/usr/bin:/bin"}, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert Path(out["file"]).parent == export22.folder and out["loaded"] == []
    assert out["n"] == 5 and out["nodes"] == {"bus": 22, "generator": 11, "load": 11, "shunt": 0}
    assert out["out"]["bus"] == [5 * 22, 2] and out["out"]["generator"] == [5 * 11, 2] and out["finite"]
    assert out["objective"] == [[5], 0]
    assert out["cli"]["graphs"] == 5 and out["cli"]["split"] == "validation" and out["cli"]["nodes"] == out["nodes"]
    assert not (export22.folder / "__pycache__").exists()
