"""The atlas's data (:mod:`acopfbench.atlas`): the archive's optimum counts, the tracked runs of
``experiment=atlas``, and per network its discovery record and a certificate of its global optimum.

* :data:`ARCHIVE`: per network, the number of local optima and their spread (worst over global,
  %) that the Bukhsh et al. LocalOpt archive lists (facts, each with its source);
* :func:`load_runs`: one row per job run (FINISHED or FAILED) of the atlas sweeps, the latest per
  network, method and local fraction, with its metrics, error and git commit;
* :func:`discovery_record`: the optima that the dataset's discovery found (``branches.json`` of
  the dataset a run used);
* :func:`certify_nominal`: whether the global optimum found is proved globally optimal at nominal
  load (:class:`acopfbench.certify.certificate.Certifier`: SOC, then the chordal SDP where SOC does not).
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from acopfbench.core.errors import ReportError
from acopfbench.reporting.run_reader import latest, open_experiment, search_runs, sweep_ids
from acopfbench.grid.cases import ALIASES
from acopfbench.reporting.paper_report import method_label  # the one definition of the runs' method labels
from acopfbench.tracking.provenance import valid_commit

log = logging.getLogger(__name__)

INDEX_URL = "http://www.maths.ed.ac.uk/optenergy/LocalOpt/index.html"


@dataclass(frozen=True)
class ArchiveEntry:
    """What the archive lists for one network: ``n_optima`` local optima (the global included),
    spread ``spread_pct`` = (worst - global) / global in % (None: not listed), and where from."""

    n_optima: int
    spread_pct: float | None
    source: str


_INDEX = f"LocalOpt index ({INDEX_URL})"
_KNOWN = "../shared/cases/bukhsh/KNOWN_OPTIMA.md"

#: The archive's counts (W. A. Bukhsh, A. Grothey, K. McKinnon, P. Trodden, "Local solutions of the
#: optimal power flow problem", IEEE Trans. Power Systems 28(4), 2013, and its online archive).
ARCHIVE: dict[str, ArchiveEntry] = {
    "WB2": ArchiveEntry(2, 3.18, _INDEX),
    "WB3": ArchiveEntry(2, 0.21, _INDEX),
    "WB5": ArchiveEntry(2, 14.34, _INDEX),
    "LMBM3": ArchiveEntry(5, 69.94, _INDEX),
    "WB5mod": ArchiveEntry(3, 117.32, _INDEX),
    "case9mod": ArchiveEntry(4, 50.80, _INDEX),
    "case22loop": ArchiveEntry(2, 30.63, f"{_KNOWN} (4538.80093 and 5929.14142)"),
    "case30loopmod": ArchiveEntry(3, None, "the archive's table of networks (the index lists a case30loopmod1 with 3 optima, "
                                           "132.90 %; not assumed to be this file)"),
    "case39": ArchiveEntry(1, None, f"{_KNOWN} (a single solution known)"),
    "case39mod1": ArchiveEntry(2, 115.48, _INDEX),
    "case39mod2": ArchiveEntry(16, 0.53, _INDEX),
    "case118mod": ArchiveEntry(3, 50.97, _INDEX),
}

#: The networks defined as the archive's table describes them where the shipped file differs: the
#: atlas's name (file + :func:`acopfbench.grid.modify.label`) -> the archive row it is.
ARCHIVE_VARIANTS: dict[str, str] = {"WB5+vm0.9_1.1": "WB5mod", "case9mod+qmin-3": "case9mod",
                                    "case39mod1+load0.9": "case39mod1"}
ARCHIVE.update({name: ARCHIVE[row] for name, row in ARCHIVE_VARIANTS.items()})

#: Each archive variant as file + modifications (the atlas grid's ``case`` and ``modify``).
VARIANT_MODIFICATIONS: dict[str, tuple[str, list[dict]]] = {
    "WB5+vm0.9_1.1": ("WB5", [{"vm": [0.9, 1.1]}]),
    "case9mod+qmin-3": ("case9mod", [{"qmin": -3}]),
    "case39mod1+load0.9": ("case39mod1", [{"load": 0.9}]),
}

#: The global solver's records (``benchmarks/bench_global.py``: SCIP at nominal load), by network.
GLOBAL_RESULTS = Path(__file__).resolve().parents[2] / "benchmarks" / "RESULTS_global.json"


def global_result(name: str, path: Path | None = None) -> dict | None:
    """The global solver's record of network ``name`` (lower bound, gap, proved, time, SCIP
    version), None where it was not run (or the file is absent, as in an installed package)."""
    f = Path(path or GLOBAL_RESULTS)
    if not f.is_file():
        return None
    return json.loads(f.read_text()).get(name)

#: Per network: whether it is the archive's network or the file's, and why the two differ (the
#: README's "Where the file and the archive differ" gives the measurements).
AS_DESCRIBED: dict[str, str] = {
    "WB5mod": "the file's: WB5mod.m changes Q bounds and costs; the archive's WB5mod (+-10 % voltage bounds) is "
              "WB5+vm0.9_1.1",
    "WB5+vm0.9_1.1": "the archive's WB5mod: WB5.m with vm in [0.9, 1.1], the table's words",
    "case9mod": "the file's: Qmin = -5 MVAr (a statement after the tables), the archive's table says -3",
    "case9mod+qmin-3": "the archive's words: case9mod.m with Qmin = -3 MVAr",
    "case39mod1": "the file's: one optimum at its own load",
    "case39mod1+load0.9": "case39mod1.m at 0.9x its load, where a second optimum exists (the archive lists two; "
                          "its table does not say at which load)",
}

#: The atlas's networks in the order of its grid (conf/experiment/atlas.yaml): by size, each
#: archive variant after its file.
NETWORKS = ["WB2", "WB3", "WB5", "LMBM3", "WB5mod", "WB5+vm0.9_1.1", "case9mod", "case9mod+qmin-3", "case22loop",
            "case30loopmod", "case39", "case39mod1", "case39mod1+load0.9", "case39mod2", "case118mod"]

#: The methods of the atlas (labels as :func:`method_label` writes them), in table order.
METHODS = ["flat", "random", "lagrangian", "lagrangian[diffbound]", "baker2020", "regression",
           "lagrangian_relabel"]


def network_name(case: str, modify=None) -> str:
    """The network's name of a run's ``case`` parameter: a bundled alias by its registry name, a
    path by its file name (``../shared/cases/bukhsh/WB2.m`` -> ``WB2``), with the label of its
    modifications ``modify`` (the run's ``modify`` param: ``WB5+vm0.9_1.1``) where it has any."""
    from acopfbench.grid.modify import label, normalise
    c = str(case)
    name = ALIASES.get(c, Path(c).stem if c.endswith(".m") else c)
    mods = normalise(modify)
    return f"{name}+{label(mods)}" if mods else name


def load_network(case: str, modify=None):
    """The network a run solved: ``case`` read, its modifications ``modify`` applied."""
    from acopfbench.grid.cases import load_case
    from acopfbench.grid.modify import apply_modifications
    return apply_modifications(load_case(case), modify or None)


def atlas_sweeps(client, experiment_id: str, sweep: str | None, uri: str = "") -> list[str]:
    """The parent runs to read: those named by ``sweep`` (run ids or prefixes, or run names,
    comma-separated), else every sweep whose overrides hold ``experiment=atlas``."""
    parents = search_runs(client, uri, experiment_id, "tags.`acopfbench.kind` = 'sweep'", max_results=5000)
    if sweep:
        return sweep_ids(parents, sweep, "the experiment; list them in the MLflow UI")
    return [r.info.run_id for r in parents if _is_atlas(r)]


def _is_atlas(parent) -> bool:
    """A sweep of ``experiment=atlas``: by its logged overrides or, where those were not logged
    (a store that was busy), by the ``multirun.yaml`` in its sweep directory."""
    if "experiment=atlas" in parent.data.params.get("overrides", "").split():
        return True
    f = Path(parent.data.tags.get("acopfbench.sweep_dir", "")) / "multirun.yaml"
    return f.is_file() and "- experiment=atlas" in f.read_text()


#: One atlas row per network, method and local fraction (the latest run of each).
ATLAS_KEYS = ["network", "method", "local_frac"]


def run_row(r) -> dict:
    """One job run as a row: identity, status, error, provenance, the dataset it used, metrics."""
    p, tags = r.data.params, r.data.tags
    return {"run_id": r.info.run_id, "start_time": r.info.start_time, "status": r.info.status,
            "network": network_name(p.get("case", ""), p.get("modify")), "case": p.get("case", ""),
            "modify": p.get("modify") or "", "method": method_label(p),
            "local_frac": float(p.get("local_frac", "nan")), "seed": p.get("seed"),
            "n_samples": p.get("data.n_samples"), "error": tags.get("error", ""),
            "commit": tags.get("mlflow.source.git.commit", ""), "dirty": tags.get("acopfbench.git_dirty", ""),
            "run_dir": tags.get("run_dir"), "parent": tags.get("mlflow.parentRunId"), **r.data.metrics}


def load_runs(uri: str, experiment: str, sweep: str | None = None) -> pd.DataFrame:
    """The atlas's job runs (FINISHED or FAILED; a KILLED or RUNNING one is left out) from the
    MLflow store at ``uri``: see :func:`atlas_sweeps` for which sweeps."""
    client, exp_id = open_experiment(uri, experiment, "run python -m acopfbench -m experiment=atlas")
    parents = set(atlas_sweeps(client, exp_id, sweep, uri))
    if not parents:
        raise ReportError(f"no sweep of experiment=atlas at {uri}; run python -m acopfbench -m experiment=atlas")
    rows = []
    for r in search_runs(client, uri, exp_id, "tags.`acopfbench.kind` = 'job'"):
        if r.info.status in ("FINISHED", "FAILED") and r.data.tags.get("mlflow.parentRunId") in parents:
            rows.append(run_row(r))
    return latest(rows, ATLAS_KEYS)


# ------------------------------------------------------------------------------------------------
# per network: discovery and certificate
# ------------------------------------------------------------------------------------------------

@dataclass
class Discovery:
    """The nominal optima a network's dataset was built on (``branches.json``)."""

    objectives: list[float]
    found_by: list[str]
    starts: int | None
    converged: int | None
    time_s: float | None
    dataset_path: str

    @property
    def n_optima(self) -> int:
        return len(self.objectives)

    @property
    def spread_pct(self) -> float:
        """(worst - global) / global in % (0 with one optimum, NaN with none)."""
        if not self.objectives:
            return float("nan")
        return 100.0 * (max(self.objectives) - min(self.objectives)) / min(self.objectives)


def discovery_record(runs: pd.DataFrame, cache_dir: str | Path | None = None) -> Discovery | None:
    """The discovery record of the dataset a network's runs used: the ``branches.json`` of the
    dataset named in the newest finished run's ``context.json``; where no run finished (every job
    failed, e.g. a DatasetError), the newest ``<network>-<key>/branches.json`` in ``cache_dir``
    (default ``runs/datasets``); None where neither exists."""
    done = runs[runs.status == "FINISHED"].sort_values("start_time", ascending=False)
    for rd in done.run_dir.dropna():
        ctx = Path(rd) / "context.json"
        if not ctx.is_file():
            continue
        path = json.loads(ctx.read_text()).get("dataset_path")
        if path and (Path(path) / "branches.json").is_file():
            return _read_discovery(Path(path))
    if len(runs) and not len(done):
        found = sorted(Path(cache_dir or Path("runs") / "datasets").glob(f"{runs.network.iloc[0]}-*/branches.json"),
                       key=lambda f: f.stat().st_mtime)
        if found:
            return _read_discovery(found[-1].parent)
    return None


def _read_discovery(path: Path) -> Discovery:
    info = json.loads((path / "branches.json").read_text())
    br = info.get("branches") or info.get("optima") or []
    return Discovery(objectives=[float(b["objective"]) for b in br], found_by=[str(b.get("found_by", "")) for b in br],
                     starts=info.get("starts"), converged=info.get("converged"), time_s=info.get("time_s"),
                     dataset_path=str(path))


@dataclass
class NominalCertificate:
    """The certificate of a network's global optimum at nominal load."""

    certified: bool
    gap: float
    kind: str
    lower_bound: float
    time_s: float


def certify_nominal(case: str, f_global: float, modify=None) -> NominalCertificate:
    """Certify ``f_global`` ($/h) as the global optimum of ``case`` (with ``modify`` applied) at
    nominal load (SOC, then the chordal SDP where SOC does not certify); ``gap`` NaN where no bound
    was proved."""
    from acopfbench.certify.certificate import Certifier
    net = load_network(case, modify)
    res, gap, ok = Certifier(net).certify(float(f_global))
    return NominalCertificate(certified=bool(ok), gap=float(gap), kind=str(res.kind), lower_bound=float(res.lower_bound),
                              time_s=float(res.solve_time_s + res.verify_time_s + res.build_time_s))


DISCOVERY_FILES = ("acopfbench/discovery", "acopfbench/app/discover.py",  # git pathspecs (and before the layers:)
                   "acopfbench/discovery*.py", "acopfbench/" + "discover.py")


def discovery_version(runs: pd.DataFrame) -> str:
    """Which discovery built a network's dataset: the commit of the network's earliest run (the
    one that built the dataset; ``+dirty`` where its tree had changes) and, where this checkout
    knows that commit, the last commit before it that changed :data:`DISCOVERY_FILES`."""
    if not len(runs):
        return "?"
    r = runs.sort_values("start_time").iloc[0]
    raw = str(r.commit or "") if r.commit == r.commit else ""  # NaN where the run has no commit tag
    if not raw:
        return "?"
    c = valid_commit(raw)
    if c is None:  # a tag that is no commit id is never handed to git (it could read as an option)
        log.warning("atlas: run %s records mlflow.source.git.commit=%r, which is not a commit id (7-40 hex "
                    "digits); its commit is reported as unknown", r.get("run_id", "?"), raw[:80])
        return "?"
    out = f"{c[:7]}{'+dirty' if str(r.dirty).lower() == 'true' else ''}"
    import subprocess
    try:  # --end-of-options: whatever follows is a revision, never an option (git >= 2.24)
        d = subprocess.run(["git", "log", "-1", "--format=%h", "--end-of-options", c, "--", *DISCOVERY_FILES],
                           capture_output=True, text=True, timeout=10, cwd=Path(__file__).resolve().parents[2],
                           stdin=subprocess.DEVNULL).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        d = ""
    return f"{out} (discovery {d})" if valid_commit(d) else out


def instance_summary(run_dir: str | None, rtol: float = 1e-4) -> str:
    """Why a run's test loads missed the global, from its ``instances.parquet``: the final
    solve's statuses where it failed (``Infeasible_Problem_Detected 24``) and, where it converged
    above the global, how many and their median cost ratio; '' where the file is gone."""
    f = Path(run_dir or "") / "instances.parquet"
    if not run_dir or not f.is_file():
        return ""
    df = pd.read_parquet(f)
    parts = []
    bad = df[~df.success.astype(bool)]
    if len(bad) and "status" in bad:
        parts.append("failed solves: " + ", ".join(f"{k} {v}" for k, v in bad.status.value_counts().items()))
    ok = df[df.success.astype(bool)]
    if len(ok) and "objective" in ok:
        ratio = ok.objective.astype(float) / ok.f_global.astype(float)
        above = ratio[ratio > 1 + rtol]
        if len(above):  # grouped by ratio (2 decimals): which other optimum the loads ended at
            groups = above.round(2).value_counts().sort_index()
            parts.append(f"{len(above)} converged above the global (" +
                         ", ".join(f"{n} at ratio ~{r:.2f}" for r, n in groups.items()) + ")")
    return "; ".join(parts)


def metric(runs: pd.DataFrame, method: str, lf: float, key: str) -> float:
    """One metric of the (latest) run of ``method`` at local fraction ``lf``; NaN where absent."""
    sel = runs[(runs.method == method) & np.isclose(runs.local_frac.astype(float), lf)]
    if not len(sel) or key not in sel or sel.iloc[-1].status != "FINISHED":
        return float("nan")
    v = sel.iloc[-1][key]
    return float(v) if v is not None else float("nan")
