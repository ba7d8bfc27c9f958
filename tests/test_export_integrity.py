"""The export deletes nothing it did not write, and the import back cannot be fed forged data or
mislabel a run (acopfbench/data/export.py, folder.py, imported.py, check_labels.py and
bench/run_data.py's ``data.source``): an ``export.dir`` that is not provably an earlier export is
refused and kept; the printed SHA-256 of ``SHA256SUMS`` pins the folder (``data.source_sha256``);
the checksums, ``dataset.json``, ``croissant.json`` and the card are held together; an edit with
every record rewritten is still refused by the evidence of the rows (the sampler's loads, the
ACOPF's constraints, the labels' checks); ``case``, ``modify`` and ``data.*`` with ``data.source``
are the folder's or refused."""

from __future__ import annotations

import hashlib
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from omegaconf import OmegaConf, read_write

from tests.conftest import EXPORT22_SOFTWARE, REPO
from tests.test_solve import run_cli

TRAIN = {t: f"{t}/train-00000-of-00001.parquet" for t in ("samples", "solutions")}


# ------------------------------------------------------------------------------------------------
# forging a copy: one cell changed, then SHA256SUMS (and, with records=True, dataset.json's
# data_files, croissant.json's FileObjects and the card's contents) recomputed, as a forger would
# ------------------------------------------------------------------------------------------------

def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def set_cell(path: Path, column: str, row: int, fn) -> None:
    tab = pq.read_table(path)
    i = tab.schema.get_field_index(column)
    values = tab.column(column).to_pylist()
    values[row] = fn(values[row])
    pq.write_table(tab.set_column(i, tab.schema.field(i), pa.array(values, tab.schema.field(i).type)), path)


def reseal(folder: Path, records: bool = False) -> None:
    """SHA256SUMS recomputed over every file; with ``records`` first every other record of the
    digests rewritten to match (the consistent forgery)."""
    if records:
        info = json.loads((folder / "dataset.json").read_text())
        for p, rec in info["data_files"].items():
            rec["sha256"], rec["bytes"] = _sha(folder / p), (folder / p).stat().st_size
        (folder / "dataset.json").write_text(json.dumps(info, indent=1, sort_keys=True))
        doc = json.loads((folder / "croissant.json").read_text())
        for o in doc["distribution"]:
            if o.get("@type") == "cr:FileObject":
                o["sha256"] = _sha(folder / o["contentUrl"])
        (folder / "croissant.json").write_text(json.dumps(doc, indent=1) + "\n")
        card = re.sub(r"\| `([^`]+)` \| (\d*) \| (\d+) \| `[0-9a-f]{16}\.\.\.` \|",
                      lambda m: f"| `{m[1]}` | {m[2]} | {m[3]} | `{_sha(folder / m[1])[:16]}...` |",
                      (folder / "README.md").read_text())
        (folder / "README.md").write_text(card)
    files = sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*")
                   if p.is_file() and p.name != "SHA256SUMS")
    (folder / "SHA256SUMS").write_text("".join(f"{_sha(folder / p)}  {p}\n" for p in files))


@pytest.fixture
def copy22(export22, tmp_path) -> Path:
    out = tmp_path / "copy"
    shutil.copytree(export22.folder, out)
    return out


def _refused(folder, match: str):
    from acopfbench.core.errors import DatasetError
    from acopfbench.data.imported import read_exported
    with pytest.raises(DatasetError) as err:
        read_exported(folder)
    msg = str(err.value)
    assert "\n" not in msg and re.search(match, msg), msg
    return msg


def _check_labels(folder: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-I", str(folder / "check_labels.py"), *args], cwd=folder,
                          capture_output=True, text=True, timeout=120)


# ------------------------------------------------------------------------------------------------
# 1. the export deletes nothing it did not write
# ------------------------------------------------------------------------------------------------

def test_a_folder_with_its_own_sha256sums_is_no_export_and_is_kept(export22, tmp_path):
    from acopfbench.core.errors import ConfigError
    from acopfbench.data.export import export_dataset
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep me")
    (mine / "SHA256SUMS").write_text(f"{hashlib.sha256(b'keep me').hexdigest()}  notes.txt\n")
    with pytest.raises(ConfigError, match=r"not part of an earlier export \(SHA256SUMS, notes.txt\): they would be "
                                          r"lost; choose a new or empty folder or move them"):
        export_dataset(export22.ds, export22.net, mine, software=EXPORT22_SOFTWARE)
    assert sorted(p.name for p in mine.iterdir()) == ["SHA256SUMS", "notes.txt"]
    assert (mine / "notes.txt").read_text() == "keep me"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".mine")]  # no temporary folder left


def test_a_reexport_over_an_export_with_an_added_or_edited_file_refuses_and_keeps_it(export22, copy22):
    from acopfbench.core.errors import ConfigError
    from acopfbench.data.export import export_dataset
    before = {p: _sha(copy22 / p) for p in ("SHA256SUMS", "README.md", TRAIN["solutions"])}
    (copy22 / "analysis.ipynb").write_text("{}")
    with pytest.raises(ConfigError, match=r"\(analysis.ipynb\): they would be lost"):
        export_dataset(export22.ds, export22.net, copy22, software=EXPORT22_SOFTWARE)
    assert (copy22 / "analysis.ipynb").read_text() == "{}"
    assert {p: _sha(copy22 / p) for p in before} == before
    (copy22 / "analysis.ipynb").unlink()
    with (copy22 / "README.md").open("a") as f:
        f.write("my notes\n")
    with pytest.raises(ConfigError, match=r"README.md \(changed since the export\)"):
        export_dataset(export22.ds, export22.net, copy22, software=EXPORT22_SOFTWARE)
    assert (copy22 / "README.md").read_text().endswith("my notes\n")


def test_a_refusal_names_a_few_files_then_a_count_and_an_empty_folder_is_used(export22, tmp_path):
    from acopfbench.core.errors import ConfigError
    from acopfbench.data.export import export_dataset
    full = tmp_path / "full"
    full.mkdir()
    for k in range(5):
        (full / f"f{k}.txt").write_text(str(k))
    with pytest.raises(ConfigError, match=r"\(f0.txt, f1.txt, f2.txt, and 2 more\)"):
        export_dataset(export22.ds, export22.net, full, software=EXPORT22_SOFTWARE)
    assert len(list(full.iterdir())) == 5
    (tmp_path / "empty").mkdir()
    info = export_dataset(export22.ds, export22.net, tmp_path / "empty", software=EXPORT22_SOFTWARE)
    assert (tmp_path / "empty" / "SHA256SUMS").is_file() and info["files"]


def test_an_export_path_under_a_file_or_unwritable_is_one_config_error(export22, tmp_path, monkeypatch):
    """Under a file: refused before anything is built.  A folder the process may not write (the
    tests run as root, who may write anywhere: the refusal of the move into place stands for it):
    one ConfigError, no temporary folder left."""
    from acopfbench.core.errors import ConfigError
    from acopfbench.data import export
    (tmp_path / "afile").write_text("x")
    with pytest.raises(ConfigError, match=r"afile is a file, not a folder"):
        export.export_dataset(export22.ds, export22.net, tmp_path / "afile" / "sub")

    def denied(tmp, out, earlier):
        raise PermissionError(13, "Permission denied", str(out))
    monkeypatch.setattr(export, "_replace_dir", denied)
    with pytest.raises(ConfigError) as err:
        export.export_dataset(export22.ds, export22.net, tmp_path / "out", software=EXPORT22_SOFTWARE)
    out = tmp_path / "out"
    assert str(err.value) == f"export.dir={out}: cannot write the export (Permission denied at {out})"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]


# ------------------------------------------------------------------------------------------------
# 2. the digest to pin, and the pin
# ------------------------------------------------------------------------------------------------

def test_the_export_returns_the_digest_of_sha256sums_and_a_pin_that_differs_is_refused(export22, copy22):
    from acopfbench.data.imported import read_exported
    digest = export22.info["sha256sums_sha256"]
    assert digest == _sha(export22.folder / "SHA256SUMS")
    read_exported(copy22, sha256=digest)  # the right pin: read
    other = "0" * 64
    msg = _refused_pin(copy22, other)
    assert f"SHA256SUMS: SHA-256 {digest} differs from data.source_sha256={other}" in msg


def _refused_pin(folder, pin):
    from acopfbench.core.errors import DatasetError
    from acopfbench.data.imported import read_exported
    with pytest.raises(DatasetError) as err:
        read_exported(folder, sha256=pin)
    return str(err.value)


# ------------------------------------------------------------------------------------------------
# 3. the records held together, the layout as recorded, nothing read before the checksums
# ------------------------------------------------------------------------------------------------

def test_a_forged_pd_with_sha256sums_recomputed_is_refused_by_the_other_records(copy22):
    set_cell(copy22 / TRAIN["samples"], "pd", 0, lambda v: [x * 1.5 for x in v])
    reseal(copy22)
    _refused(copy22, rf"{TRAIN['samples']}: SHA-256 differs between dataset.json \(data_files\) and SHA256SUMS")
    p = _check_labels(copy22)
    assert p.returncode == 1 and "Traceback" not in p.stderr
    assert f"{TRAIN['samples']}: SHA-256 differs between croissant.json and SHA256SUMS" in p.stderr


def test_a_missing_parquet_file_behind_a_recomputed_sha256sums_is_refused(copy22):
    (copy22 / "samples" / "test-00000-of-00001.parquet").unlink()
    reseal(copy22)
    _refused(copy22, r"samples/test-00000-of-00001.parquet: recorded in dataset.json \(data_files\) but not listed")
    p = _check_labels(copy22)
    assert p.returncode == 1 and "Traceback" not in p.stderr, p.stderr
    assert "samples/test-00000-of-00001.parquet: recorded in dataset.json (files_per_split) but absent" in p.stderr


def test_check_labels_without_sha256sums_gives_one_line(copy22):
    (copy22 / "SHA256SUMS").unlink()
    p = _check_labels(copy22)
    assert p.returncode == 1
    assert p.stderr.splitlines() == ["check_labels: copy: no SHA256SUMS (or not a plain file), so the files cannot "
                                     "be verified"], p.stderr


def test_check_labels_checks_a_pinned_digest(export22, capsys):
    from acopfbench.data import check_labels
    assert check_labels.main([str(export22.folder), "--sha256", export22.info["sha256sums_sha256"]]) == 0
    assert capsys.readouterr().out.startswith("ok: samples 60")
    assert check_labels.main([str(export22.folder), "--sha256", "f" * 64]) == 1
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and f"differs from the pinned {'f' * 64}" in err[0], err


@pytest.mark.parametrize("where", ["/etc/hostname", "../outside.m", "link"])
def test_a_network_file_outside_the_folder_is_refused_before_it_is_opened(copy22, monkeypatch, where):
    """dataset.json's network file an absolute path, a path up and out, or a symbolic link out of the
    folder (every record resealed): refused by the checksums' pass, the network reader never called,
    nothing of the outside file in the message."""
    import acopfbench.grid.network as network
    outside = copy22.parent / "outside.m"
    outside.write_text("SECRET-FIRST-LINE\n")
    info = json.loads((copy22 / "dataset.json").read_text())
    if where == "link":
        (copy22 / "case22loop.m").unlink()
        (copy22 / "case22loop.m").symlink_to(outside)
    else:
        info["network"]["file"] = where
    (copy22 / "dataset.json").write_text(json.dumps(info, indent=1, sort_keys=True))
    reseal(copy22, records=True)
    opened = []
    monkeypatch.setattr(network, "read_network", lambda path: opened.append(path))
    msg = _refused(copy22, "not a path inside the folder" if where != "link" else "symbolic link that leads out")
    assert not opened and "SECRET" not in msg


# ------------------------------------------------------------------------------------------------
# 4. a consistent forgery (every record rewritten) refused by the evidence of the rows
# ------------------------------------------------------------------------------------------------

def test_a_consistently_forged_pd_is_not_the_samplers_load(copy22):
    sample = pq.read_table(copy22 / TRAIN["samples"]).column("sample")[0].as_py()
    set_cell(copy22 / TRAIN["samples"], "pd", 0, lambda v: [x * 1.5 for x in v])
    reseal(copy22, records=True)
    assert _check_labels(copy22).returncode == 0  # the rows' semantics alone cannot tell
    _refused(copy22, rf"{TRAIN['samples']} row 0 \(sample {sample}\): pd is not the load the dataset's sampler draws")


def test_a_consistently_moved_vm_of_a_global_label_is_refused(copy22):
    tab = pq.read_table(copy22 / TRAIN["solutions"])
    row = tab.column("label").to_pylist().index("global")
    nb = len(tab.column("vm")[row].as_py())
    set_cell(copy22 / TRAIN["solutions"], "vm", row, lambda v: [v[0] + 0.01, *v[1:]])
    reseal(copy22, records=True)
    _refused(copy22, rf"row {row} \(sample \d+, branch \d\): the global label's vm is not the one its state x holds")
    set_cell(copy22 / TRAIN["solutions"], "x", row, lambda v: [*v[:nb], v[nb] + 0.01, *v[nb + 1:]])  # x too
    reseal(copy22, records=True)
    _refused(copy22, rf"row {row} .*: the global label is not a solution of the ACOPF at its sample's load")


def test_a_lowered_global_objective_is_refused(copy22):
    """1 $/h off a global label: with SHA256SUMS recomputed the records refuse it; with every record
    rewritten the label checks (f_global); with f_global and the local labels' ratios lowered too,
    the cost of its pg."""
    path = copy22 / TRAIN["solutions"]
    sol = pd.read_parquet(path)
    row = int((sol.label == "global").to_numpy().nonzero()[0][0])
    sample = int(sol["sample"][row])
    set_cell(path, "objective", row, lambda v: v - 1.0)
    reseal(copy22)
    _refused(copy22, rf"{TRAIN['solutions']}: SHA-256 differs between dataset.json")
    reseal(copy22, records=True)
    _refused(copy22, rf"{TRAIN['samples']} row \d+ \(sample {sample}\): f_global .* differs from its global row")
    smp = pd.read_parquet(copy22 / TRAIN["samples"])
    i = int((smp["sample"] == sample).to_numpy().nonzero()[0][0])
    for c in ("f_global", "lower_bound"):
        set_cell(copy22 / TRAIN["samples"], c, i, lambda v: v - 1.0)
    fg = sol.objective[row] - 1.0
    for j in ((sol["sample"] == sample) & (sol.label == "local")).to_numpy().nonzero()[0]:
        set_cell(path, "suboptimality_at_least", int(j), lambda v, o=sol.objective[j]: (o - fg) / o)
    reseal(copy22, records=True)
    assert _check_labels(copy22).returncode == 0
    _refused(copy22, rf"row {row} \(sample {sample}, branch 0\): the global label's objective .* is not the cost of "
                     rf"its pg")


# ------------------------------------------------------------------------------------------------
# 5-6. data.source: the folder's network and settings, or a refusal
# ------------------------------------------------------------------------------------------------

def _compose(overrides: list[str]):
    from hydra import compose, initialize_config_dir

    from acopfbench.app.schema import register
    register()
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        return compose("config", overrides=overrides)


@pytest.mark.parametrize("extra, message", [
    (["case=39"], r"^case=39: the exported folder .* holds network case22loop \(its modifications applied\), not "
                  r"case39; with data.source the network is the folder's: drop case= or set case=case22loop$"),
    (["modify=[{vm: [0.9, 1.1]}]"], r"^modify=\[\{'vm': \[0.9, 1.1\]\}\]: .* holds network case22loop .*drop modify=$"),
    (["data.n_samples=200"], r"^data.n_samples=200: the exported folder .* was built with data.n_samples=60; .*"
                             r"drop data.n_samples=$"),
    (["data.sampler.variation=0.05"], r"^data.sampler=.*0.05.*: .* was built with data.sampler=.*0.01"),
    (["data/sampler=glocal"], r"^data.sampler=.*glocal.*: .* was built with data.sampler=.*uniform_per_bus"),
    (["data.seed=3"], r"^data.seed=3: .* was built with data.seed=0"),
    (["data.discovery.n_box=5"], r"^data.discovery.\*: .* was built with other discovery settings"),
])
def test_a_setting_that_disagrees_with_the_folder_is_refused(export22, extra, message):
    from acopfbench.app.main import _adopt_source
    from acopfbench.core.errors import ConfigError
    overrides = [f"data.source={export22.folder}", *extra]
    cfg = _compose(overrides)
    with pytest.raises(ConfigError, match=message):
        _adopt_source(cfg, overrides)


def test_the_run_records_the_folders_network_and_settings(export22):
    """Without ``case=`` the run's case, name, tag and params are the folder's; ``case=22`` (the same
    network) is kept as given; a pin without a folder and a folder that is a file are refused."""
    from acopfbench.app.main import _adopt_source
    from acopfbench.bench.run_data import run_network
    from acopfbench.bench.tracked_job import run_name
    from acopfbench.core.errors import ConfigError
    from acopfbench.tracking.provenance import standard_tags
    from acopfbench.tracking.tracker import flatten
    overrides = [f"data.source={export22.folder}", "data.shard_size=60", "method=flat"]
    cfg = _compose(overrides)
    with read_write(cfg):
        cfg.case = "118"  # what an experiment's config could set: not the command line's, so replaced
    _adopt_source(cfg, overrides)
    params = flatten(OmegaConf.to_container(cfg, resolve=True))
    assert (params["case"], params["data.n_samples"], params["data.sampler.variation"]) == ("case22loop", 60, 0.01)
    assert run_name(cfg) == "case22loop-flat-lf0.00-s0" and standard_tags(cfg)["case"] == "case22loop"
    assert run_network(cfg).fingerprint() == export22.net.fingerprint()
    given = [*overrides, "case=22"]
    cfg = _compose(given)
    _adopt_source(cfg, given)
    assert cfg.case == "22" and cfg.data.n_samples == 60
    with pytest.raises(ConfigError, match=r"^data.source_sha256=.*: pins an exported folder's SHA256SUMS; give the "
                                          r"folder too"):
        _adopt_source(_compose(["data.source_sha256=" + "a" * 64]), ["data.source_sha256"])
    bad = [f"data.source={export22.folder / 'dataset.json'}"]
    with pytest.raises(ConfigError, match=r"dataset.json: not a folder; give the folder acopfbench-export wrote"):
        _adopt_source(_compose(bad), bad)


@pytest.mark.slow
def test_the_commands_exit_2_with_one_line(export22, tmp_path):
    """``acopfbench case=39 data.source=<22-bus export>``, ``data.source=<a file>``, and
    ``acopfbench-export`` into a folder that is no export: exit 2, one line each, nothing removed."""
    runs = {
        "case": ("acopfbench", "case=39", f"data.source={export22.folder}", "tracking=none"),
        "file": ("acopfbench", f"data.source={export22.folder / 'dataset.json'}", "tracking=none"),
        "pin": ("acopfbench", f"data.source={export22.folder}", "data.source_sha256=" + "0" * 64, "tracking=none"),
    }
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep")
    runs["export"] = ("acopfbench.export", "case=22", "data.n_samples=60", "data.shard_size=60",
                      f"data.cache_dir={export22.cache}", f"export.dir={mine}")
    for name, (module, *args) in runs.items():
        p = run_cli(module, *args, f"hydra.run.dir={tmp_path}/{name}", cwd=tmp_path)
        lines = [ln for ln in p.stderr.splitlines() if not ln.startswith("[")]
        assert p.returncode == 2 and len(lines) == 1 and "error:" in lines[0], (name, p.stderr[-2000:])
    assert (mine / "notes.txt").read_text() == "keep"
