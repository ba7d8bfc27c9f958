"""The training views over an exported folder (acopfbench/learning/folder_dataset.py and
heterodata.py): a torch DataLoader yields batches of the documented shapes without casadi in the
process, and ``to_heterodata`` gives OPFDataset-schema HeteroData that validates and goes through
a small ``to_hetero`` GNN (skipped where torch_geometric is not installed)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from tests.conftest import REPO

_LOADER = """
import json, sys
from torch.utils.data import DataLoader
from acopfbench.learning.folder_dataset import SHAPES, ExportedOPFDataset
ds = ExportedOPFDataset(sys.argv[1], "train")
batch = next(iter(DataLoader(ds, batch_size=8, shuffle=True)))
print(json.dumps({"n": len(ds), "shapes": {k: list(v.shape) for k, v in batch.items()}, "doc": SHAPES,
                  "casadi": "casadi" in sys.modules, "solver": sorted(m for m in sys.modules if m.startswith("acopfbench.opf"))}))
"""


@pytest.mark.slow  # 3.8 s, a subprocess: in make test-slow (make test under 3 minutes on a 2.0 GHz machine)
def test_a_dataloader_yields_documented_shapes_without_casadi(export22):
    env = {"PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1", "PATH": "/usr/bin:/bin"}
    p = subprocess.run([sys.executable, "-c", _LOADER, str(export22.folder)], capture_output=True, text=True,
                       env=env, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    out = json.loads(p.stdout)
    assert out["casadi"] is False and out["solver"] == []
    dims = export22.info["dims"]
    assert out["n"] == export22.info["counts"]["samples"]["train"]
    for key, dim in out["doc"].items():
        assert out["shapes"][key] == ([8] if dim is None else [8, dims[dim]]), key


def test_items_hold_the_global_and_the_worst_local_label(export22):
    from acopfbench.learning.folder_dataset import ExportedOPFDataset
    glob = ExportedOPFDataset(export22.folder, "test", dtype=__import__("torch").float64)
    loc = ExportedOPFDataset(export22.folder, "test", label="worst_local", dtype=glob.data["pd"].dtype)
    sol = export22.ds.solutions.set_index(["sample", "branch"])
    s = int(glob[0]["sample"])
    assert bool(glob[0]["is_global"]) and not bool(loc[0]["is_global"])
    assert float(glob[0]["objective"]) == sol.loc[(s, 0), "objective"]
    assert np.array_equal(loc[0]["vm"].numpy(), sol.loc[(s, 1), "vm"])
    assert bool(glob[0]["certified"])


def test_to_heterodata_validates_and_feeds_a_hetero_gnn(export22):
    pytest.importorskip("torch_geometric", exc_type=ImportError)
    import torch
    from torch_geometric.loader import DataLoader
    from torch_geometric.nn import SAGEConv, to_hetero

    from acopfbench.data.folder import ExportedFolder
    from acopfbench.learning.heterodata import branch_flows, to_heterodata
    folder = ExportedFolder(export22.folder)
    samples = folder.frame("samples", "train")["sample"].tolist()[:4]
    graphs = [to_heterodata(None, s, folder=folder) for s in samples]
    g = graphs[0]
    assert g.validate()
    assert set(g.node_types) == {"bus", "generator", "load", "shunt"}
    assert ("bus", "ac_line", "bus") in g.edge_types and ("bus", "transformer", "bus") in g.edge_types
    assert tuple(g["bus"].x.shape) == (22, 4) and tuple(g["generator"].x.shape) == (11, 11)
    assert tuple(g["bus", "ac_line", "bus"].edge_attr.shape[1:]) == (9,)
    assert bool(g.is_global) and bool(g.certified) and float(g.objective) > 0

    # the flows are the label's: the power balance closes at every bus
    net = __import__("acopfbench.grid.network", fromlist=["read_network"]).read_network(
        export22.folder / "case22loop.m")
    row = export22.ds.solutions.query(f"sample == {samples[0]} and branch == 0").iloc[0]
    pf, _, pt, _ = branch_flows(net, np.asarray(row.vm), np.asarray(row.va))
    inj = np.bincount(net.f_bus, pf, net.n_bus) + np.bincount(net.t_bus, pt, net.n_bus)
    gen = np.bincount(net.gen_bus, np.asarray(row.pg), net.n_bus)
    load = export22.ds.samples.set_index("sample").at[samples[0], "pd"]
    assert np.abs(inj + load - gen).max() < 1e-6

    class GNN(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.c1, self.c2 = SAGEConv((-1, -1), 16), SAGEConv((-1, -1), 2)

        def forward(self, x, edge_index):
            return self.c2(self.c1(x, edge_index).relu(), edge_index)

    model = to_hetero(GNN(), g.metadata(), aggr="sum")
    batch = next(iter(DataLoader(graphs, batch_size=4)))
    out = model(batch.x_dict, batch.edge_index_dict)
    assert tuple(out["bus"].shape) == (4 * 22, 2) and torch.isfinite(out["bus"]).all()
    loss = torch.nn.functional.mse_loss(out["bus"], batch["bus"].y)
    loss.backward()


def test_the_torch_view_verifies_the_folder_first(export22, tmp_path):
    """A folder whose Parquet file was changed after the export is refused by the training view,
    naming the file, before any row is read."""
    import shutil
    from acopfbench.core.errors import DatasetError
    from acopfbench.learning.folder_dataset import ExportedOPFDataset
    bad = tmp_path / "altered"
    shutil.copytree(export22.folder, bad)
    f = sorted((bad / "samples").glob("train-*.parquet"))[0]
    f.write_bytes(f.read_bytes()[:-8] + b"\0" * 8)
    with pytest.raises(DatasetError, match="train-00000-of-00001.parquet"):
        ExportedOPFDataset(bad)
    assert len(ExportedOPFDataset(export22.folder)) > 0
