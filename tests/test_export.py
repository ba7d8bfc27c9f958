"""The exported dataset folder (acopfbench/data/export.py and its parts): the command, checksums
and determinism, no machine path, the schema held by the Parquet files, the card and its
``dataset_info.features`` together, splits equal to training_set's, the card's pandas recipe,
check_labels.py on a good and an edited copy, the network file, and the import back."""

from __future__ import annotations

import hashlib
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import yaml

from tests.conftest import EXPORT22_OVERRIDES, EXPORT22_SOFTWARE, REPO
from tests.test_solve import run_cli


def _files(folder):
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file())


def _front_matter(folder) -> dict:
    text = (folder / "README.md").read_text()
    assert text.startswith("---\n")
    return yaml.safe_load(text.split("---\n", 2)[1])


def test_command_exports_a_checked_folder_without_machine_paths(export22, tmp_path):
    """``python -m acopfbench.export`` (the acopfbench-export entry) on the session's cache: exit 0,
    the same dataset key, ``sha256sum -c SHA256SUMS`` passes and lists every file but itself, and no
    path of this machine (the cache, the output, the checkout) appears in any file."""
    out = tmp_path / "exported"
    p = run_cli("acopfbench.export", *EXPORT22_OVERRIDES, f"data.cache_dir={export22.cache}", f"export.dir={out}",
                f"hydra.run.dir={tmp_path}/run", cwd=tmp_path)
    assert p.returncode == 0, p.stderr[-2000:]
    assert f'"key": "{export22.ds.meta["key"]}"' in p.stdout
    assert f'"sha256sums_sha256": "{hashlib.sha256((out / "SHA256SUMS").read_bytes()).hexdigest()}"' in p.stdout
    listed = [ln.split("  ", 1)[1] for ln in (out / "SHA256SUMS").read_text().splitlines()]
    assert listed == [f for f in _files(out) if f != "SHA256SUMS"]
    if shutil.which("sha256sum"):
        check = subprocess.run(["sha256sum", "-c", "SHA256SUMS"], cwd=out, capture_output=True, text=True)
        assert check.returncode == 0 and check.stdout.count(": OK") == len(listed), check.stdout
    roots = {str(tmp_path), str(export22.cache), str(export22.folder.parent), sys.prefix, str(Path.home()),
             str(REPO.parent)}
    for f in _files(out):
        data = (out / f).read_bytes()
        assert not [r for r in roots if r.encode() in data], f


@pytest.mark.slow  # 3 s, a subprocess: in make test-slow (make test under 3 minutes on a 2.0 GHz machine)
def test_the_command_without_a_folder_exits_2_with_one_line(tmp_path):
    p = run_cli("acopfbench.export", "case=22", f"hydra.run.dir={tmp_path}/run", f"data.cache_dir={tmp_path}/c",
                cwd=tmp_path)
    assert p.returncode == 2 and p.stderr.splitlines() == ["error: export.dir is not set: give the folder to write, "
                                                           "e.g. export.dir=exports/case22"], p.stderr
    assert not (tmp_path / "c").exists()


def test_an_unknown_licence_is_refused():
    from acopfbench.core.errors import ConfigError
    from acopfbench.data.export import ExportSettings
    with pytest.raises(ConfigError, match="export.license='gpl'"):
        ExportSettings(license="gpl")


def test_a_second_export_of_the_same_cache_is_identical(export22, tmp_path):
    from acopfbench.data.export import ExportSettings, export_dataset
    export_dataset(export22.ds, export22.net, tmp_path / "again", ExportSettings(), EXPORT22_SOFTWARE)
    assert (tmp_path / "again" / "SHA256SUMS").read_bytes() == (export22.folder / "SHA256SUMS").read_bytes()
    export_dataset(export22.ds, export22.net, tmp_path / "again", ExportSettings(), EXPORT22_SOFTWARE)  # replaces it
    assert (tmp_path / "again" / "SHA256SUMS").read_bytes() == (export22.folder / "SHA256SUMS").read_bytes()


def test_an_existing_folder_that_is_no_export_is_refused(export22, tmp_path):
    from acopfbench.core.errors import InputError
    from acopfbench.data.export import export_dataset
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep me")
    with pytest.raises(InputError, match=r"not part of an earlier export \(notes.txt\): they would be lost"):
        export_dataset(export22.ds, export22.net, tmp_path / "mine")
    assert (tmp_path / "mine" / "notes.txt").read_text() == "keep me"


def _card_tables(folder) -> dict[str, dict[str, tuple[str, str, str, str]]]:
    """table -> column -> (type, shape, unit, description) from the card's schema section."""
    text = (folder / "README.md").read_text().split("## Schema", 1)[1].split("\n## ", 1)[0]
    out = {}
    for block in text.split("### `")[1:]:
        name = block.split("`", 1)[0]
        rows = [ln for ln in block.splitlines() if ln.startswith("| `")]
        out[name] = {}
        for ln in rows:
            col, dtype, shape, unit, desc = [c.strip() for c in ln.strip("|").split(" | ")]
            out[name][col.strip("`")] = (dtype, shape, unit, desc)
    return out


def _feature_of(field: pa.Field) -> dict:
    """The ``dataset_info.features`` entry a field of this Arrow type must have (independent of
    the exporter's mapping)."""
    t = field.type
    if pa.types.is_fixed_size_list(t):
        return {"name": field.name, "sequence": str(t.value_type).replace("double", "float64"), "length": t.list_size}
    return {"name": field.name, "dtype": {"double": "float64"}.get(str(t), str(t))}


def test_the_parquet_schema_the_card_and_its_features_agree(export22):
    """Every Parquet field carries the unit and description the card's table gives, every file of a
    table has one schema, and ``dataset_info`` lists exactly those fields (features) and each
    split's row count; the ``configs`` globs cover every Parquet file."""
    folder = export22.folder
    card = _card_tables(folder)
    fm = _front_matter(folder)
    infos = {d["config_name"]: d for d in fm["dataset_info"]}
    configs = {c["config_name"]: c for c in fm["configs"]}
    covered = set()
    for table in ("samples", "solutions", "branches"):
        files = sorted((folder / table).glob("*.parquet"))
        schemas = {pq.read_schema(p).remove_metadata() for p in files}
        assert len(schemas) == 1, table
        schema = pq.read_schema(files[0])
        assert [f.name for f in schema] == list(card[table]), table
        for f in schema:
            meta = {k.decode(): v.decode() for k, v in f.metadata.items()}
            dtype, shape, unit, desc = card[table][f.name]
            assert (meta["unit"], meta["description"]) == (unit, desc), (table, f.name)
            assert (shape == "scalar") == (not pa.types.is_fixed_size_list(f.type)), (table, f.name)
        assert infos[table]["features"] == [_feature_of(f) for f in schema], table
        rows = {s["name"]: s["num_examples"] for s in infos[table]["splits"]}
        on_disk = {}
        for p in files:
            on_disk[p.name.split("-")[0]] = on_disk.get(p.name.split("-")[0], 0) + pq.read_metadata(p).num_rows
        assert rows == on_disk, table
    for config in configs.values():  # the three tables' configs and the graph view's (graph_<type>)
        for df in config["data_files"]:
            covered |= {p.relative_to(folder).as_posix() for p in folder.glob(df["path"])}
    assert covered == {f for f in _files(folder) if f.endswith(".parquet") and pq.read_metadata(folder / f).num_rows}


def test_arrays_have_fixed_length_and_a_missing_state_is_nan_padded():
    from acopfbench.core.errors import DatasetError
    from acopfbench.data.columns import Column
    from acopfbench.data.export_tables import to_arrow
    cols = (Column("x", "float64", "-", "a state", "nx"), Column("split", "string", "-", "split"))
    df = pd.DataFrame({"x": [np.arange(3.0), np.array([np.nan])], "split": ["train", "train"]})
    tab = to_arrow(df, cols, {"nx": 3}, "t", {})
    assert tab.schema.field("x").type == pa.list_(pa.float64(), 3)
    assert np.isnan(tab.column("x").to_pylist()[1]).all()
    with pytest.raises(DatasetError, match="undocumented"):
        to_arrow(df.assign(extra=1), cols, {"nx": 3}, "t", {})
    with pytest.raises(DatasetError, match="row 1 has 2 entries"):
        to_arrow(df.assign(x=[np.arange(3.0), np.arange(2.0)]), cols, {"nx": 3}, "t", {})


def _read(folder, table, splits) -> pd.DataFrame:
    return pd.concat([pd.read_parquet(p) for s in splits for p in sorted((folder / table).glob(f"{s}-*.parquet"))],
                     ignore_index=True)


@pytest.mark.parametrize("local_frac", [0.0, 0.5, 1.0])
def test_the_exported_splits_are_training_sets(export22, local_frac):
    """The test split (its global rows, in file order) is ``training_set(...).test`` row for row;
    train and validation, in draw order, are its training samples in their order."""
    from acopfbench.data.trainset import training_set
    ts = training_set(export22.ds, local_frac, seed=0, test_frac=0.1)
    test = _read(export22.folder, "solutions", ["test"])
    test = test[test.label == "global"].reset_index(drop=True)
    assert test["sample"].tolist() == ts.test["sample"].tolist()
    assert np.allclose(test["objective"], ts.test["objective"], rtol=0, atol=0)
    assert np.array_equal(np.stack(test["vm"]), np.stack(ts.test["vm"]))
    smp = _read(export22.folder, "samples", ["train", "validation"]).sort_values("draw")
    assert smp["sample"].tolist() == ts.train["sample"].tolist()


def test_validation_is_the_rows_the_models_hold_out(export22):
    """validation = the training rows at ``default_rng(seed).permutation(n)[:round(val_frac n)]``,
    the rule :meth:`MLPRegressor.fit` applies (seed 0, val_frac 0.1)."""
    from acopfbench.data.trainset import training_set
    ids = training_set(export22.ds, 0.0, seed=0, test_frac=0.1).train["sample"].to_numpy()
    held = ids[np.random.default_rng(0).permutation(len(ids))[:int(round(0.1 * len(ids)))]]
    val = _read(export22.folder, "samples", ["validation"])
    assert sorted(val["sample"]) == sorted(held) and len(held) == 5


def _recipe(folder) -> str:
    text = (folder / "README.md").read_text().split("## Rebuilding a training set", 1)[1]
    return re.search(r"```python\n(.*?)```", text, re.S).group(1)


def test_the_cards_pandas_recipe_rebuilds_the_training_set(export22):
    from acopfbench.data.trainset import training_set
    code = _recipe(export22.folder).replace('root, local_frac = ".", 0.5', f'root, local_frac = {str(export22.folder)!r}, 0.5')
    ns: dict = {}
    exec(compile(code, "README.md recipe", "exec"), ns)
    got, want = ns["train"].reset_index(drop=True), training_set(export22.ds, 0.5, seed=0, test_frac=0.1).train
    assert len(got) == len(want) and (want.label == "local").sum() == 27
    for c in ("sample", "branch", "label", "label_branch", "status"):
        assert got[c].tolist() == want[c].tolist(), c
    assert np.array_equal(got["objective"].to_numpy(float), want["objective"].to_numpy(float))
    for c in ("vm", "lam_p", "x", "lam_g", "lag_faithful_vm"):
        assert np.array_equal(np.stack(got[c]), np.stack(want[c])), c


def _check(folder) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-I", "check_labels.py"], cwd=folder, capture_output=True, text=True,
                          timeout=120)


def test_check_labels_passes_and_names_an_edited_row(export22, tmp_path):
    """The shipped check exits 0 on the export; on a copy where one local row's objective is set
    below its sample's global it exits 1 and names that file and row."""
    good = _check(export22.folder)
    assert good.returncode == 0 and good.stdout.startswith("ok: samples 60"), good.stderr
    bad = tmp_path / "edited"
    shutil.copytree(export22.folder, bad)
    path = bad / "solutions" / "train-00000-of-00001.parquet"
    tab = pq.read_table(path)
    labels = tab.column("label").to_pylist()
    row = labels.index("local")
    sample = tab.column("sample")[row].as_py()
    f_global = [o for o, s, lab in zip(tab.column("objective").to_pylist(), tab.column("sample").to_pylist(), labels)
                if s == sample and lab == "global"][0]
    obj = tab.column("objective").to_pylist()
    obj[row] = f_global - 1.0
    pq.write_table(tab.set_column(tab.schema.get_field_index("objective"), tab.schema.field("objective"),
                                  pa.array(obj, pa.float64())), path)
    p = _check(bad)
    assert p.returncode == 1
    assert f"solutions/train-00000-of-00001.parquet row {row} (sample {sample}, branch 1): local objective" in p.stderr
    assert "SHA-256 differs" in p.stderr


def test_check_labels_threshold_is_the_packages(export22):
    from acopfbench.core.tolerances import CERTIFIED_GAP
    from acopfbench.data import check_labels
    assert check_labels.CERTIFIED_GAP == CERTIFIED_GAP
    assert f"gap <= {CERTIFIED_GAP:g}" in (export22.folder / "README.md").read_text()


def test_the_network_file_is_the_network_solved(export22):
    from acopfbench.grid.network import read_network
    path = export22.folder / "case22loop.m"
    assert read_network(path).fingerprint() == export22.net.fingerprint() == export22.info["network"]["fingerprint"]
    assert hashlib.sha256(path.read_bytes()).hexdigest() == export22.info["network"]["sha256"]
    assert "Bukhsh" in path.read_text().splitlines()[2]


def test_the_folder_reads_back_as_the_cached_dataset(export22):
    """data.source: the folder gives the cache's samples, solutions, branches and summary, so every
    training set is the same."""
    from acopfbench.data.imported import read_exported
    from acopfbench.data.trainset import training_set
    ds, back = export22.ds, read_exported(export22.folder, variants=("faithful",), net=export22.net)
    assert back.summary() == ds.summary()
    assert back.samples["sample"].tolist() == ds.samples["sample"].tolist()
    assert list(back.solutions.columns) == list(ds.solutions.columns)
    for c in ("objective", "f_global"):
        frame = "samples" if c == "f_global" else "solutions"
        assert np.array_equal(getattr(back, frame)[c].to_numpy(float), getattr(ds, frame)[c].to_numpy(float))
    a, b = training_set(ds, 0.5, seed=3), training_set(back, 0.5, seed=3)
    assert a.train["sample"].tolist() == b.train["sample"].tolist()
    assert np.array_equal(np.stack(a.train["lag_faithful_pg"]), np.stack(b.train["lag_faithful_pg"]))
    assert [br.objective for br in back.branches] == [br.objective for br in ds.branches]


def test_an_altered_folder_or_a_missing_variant_is_refused(export22, tmp_path):
    from acopfbench.core.errors import DatasetError
    from acopfbench.data.imported import read_exported
    with pytest.raises(DatasetError, match="variant"):
        read_exported(export22.folder, variants=("box",))
    bad = tmp_path / "altered"
    shutil.copytree(export22.folder, bad)
    (bad / "samples" / "test-00000-of-00001.parquet").write_bytes(b"not parquet")
    with pytest.raises(DatasetError, match="SHA-256 differs"):
        read_exported(bad)


@pytest.mark.slow
def test_a_run_from_the_folder_reports_the_cache_runs_metrics(export22, tmp_path):
    """``acopfbench method=lagrangian ... data.source=<folder>`` trains and evaluates on the exported
    folder: the same cost ratio, global rate and training set as the same run from the cache."""
    common = ("method=lagrangian", "local_frac=0.5", *EXPORT22_OVERRIDES, "tracking=none", "model.max_epochs=40",
              f"data.cache_dir={export22.cache}")
    runs = {}
    for name, extra in (("cache", ()), ("folder", (f"data.source={export22.folder}",))):
        p = run_cli("acopfbench", *common, *extra, f"hydra.run.dir={tmp_path}/{name}", cwd=tmp_path)
        assert p.returncode == 0, p.stderr[-2000:]
        runs[name] = __import__("json").loads((tmp_path / name / "metrics.json").read_text())
    for k in ("cost_ratio_mean", "cost_ratio_max", "global_rate", "n_train", "n_local_train", "dataset_samples"):
        assert runs["folder"][k] == runs["cache"][k], k
    a, b = (pd.read_parquet(tmp_path / n / "instances.parquet") for n in ("cache", "folder"))
    assert a["sample"].tolist() == b["sample"].tolist()
    assert np.array_equal(a["objective"].to_numpy(float), b["objective"].to_numpy(float))


def test_samples_without_a_global_label_get_their_own_split(export22, tmp_path):
    """Samples whose nominal global branch failed are kept, in ``no_global`` (samples and their
    solves), and the other splits are still training_set's."""
    import copy

    from acopfbench.data.export import export_dataset
    from acopfbench.data.trainset import training_set
    ds = copy.copy(export22.ds)
    lost = [3, 17, 42]
    ds.samples = export22.ds.samples.copy()
    ds.solutions = export22.ds.solutions.copy()
    s, o = ds.samples["sample"].isin(lost), ds.solutions["sample"].isin(lost)
    ds.samples.loc[s, ["global_branch", "f_global", "gap", "certified", "n_ok"]] = [-1, np.nan, np.nan, False, 1]
    ds.solutions.loc[o & (ds.solutions.branch == 0), ["status", "success"]] = ["failed", False]
    ds.solutions.loc[o, ["label", "suboptimality_at_least"]] = ["none", np.nan]
    out = tmp_path / "with-no-global"
    info = export_dataset(ds, export22.net, out, software=EXPORT22_SOFTWARE)
    assert info["counts"]["samples"]["no_global"] == 3 and info["counts"]["solutions"]["no_global"] == 6
    assert sorted(_read(out, "samples", ["no_global"])["sample"]) == lost
    assert sum(info["counts"]["samples"][k] for k in ("train", "validation", "test", "no_global")) == 60
    ts = training_set(ds, 0.5, seed=0, test_frac=0.1)
    test = _read(out, "solutions", ["test"]).query("label == 'global'")
    assert test["sample"].tolist() == ts.test["sample"].tolist()
    assert _check(out).returncode == 0, _check(out).stderr
    assert {"split": "no_global", "path": "solutions/no_global-*.parquet"} in \
        {c["config_name"]: c for c in _front_matter(out)["configs"]}["solutions"]["data_files"]
