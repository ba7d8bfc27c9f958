"""Network modifications as configuration (acopfbench.grid.modify): each kind applied, bad ones
refused naming the key, the cache key and the name changed by a modification."""

from __future__ import annotations

import numpy as np
import pytest

from acopfbench.core.errors import ConfigError
from acopfbench.data.spec import DatasetSpec
from acopfbench.grid.cases import load_case
from acopfbench.grid.modify import apply_modifications, normalise


@pytest.fixture(scope="module")
def net22():
    return load_case("22")


@pytest.fixture(scope="module")
def net39():
    return load_case("39")  # quadratic costs (case22loop's are linear already)


def test_no_modification_is_the_network_itself(net22):
    assert apply_modifications(net22, None) is net22
    assert apply_modifications(net22, []) is net22


def test_each_kind_changes_what_it_names(net22):
    m = apply_modifications(net22, [{"vm": [0.9, 1.1]}, {"load": 0.9}, {"qmin": -3, "gens": [1]},
                                    {"rate": 2}, {"linear_cost": True}])
    assert np.all(m.vmin == 0.9) and np.all(m.vmax == 1.1)
    assert np.allclose(m.pd, 0.9 * net22.pd) and np.allclose(m.qd, 0.9 * net22.qd)
    assert m.qmin[0] == pytest.approx(-3 / net22.base_mva) and np.array_equal(m.qmin[1:], net22.qmin[1:])
    assert np.allclose(m.rate_a[np.isfinite(net22.rate_a)], 2 * net22.rate_a[np.isfinite(net22.rate_a)])
    assert np.all(m.cost[:, 2:] == 0) and np.array_equal(m.cost[:, :2], net22.cost[:, :2])
    assert net22.vmin[0] != 0.9 or net22.vmax[0] != 1.1  # the original is untouched
    assert m.modified_from == "case22loop" and m.name.startswith("case22loop+vm0.9_1.1")
    assert len(m.modifications) == 5


def test_selectors_restrict_to_elements(net22):
    b = int(net22.bus_ids[3])
    m = apply_modifications(net22, [{"load_p": 2, "buses": [b]}])
    assert m.pd[3] == pytest.approx(2 * net22.pd[3])
    assert np.array_equal(np.delete(m.pd, 3), np.delete(net22.pd, 3)) and np.array_equal(m.qd, net22.qd)
    m = apply_modifications(net22, [{"drop_line_limits": True}])
    assert not np.any(np.isfinite(m.rate_a))


@pytest.mark.parametrize("mods, message", [
    ([{"vmm": 1}], r"modify\[0\]\.vmm: unknown modification \(did you mean vm\?\)"),
    ([{"load": -1}], r"modify\[0\]\.load=-1: expected a scale factor >= 0"),
    ([{"vm": [1.1, 0.9]}], r"modify\[0\]\.vm=\[1\.1, 0\.9\]: leaves vmin above vmax"),
    ([{"vm": 0.9}], r"modify\[0\]\.vm=0\.9: expected a pair"),
    ([{"qmin": 30000, "gens": [1]}], r"modify\[0\]\.qmin=30000: leaves Qmin above Qmax"),
    ([{"load": 1.0, "buses": [9999]}], r"modify\[0\]\.buses=\[9999\]: bus 9999 is not in case22loop"),
    ([{"rate": 2, "gens": [1]}], r"modify\[0\]\.gens: this modification acts on branch entries"),
    ([{"gens": [1]}], r"names elements but no change"),
    ([{"linear_cost": "yes"}], r"modify\[0\]\.linear_cost='yes': expected true"),
    ("[{vm: [0.9", r"not a YAML/JSON list"),
    ([{"rate": 0}], r"modify\[0\]\.rate=0: expected a scale factor > 0 .*drop_line_limits: true"),
    ([{"load": "abc"}], r"modify\[0\]\.load='abc': expected a scale factor >= 0"),
    ("load", r"modify='load': expected a list of modifications"),
    ("3", r"modify='3': expected a list of modifications"),
])
def test_bad_modifications_name_the_key(net22, mods, message):
    with pytest.raises(ConfigError, match=message):
        apply_modifications(net22, mods)


def test_text_form_equals_the_list_form(net22):
    assert normalise("[{vm: [0.9, 1.1]}]") == normalise([{"vm": [0.9, 1.1]}]) == [{"vm": [0.9, 1.1]}]


def test_text_reads_exponent_numbers_as_numbers():
    """YAML 1.1 reads ``1e-3`` as text; --modify reads it as the number a run's override gives."""
    assert normalise("[{load: 1e-3}, {rate: 2E1}, {vm_scale: [.9, 1.]}]") == [
        {"load": 0.001}, {"rate": 20.0}, {"vm_scale": [0.9, 1.0]}]
    assert normalise("[{load: abc}]") == [{"load": "abc"}]  # text stays text (refused when applied)


def test_rate_scale_never_makes_a_limit_unlimited(net22):
    """A scaled RATE_A of 0 would read as MATPOWER's 'unlimited': the limits that exist stay
    finite and > 0, in the network and in the tables written from it."""
    m = apply_modifications(net22, [{"rate": 1e-6}])
    lim = np.isfinite(net22.rate_a)
    assert lim.any() and np.array_equal(np.isfinite(m.rate_a), lim) and np.all(m.rate_a[lim] > 0)
    from acopfbench.grid import matpower as mp
    rows = net22.branch_rows[lim]
    assert np.all(m.case.tables["branch"][rows, mp.RATE_A] > 0)


def test_unknown_elements_are_listed_in_a_bounded_line(net22):
    with pytest.raises(ConfigError) as exc:
        apply_modifications(net22, [{"load": 1.0, "buses": list(range(1000, 21000))}])
    msg = str(exc.value)
    assert len(msg) < 300 and "(19992 more)" in msg and "20000 of the 20000 given are not" in msg


def test_modifications_change_the_cache_key_and_enter_the_content(net22):
    plain, a, b = (DatasetSpec(n) for n in (net22, apply_modifications(net22, [{"load": 0.95}]),
                                             apply_modifications(net22, [{"load": 0.9}])))
    assert len({plain.key(), a.key(), b.key()}) == 3
    assert "modifications" not in plain.content()  # an unmodified network's key is what it was
    assert a.content()["modifications"] == [{"load": 0.95}]


def test_the_parsed_case_carries_the_modifications(net22, tmp_path):
    """A network file written from the modified network's case reads back as the modified network."""
    from acopfbench.grid.matpower import write_case
    from acopfbench.grid.network import read_network
    m = apply_modifications(net22, [{"vm": [0.9, 1.1]}, {"load": 0.9}, {"qmin": -3, "gens": [1]}, {"rate": 2},
                                    {"linear_cost": True}])
    write_case(m.case, tmp_path / "m.m", "modified")
    back = read_network(tmp_path / "m.m")
    assert back.fingerprint() == m.fingerprint()  # the file is the network solved, bit for bit
    from acopfbench.grid import matpower as mp
    assert net22.case.tables["bus"][0, mp.VMAX] != 1.1 or net22.case.tables["bus"][0, mp.VMIN] != 0.9  # original intact
    assert any("acopfbench modify" in s for s in m.case.modifications)


#: One example of each kind of modification (a new kind in KINDS adds its line here).
EXAMPLES = {"load": 0.9, "load_p": 1.1, "load_q": 0.5, "vm": [0.9, 1.1], "vmin": 0.92, "vmax": 1.08,
            "vm_scale": [0.98, 1.02], "qmin": -3, "qmax": 300, "pg_scale": 1.5, "qg_scale": 0.8, "rate": 2,
            "drop_line_limits": True, "linear_cost": True}


def test_every_kind_has_an_example():
    from acopfbench.grid.modify import KINDS
    assert list(EXAMPLES) == list(KINDS)


@pytest.mark.parametrize("kind", list(EXAMPLES))
def test_each_kind_is_a_change_of_the_tables(net39, kind, tmp_path):
    """Each kind changes the MATPOWER tables only, the network is the one they give (a file written
    from them reads back bit for bit), and the original (network and tables) is untouched."""
    from acopfbench.grid.matpower import write_case
    from acopfbench.grid.network import from_case, read_network
    before = net39.fingerprint(), {k: v.copy() for k, v in net39.case.tables.items()}
    m = apply_modifications(net39, [{kind: EXAMPLES[kind]}])
    assert m.fingerprint() != net39.fingerprint() and m.modifications == [{kind: EXAMPLES[kind]}]
    assert from_case(m.case).fingerprint() == m.fingerprint()
    write_case(m.case, tmp_path / "m.m", "modified")
    assert read_network(tmp_path / "m.m").fingerprint() == m.fingerprint()
    assert net39.fingerprint() == before[0]
    assert all(np.array_equal(net39.case.tables[k], v) for k, v in before[1].items())


# ------------------------------------------------------------------------------------------------
# through the commands
# ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["acopfbench-solve", "acopfbench-discover"])
def test_rate_zero_exits_2(tmp_path, name):
    from tests.test_entry_points import one_line, script
    one_line(script(name, "22", "--modify", "[{rate: 0}]", cwd=tmp_path), "modify[0].rate=0: expected a scale factor > 0")


@pytest.mark.parametrize("name, args", [
    ("acopfbench-solve", ["22", "--modify", "[{vm: 0.9}]"]),
    ("acopfbench-discover", ["22", "--modify", "[{vm: 0.9}]"]),
    pytest.param("acopfbench", ["method=flat", "case=22", "modify=[{vm: 0.9}]", "tracking.enabled=false"],
                 marks=pytest.mark.slow),  # a run refused inside (6 s): in make test-slow
])
def test_a_bad_modification_exits_2_with_one_line(tmp_path, name, args):
    from tests.test_entry_points import one_line, script
    extra = [f"hydra.run.dir={tmp_path / 'run'}", f"data.cache_dir={tmp_path / 'datasets'}"] if name == "acopfbench" else []
    p = script(name, *args, *extra, cwd=tmp_path)
    one_line(p, "modify[0].vm=0.9: expected a pair")
    assert not (tmp_path / "datasets").exists()  # nothing built


@pytest.mark.slow  # discovery through the command (about 5 s): in make test-slow, so that make test stays under 3 min
def test_wb5_with_wider_voltage_bounds_has_three_optima(tmp_path):
    """WB5 with every bus's voltage bounds widened to [0.9, 1.1] (a modification, no edited file):
    discovery finds three optima, the worst 117.32 % above the global (the archive's count and spread
    for the network it describes: KNOWN_OPTIMA.md's WB5mod row, 3 optima, 117.32 %)."""
    import json

    from tests.conftest import shared_case
    from tests.test_entry_points import script
    wb5 = shared_case("bukhsh/WB5.m")
    p = script("acopfbench-discover", str(wb5), "--modify", "[{vm: [0.9, 1.1]}]", "--json", cwd=tmp_path)
    assert p.returncode == 0, p.stderr[-3000:]
    out = json.loads(p.stdout)
    objs = sorted(o["objective"] for o in out["optima"])
    assert len(objs) == 3, objs
    assert round(100 * (objs[-1] / objs[0] - 1), 2) == 117.32


@pytest.mark.slow  # two runs, each labelling its own small dataset (about 30 s)
def test_runs_with_different_modifications_get_their_own_datasets_and_params(tmp_path_factory, tmp_path):
    from mlflow.tracking import MlflowClient

    from tests.conftest import mlflow_store
    from tests.test_entry_points import script
    uri = mlflow_store(tmp_path_factory, tmp_path / "mlflow.db")
    cache = tmp_path / "datasets"
    for i, mods in enumerate(("[{load: 0.95}]", "[{load: 0.9}]")):
        p = script("acopfbench", "method=flat", "case=22", f"modify={mods}", "data.n_samples=20",
                   "data.certificate=false", f"data.cache_dir={cache}", f"tracking.uri={uri}",
                   f"hydra.run.dir={tmp_path / f'run{i}'}", cwd=tmp_path)
        assert p.returncode == 0, p.stderr[-3000:]
    folders = sorted(d.name for d in cache.iterdir() if d.is_dir() and d.name.startswith("case22loop"))
    assert len(folders) == 2, folders  # two cache keys
    client = MlflowClient(tracking_uri=uri)
    exp = client.get_experiment_by_name("acopfbench")
    runs = client.search_runs([exp.experiment_id])
    assert {r.data.params["modify"] for r in runs} == {'[{"load": 0.9}]', '[{"load": 0.95}]'}
    names = {r.info.run_name for r in runs}
    assert len(names) == 2 and all(n.startswith("22+") and n.endswith("-flat-lf0.00-s0") for n in names), names
