"""An exported dataset folder read back as a :class:`~acopfbench.data.dataset.LabelledDataset`
(``data.source=<folder>``): the same samples, solutions (Lagrangian targets included), nominal
branches and content meta as the cache it was exported from, so that a run trains and evaluates
on it exactly as on the cache (no cache, no rebuild).

Nothing is used that fails a check, each a :class:`DatasetError` of one line naming the file (and
row and sample):

1. the files (:meth:`~acopfbench.data.folder.ExportedFolder.verify`, before anything but
   ``SHA256SUMS`` is read): ``SHA256SUMS`` (pinned by its own SHA-256 with ``data.source_sha256``),
   the digests of ``dataset.json`` and ``croissant.json`` equal to it, rows and files per split;
2. the network file (inside the folder) has the recorded fingerprint, and so has the content;
3. the label checks of the shipped ``check_labels.py`` (:mod:`acopfbench.data.check_labels`);
4. the evidence no record can forge alone: every sample's ``pd``/``qd`` is the load the dataset's
   sampler draws for that sample (:func:`~acopfbench.data.samplers.from_content`, drawn on the network
   file's loads, the recorded variation and seed), and every label (global and local) is a solution
   of the ACOPF at its sample's load: its state ``x`` holds its ``vm``, ``va``, ``pg``, ``qg``, its
   largest constraint or bound violation is at most
   :data:`~acopfbench.core.tolerances.FEASIBILITY_TOL` (the rule that made it a solution) and its
   objective is the cost of its ``pg``;
5. the graph view (``graph/<type>.parquet``, where the folder has one) is the one the network file
   gives (:func:`acopfbench.data.graph.graph_frames`), cell for cell.

The split columns the export adds (``split``, ``draw``, element statuses) are then dropped and the
rows put back in the cache's order (samples by sample, solutions by sample and branch), so that
:func:`~acopfbench.data.trainset.training_set` draws the same training and test sets."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from acopfbench.core.errors import DatasetError, InputError
from acopfbench.core.tolerances import FEASIBILITY_TOL
from acopfbench.data import check_labels as checks
from acopfbench.data.dataset import LabelledDataset
from acopfbench.data.folder import ExportedFolder, stacked
from acopfbench.data.labelling import Branch

#: Columns the export adds to the cache's tables (and the location columns of the checks).
EXPORT_ONLY = {"samples": ("split", "draw", "br_status", "gen_status"), "solutions": ("split",)}
#: Columns the export derives where the cache lacks them (a dataset labelled by continuation alone).
DERIVED = ("status", "n_optima")
LOCATION = ("at_file", "at_row")

#: A sample's load equals the sampler's to this relative tolerance (the same arithmetic gives the same bits).
LOAD_RTOL = 1e-12
#: A label's objective equals the cost of its pg to this relative tolerance (check_labels' own).
COST_RTOL = checks.RTOL
#: A label's vm, va, pg, qg equal the entries of its state x to this absolute tolerance.
STATE_ATOL = 1e-12


def read_network(folder: ExportedFolder, verified: bool = False, sha256: str | None = None):
    """The folder's network file as a :class:`~acopfbench.grid.network.Network` named by the card's
    case, read only after the folder's files are verified (``verified``: the caller has just
    done so; ``sha256``: the pinned SHA-256 of ``SHA256SUMS``); :class:`DatasetError` when it is
    not a MATPOWER file inside the folder or its fingerprint is not the recorded one.  No content
    of the file is repeated in an error."""
    from acopfbench.grid.network import read_network as read
    if not verified:
        folder.verify(sha256)
    path = folder.network_path()
    try:
        net = read(path)
    except (InputError, ValueError, OSError) as exc:  # a parse error would quote the file: not repeated
        raise DatasetError(f"{path}: the exported network file is not a network acopfbench can read "
                           f"({type(exc).__name__})") from None
    net.name = str(folder.info["case"])
    if net.fingerprint() != (folder.info.get("network") or {}).get("fingerprint"):
        raise DatasetError(f"{path}: the network file's fingerprint differs from dataset.json's")
    return net


def read_exported(root: str | Path, variants=(), net=None, sha256: str | None = None) -> LabelledDataset:
    """The labelled dataset of the exported folder ``root``, after every check of the module
    docstring; ``variants``: the Lagrangian variants the caller needs (:class:`DatasetError` naming
    those the folder lacks); ``net``: the run's network, which must be the folder's (same
    fingerprint); ``sha256``: the SHA-256 its ``SHA256SUMS`` must have (``data.source_sha256``)."""
    t0 = time.perf_counter()
    folder = ExportedFolder(root)
    folder.verify(sha256)
    info = folder.info
    missing = [v for v in variants if v not in info.get("variants", {})]
    if missing:
        raise DatasetError(f"{root}: the exported dataset has no Lagrangian targets of variant(s) {', '.join(missing)} "
                           f"(it holds {', '.join(info.get('variants', {})) or 'none'}); export a dataset built with "
                           f"data.lagrangian_variants=[...,{','.join(missing)}]")
    own = read_network(folder, verified=True)
    if net is not None and net.fingerprint() != info["network"]["fingerprint"]:
        raise DatasetError(f"{root}: exported from network {info['case']} (fingerprint "
                           f"{info['network']['fingerprint'][:12]}), not the run's {net.name} "
                           f"({net.fingerprint()[:12]}): run with the folder's network")
    try:
        tables = {t: checks.read_table(folder.root, t) for t in checks.TABLES}
    except checks.CheckStop as exc:
        raise DatasetError(f"{folder.root}/{exc}") from None
    problems, _ = checks.check_rows(folder.root, tables["samples"], tables["solutions"], tables["branches"])
    if problems:
        more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
        raise DatasetError(f"{folder.root}: {problems[0]}{more}; `python check_labels.py` in the folder lists "
                           f"every problem")
    check_graph(folder, own)
    check_evidence(folder, own, tables["samples"], tables["solutions"])
    derived = [c for c in DERIVED if c in tables["samples"]] if not info["content"].get("label_starts") else []
    samples = tables["samples"].drop(columns=[*EXPORT_ONLY["samples"], *LOCATION, *derived])
    samples = samples.sort_values("sample", kind="stable").reset_index(drop=True)
    sol = tables["solutions"].drop(columns=[*EXPORT_ONLY["solutions"], *LOCATION])
    sol = sol.sort_values(["sample", "branch"], kind="stable").reset_index(drop=True)
    br = tables["branches"].drop(columns=[c for c in ("split", *LOCATION) if c in tables["branches"]])
    br = br.sort_values("branch")
    branches = [Branch(index=int(r.branch), objective=float(r.objective), found_by=str(r.found_by),
                       x=np.asarray(r.x, float), lam_x=np.asarray(r.lam_x, float), lam_g=np.asarray(r.lam_g, float))
                for r in br.itertuples()]
    meta = {"content": info["content"], "created": info.get("created", "unknown"), "key": info.get("key"),
            "n_samples": int(len(samples)), "variants": info.get("variants", {}),
            "software": (info.get("software") or {}).get("build"), "source": "exported folder"}
    ds = LabelledDataset(samples=samples, solutions=sol, meta=meta, branches=branches, path=str(folder.root))
    ds.build_time_s = time.perf_counter() - t0
    ds.require_global()
    return ds


#: The file of an export whose dataset's loads follow a profile: the series (:func:`acopfbench.data.samplers.profile_csv`).
PROFILE_FILE = "load_profile.csv"


def _sampler_words(sampler: dict) -> str:
    if sampler.get("kind") == "uniform_per_bus":
        return f"per-bus factor U(1 - {sampler['variation']}, 1 + {sampler['variation']}), seed {sampler['seed']}"
    params = ", ".join(f"{k} {v}" for k, v in sampler.items() if k not in ("kind", "profile_sha256"))
    return f"sampler {sampler.get('kind')}: {params}"


def _where(root: Path, r, branch: bool = True) -> str:
    return f"{root}/{r.at_file} row {r.at_row} (sample {r.sample}" + (f", branch {r.branch})" if branch else ")")


def check_evidence(folder: ExportedFolder, net, samples, solutions) -> None:
    """Check 4 of the module docstring on the tables of :func:`acopfbench.data.check_labels.read_table`
    (their ``at_file``/``at_row`` name the row): :class:`DatasetError` at the first failure."""
    from acopfbench.opf.acopf import ACOPF
    root, content = folder.root, folder.info.get("content") or {}
    if content.get("network") != net.fingerprint():
        raise DatasetError(f"{root}/dataset.json: its content's network fingerprint is not the network file's")
    if content.get("topology"):  # the labels are solutions of each sample's modified network
        raise DatasetError(f"{root}/dataset.json: topology {content['topology'].get('kind')!r} (one element out per "
                           "sample): importing an export whose topology varies is not supported yet (its labels "
                           "would be checked on the intact network); read its tables with pandas or load_graphs.py")
    sampler = content.get("sampler") or {}
    from acopfbench.core.errors import ConfigError
    from acopfbench.data.samplers import from_content
    try:
        drawer, seed = from_content(sampler, root / PROFILE_FILE if (root / PROFILE_FILE).is_file() else None)
    except ConfigError as exc:
        raise DatasetError(f"{root}/dataset.json: load sampler {sampler.get('kind')!r}: {exc}, so the samples' "
                           f"loads cannot be checked") from None
    ids = samples["sample"].to_numpy(int)
    want = dict(zip(("pd", "qd"), drawer.draw(net.pd, net.qd, ids, seed)))
    loads = {}
    for c in ("pd", "qd"):
        got = stacked(samples, c)
        if got.shape != want[c].shape:
            raise DatasetError(f"{root}/{samples.at_file.iloc[0]}: {c} has {got.shape[1:]} entries per row, "
                               f"the network {net.n_bus} buses")
        bad = ~np.isclose(got, want[c], rtol=LOAD_RTOL, atol=LOAD_RTOL * np.abs(want[c]).max()).all(axis=1)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            r = next(samples.iloc[[i]].itertuples())
            bus = int(np.argmax(np.abs(got[i] - want[c][i])))
            raise DatasetError(f"{_where(root, r, branch=False)}: {c} is not the load the dataset's sampler draws "
                               f"for this sample ({_sampler_words(sampler)}, on the network file's loads): "
                               f"{got[i][bus]:.6g} p.u. at bus {int(net.bus_ids[bus])}, the sampler's "
                               f"{want[c][i][bus]:.6g} p.u.")
        loads[c] = dict(zip(ids.tolist(), got))
    labelled = solutions[solutions.label.isin(["global", "local"])]
    if not len(labelled):
        return
    acopf = ACOPF(net)
    nx = acopf.i_qg.stop
    for r in labelled.itertuples():
        x = np.asarray(r.x, float).ravel()
        if x.size != nx or not np.isfinite(x).all():
            raise DatasetError(f"{_where(root, r)}: the {r.label} label's state x has {x.size} entries"
                               f"{'' if x.size != nx else ' with NaN or inf'}, expected {nx} finite ones")
        for name, part in zip(("va", "vm", "pg", "qg"), acopf.unpack(x)):
            v = np.asarray(getattr(r, name), float).ravel()
            if v.shape != part.shape or not np.allclose(v, part, rtol=0, atol=STATE_ATOL):
                raise DatasetError(f"{_where(root, r)}: the {r.label} label's {name} is not the one its state x holds")
        p = np.r_[loads["pd"][r.sample], loads["qd"][r.sample]]
        viol = acopf.violation(x, p[:net.n_bus], p[net.n_bus:])
        if not viol <= FEASIBILITY_TOL:
            raise DatasetError(f"{_where(root, r)}: the {r.label} label is not a solution of the ACOPF at its "
                               f"sample's load (largest violation of the power balance, limits or bounds "
                               f"{viol:.3g} p.u., at most {FEASIBILITY_TOL:g} allowed)")
        cost = net.total_cost(acopf.unpack(x)[2])
        if not abs(cost - r.objective) <= COST_RTOL * max(1.0, abs(cost)):
            raise DatasetError(f"{_where(root, r)}: the {r.label} label's objective {r.objective:.6f} $/h is not "
                               f"the cost of its pg ({cost:.6f} $/h)")


def check_graph(folder: ExportedFolder, net) -> None:
    """Check 5 of the module docstring: :class:`DatasetError` naming the first graph table, column
    and row that differs from the network file's (NaN equal to NaN, -inf to -inf)."""
    import pandas as pd

    from acopfbench.data.graph import graph_frames
    files = (folder.info.get("graph") or {}).get("files") or {}
    want = graph_frames(net) if files else {}
    for kind, rel in sorted(files.items()):
        got = pd.read_parquet(folder.root / rel)
        if kind not in want or list(got.columns) != list(want[kind].columns) or len(got) != len(want[kind]):
            raise DatasetError(f"{folder.root}/{rel}: not the {kind} table of the network file (its columns or rows)")
        for c in got.columns:
            a, b = got[c].to_numpy(), want[kind][c].to_numpy()
            same = (a == b) | (pd.isna(a) & pd.isna(b))
            if not np.all(same):
                raise DatasetError(f"{folder.root}/{rel} row {int(np.flatnonzero(~same)[0])}: {c} is not the "
                                   f"network file's (the graph view is the network's topology, not data)")
