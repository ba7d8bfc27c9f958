"""A ``torch.utils.data.Dataset`` over an exported dataset folder (:mod:`acopfbench.data.export`):
one item per sample of a split, its load and one label's solution.  Reads the Parquet files with
pyarrow (:mod:`acopfbench.data.folder`) and imports neither casadi nor the solver stack.

An item is a dict of tensors (``B`` = batch size after the default ``DataLoader`` collation):

==============================  =============  ====================================================
key                             batch shape    meaning
==============================  =============  ====================================================
``sample``                      (B,)           sample index (int64)
``pd``, ``qd``                  (B, n_bus)     the load, p.u.
``vm``, ``va``                  (B, n_bus)     the label's voltages (p.u., rad)
``pg``, ``qg``                  (B, n_gen)     its dispatch, p.u.
``lam_p``, ``lam_q``            (B, n_bus)     its multipliers, $/h per p.u. (LMP $/MWh = lam_p / baseMVA)
``objective``                   (B,)           its cost, $/h
``f_global``, ``lower_bound``   (B,)           the sample's global cost and certified lower bound, $/h
``certified``                   (B,)           the sample's global label is certified (bool)
``is_global``                   (B,)           the item's label is the global one (bool)
==============================  =============  ====================================================

``label="global"`` gives each sample's global label; ``label="worst_local"`` its costliest strictly
local one (the local label of acopfbench's training sets), NaN where the sample has none.
"""

from __future__ import annotations

import numpy as np
import torch
from torch.utils.data import Dataset

from acopfbench.core.errors import ConfigError
from acopfbench.data.folder import ExportedFolder, stacked

#: Each item's array keys and the dimension of their last axis (``None``: a scalar per item).
SHAPES = {"sample": None, "pd": "n_bus", "qd": "n_bus", "vm": "n_bus", "va": "n_bus", "pg": "n_gen",
          "qg": "n_gen", "lam_p": "n_bus", "lam_q": "n_bus", "objective": None, "f_global": None,
          "lower_bound": None, "certified": None, "is_global": None}

LABELS = ("global", "worst_local")
_SOLUTION = ("vm", "va", "pg", "qg", "lam_p", "lam_q")


def _label_rows(sol, label: str):
    ok = sol[sol.status == "ok"]
    if label == "global":
        rows = ok[ok.label == "global"]
    else:
        rows = ok[ok.label == "local"].sort_values(["sample", "objective"]).groupby("sample").tail(1)
    return rows.set_index("sample")


class ExportedOPFDataset(Dataset):
    """The samples of ``split`` (a name or a tuple of names) of the exported folder ``root``, each
    with its ``label`` (see the module docstring), as tensors of ``dtype`` (floats); the folder's
    files are verified first (``verify=False`` skips it, for a folder verified already)."""

    def __init__(self, root, split="train", label: str = "global", dtype: torch.dtype = torch.float32,
                 verify: bool = True):
        if label not in LABELS:
            raise ConfigError(f"label={label!r}: expected one of {', '.join(LABELS)}")
        self.folder = ExportedFolder(root)
        if verify:  # the files checked against every record of the export before any is read
            self.folder.verify()
        self.dims = self.folder.dims
        smp = self.folder.frame("samples", split)
        rows = _label_rows(self.folder.frame("solutions", split), label).reindex(smp["sample"])
        n_bus, n_gen = self.dims["n_bus"], self.dims["n_gen"]
        nan = {"n_bus": np.full(n_bus, np.nan), "n_gen": np.full(n_gen, np.nan)}
        self.data: dict[str, torch.Tensor] = {"sample": torch.tensor(smp["sample"].to_numpy(np.int64))}
        for k in ("pd", "qd"):
            self.data[k] = torch.tensor(stacked(smp, k), dtype=dtype)
        for k in _SOLUTION:
            cells = [v if isinstance(v, np.ndarray) else nan[SHAPES[k]] for v in rows[k].to_numpy()]
            self.data[k] = torch.tensor(np.stack(cells) if cells else np.empty((0, len(nan[SHAPES[k]]))),
                                           dtype=dtype)
        self.data["objective"] = torch.tensor(rows["objective"].to_numpy(np.float64), dtype=dtype)
        for k in ("f_global", "lower_bound"):
            vals = smp[k].to_numpy(np.float64) if k in smp else np.full(len(smp), np.nan)
            self.data[k] = torch.tensor(vals, dtype=dtype)
        cert = smp["certified"].to_numpy(bool) if "certified" in smp else np.zeros(len(smp), bool)
        self.data["certified"] = torch.tensor(cert)
        self.data["is_global"] = torch.tensor((rows["label"] == "global").to_numpy(bool))

    def __len__(self) -> int:
        return int(self.data["sample"].shape[0])

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        return {k: v[i] for k, v in self.data.items()}
