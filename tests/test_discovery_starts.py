"""The discovery's escalation (acopfbench.discovery.strategies, acopfbench.discovery.runner): the rule that
starts it, every strategy's record, the polish on the unmodified ACOPF, the per-start cache and
its resumption, parallel runs equal to serial ones, and failures recorded with their status."""

from __future__ import annotations

import functools
import os
from pathlib import Path

import numpy as np
import pytest

from acopfbench.discovery import strategies as discovery_starts
from acopfbench.opf.acopf import ACOPF
from acopfbench.grid.cases import load_case
from acopfbench.discovery.search import discover
from acopfbench.discovery.settings import DiscoverySettings
from acopfbench.discovery.runner import run_tasks
from acopfbench.discovery.strategies import STRATEGIES, Task, run_task
from acopfbench.app.discover import ESCALATE_BELOW
from acopfbench.core.errors import CacheIntegrityError, ConfigError
from acopfbench.opf.nlp import IPOPT_SUCCESS_STATUSES
from acopfbench.core.tolerances import FEASIBILITY_TOL

BUKHSH = Path(os.environ.get("ACOPFBENCH_CASES", Path(__file__).resolve().parents[2] / "shared" / "cases")) / "bukhsh"
needs_bukhsh = pytest.mark.skipif(not (BUKHSH / "case9mod.m").is_file(), reason="Bukhsh archive not present")

#: A small escalating search (base of 21 starts, small rounds): seconds on case9mod.
SMALL = dict(n_gaussian=10, n_uniform=10, windings=(), n_box=4, n_objective=4, n_perturb=1, n_limits=2, n_exclude=2,
             max_rounds=2, escalate_below=0.8)
#: case9mod's optima as the file states them ($/h; 3087.84 is MATPOWER MIPS's, reference_solutions/)
CASE9MOD = (3087.8422, 3398.0334, 4246.4851)


@functools.lru_cache(maxsize=None)
def _net(path):
    return load_case(str(path))


def test_settings_dict_holds_every_setting_and_validates():
    d = DiscoverySettings().as_dict()
    assert d == {"seed": 0, "n_gaussian": 20, "n_uniform": 20, "windings": [1], "n_pairs": 0, "escalate_below": 0.8,
                 "max_rounds": 3, "n_box": 20, "n_objective": 20, "n_perturb": 3, "n_limits": 6, "n_exclude": 12,
                 "n_walk": 120}
    assert DiscoverySettings.from_dict(d) == DiscoverySettings()
    assert DiscoverySettings(n_box=5).as_dict()["n_box"] == 5
    assert DiscoverySettings.from_dict({"max_rounds": 1}).max_rounds == 1
    with pytest.raises(ConfigError, match=r"data\.discovery\.n_box=-1: expected a number >= 0"):
        DiscoverySettings.from_dict({"n_box": -1})


@pytest.mark.slow  # 3-7 s: make test-slow, so that make test stays under 3 min
def test_22_does_not_escalate():
    res = discover(load_case("22"), n_jobs=1)
    assert res.rounds == 0 and set(res.strategies) == {"flat", "gaussian", "uniform", "winding"}


@pytest.mark.slow  # a test of about 5 s: in make test-slow, so that make test stays under 3 min
@needs_bukhsh
def test_case9mod_escalates_and_every_optimum_is_a_kkt_point_of_the_original():
    net = _net(BUKHSH / "case9mod.m")
    res = discover(net, n_jobs=1, **SMALL)
    assert res.rounds >= 1
    assert [o.objective for o in res.optima][:3] == pytest.approx(CASE9MOD, rel=1e-6)
    nlp = ACOPF(net)
    for o in res.optima:
        r = o.result
        assert r.success and r.status in IPOPT_SUCCESS_STATUSES and r.max_violation <= FEASIBILITY_TOL
        assert r.options["max_iter"] == nlp.default_options["max_iter"]  # solved as the ACOPF, not a modified problem
        again = nlp.solve(start=discovery_starts.Start("check", r.x))  # a KKT point stays put
        assert again.success and again.objective == pytest.approx(o.objective, rel=1e-8)
    st = res.strategies
    assert sum(s["starts"] for s in st.values()) == res.starts
    assert sum(s["converged"] for s in st.values()) == res.converged
    assert sum(n for s in st.values() for n in s["hits"].values()) == res.converged
    assert sum(s["new"] for s in st.values()) == len(res.optima)
    for i, o in enumerate(res.optima):
        assert sum(s["hits"].get(i, 0) for s in st.values()) == o.hits
        strategy = o.found_by.rstrip("0123456789")
        assert st[strategy]["hits"].get(i, 0) >= 1
    assert {"box", "objective", "perturb", "limits", "exclude"} <= set(st)
    d = res.to_dict()
    assert d["rounds"] == res.rounds and d["strategies"] == st


@pytest.mark.slow  # an end-to-end run of 6-17 s: in make test-slow, so that make test stays under 3 min
@needs_bukhsh
def test_cache_resumes_and_parallel_equals_serial(tmp_path):
    net = _net(BUKHSH / "case9mod.m")
    first = discover(net, n_jobs=1, cache=tmp_path, **SMALL)
    files = sorted(tmp_path.glob("*.npz"))
    assert len(files) == first.starts and first.cached == 0
    again = discover(net, n_jobs=1, cache=tmp_path, **SMALL)
    assert again.cached == again.starts == first.starts
    par = discover(net, n_jobs=2, **SMALL)
    for other in (again, par):
        assert [o.objective for o in other.optima] == pytest.approx([o.objective for o in first.optima], rel=1e-9)
        assert [(o.found_by, o.hits) for o in other.optima] == [(o.found_by, o.hits) for o in first.optima]
        assert {k: (v["starts"], v["converged"], v["hits"]) for k, v in other.strategies.items()} == \
            {k: (v["starts"], v["converged"], v["hits"]) for k, v in first.strategies.items()}
    files[0].write_bytes(b"not an npz")
    with pytest.raises(CacheIntegrityError, match=files[0].name):
        discover(net, n_jobs=1, cache=tmp_path, **SMALL)


@needs_bukhsh
def test_failed_modified_solve_is_recorded_with_its_status(monkeypatch):
    """An exclusion radius no feasible point satisfies: the modified problem fails, and the start is a
    failure named ``modified:<IPOPT status>``, never a solution."""
    net = _net(BUKHSH / "case9mod.m")
    nlp = ACOPF(net)
    ref = nlp.solve()
    monkeypatch.setattr(discovery_starts, "EXCLUDE_RADII", (1e3,))
    pd, qd = nlp.loads()
    res = run_task(nlp, Task("exclude", 0, 0, refs=(ref.x,)), pd, qd)
    assert not res.success and res.status.startswith("modified:")
    [(again, cached)] = run_tasks(nlp, [Task("exclude", 0, 0, refs=(ref.x,))], pd, qd)
    assert not again.success and again.status == res.status and not cached


def test_unknown_strategy_is_refused():
    nlp = ACOPF(load_case("22"))
    pd, qd = nlp.loads()
    with pytest.raises(ValueError, match=r"unknown discovery strategy 'nope'"):
        run_task(nlp, Task("nope", 0, 0), pd, qd)
    assert "nope" not in STRATEGIES


@needs_bukhsh
def test_limits_and_box_tasks_are_reproducible():
    net = _net(BUKHSH / "case9mod.m")
    nlp = ACOPF(net)
    pd, qd = nlp.loads()
    ref = nlp.solve()
    for task in (Task("box", 3, 0), Task("limits", 1, 0, refs=(ref.x,)), Task("objective", 2, 0)):
        a, b = run_task(nlp, task, pd, qd), run_task(nlp, task, pd, qd)
        assert a.status == b.status
        np.testing.assert_array_equal(a.x, b.x)


#: The archive's optima counts and spreads (%) that the default discovery reaches (bench_discovery).
ARCHIVE_REACHED = [("WB2", 2, 3.18), ("WB3", 2, 0.21), ("WB5", 2, 14.34), ("LMBM3", 5, 69.94),
                   ("case22loop", 2, 30.63), ("case30loopmod", 3, 132.90), ("case9mod", 4, None),
                   ("case118mod", 3, 50.97)]


@needs_bukhsh
@pytest.mark.slow
@pytest.mark.parametrize("name,count,spread", ARCHIVE_REACHED)
def test_default_discovery_reaches_the_archive(name, count, spread):
    res = discover(_net(BUKHSH / f"{name}.m"), escalate_below=ESCALATE_BELOW)
    objs = [o.objective for o in res.optima]
    assert len(objs) >= count
    if spread is not None:
        assert 100 * (objs[-1] - objs[0]) / objs[0] == pytest.approx(spread, abs=0.5)


@needs_bukhsh
@pytest.mark.slow
def test_wb5mod_file_differs_from_the_archive_which_is_wb5_at_vm_10pc():
    """WB5mod.m (Q bounds +-160, costs 6 and 2) has two optima; the archive's WB5mod entry (3 optima,
    117.32 %) is WB5.m with the voltage bounds widened to [0.9, 1.1], as its index says."""
    assert len(discover(_net(BUKHSH / "WB5mod.m"), escalate_below=ESCALATE_BELOW).optima) == 2
    net = load_case(str(BUKHSH / "WB5.m"))
    net.vmin[:], net.vmax[:] = 0.9, 1.1
    objs = [o.objective for o in discover(net, escalate_below=ESCALATE_BELOW).optima]
    assert objs == pytest.approx([918.55, 1988.19, 1996.19], rel=1e-5)
    assert 100 * (objs[-1] - objs[0]) / objs[0] == pytest.approx(117.32, abs=0.01)


def test_walk_enumerates_the_dispatch_patterns_one_toggle_away_and_polishes():
    net = load_case("39")
    nlp = ACOPF(net)
    r = nlp.solve()
    pg = r.x[nlp.i_pg]
    base = discovery_starts.dispatch_pattern(net, pg)
    toggles = discovery_starts.walk_toggles(net, pg)
    finite = np.isfinite(net.pmin) & np.isfinite(net.pmax) & (net.pmax - net.pmin > 1e-9)
    assert len(toggles) == 2 * int(finite.sum())
    assert all(v != base[j] for j, v in toggles) and len(set(toggles)) == len(toggles)
    j, v = next((j, v) for j, v in toggles if v == 1)  # one unit forced to its Pmax
    task = Task("walk", 0, 0, refs=(r.x,), toggle=(j, v))
    res = run_task(nlp, task, *nlp.loads(None, None))
    assert res.start == "walk"
    if res.success:  # the polish: a KKT point of the unmodified ACOPF, feasible
        assert res.max_violation <= FEASIBILITY_TOL
    else:
        assert res.status  # recorded with its status, never passed on as a solution


def test_walk_tasks_have_their_own_cache_digest():
    from acopfbench.discovery.runner import task_digest
    net = load_case("22")
    nlp = ACOPF(net)
    x = nlp.solve().x
    pd, qd = nlp.loads(None, None)
    a = task_digest(nlp, Task("walk", 0, 0, refs=(x,), toggle=(0, 1)), pd, qd)
    b = task_digest(nlp, Task("walk", 0, 0, refs=(x,), toggle=(0, -1)), pd, qd)
    assert a != b
    # tasks without a toggle keep the digest they had before the walk existed
    assert task_digest(nlp, Task("box", 3, 0), pd, qd) == task_digest(nlp, Task("box", 3, 0, toggle=()), pd, qd)


def test_the_default_discovery_escalates_with_the_walk_as_the_command_does():
    """A dataset's discovery and the ``discover`` command have one default: escalation with the walk."""
    assert DiscoverySettings().escalate_below == ESCALATE_BELOW == 0.8
    assert DiscoverySettings().as_dict()["n_walk"] == 120
    # the base search alone keeps the form of the datasets made while it was the default (their keys)
    assert DiscoverySettings(escalate_below=-1).as_dict() == {"seed": 0, "n_gaussian": 20, "n_uniform": 20,
                                                              "windings": [1], "n_pairs": 0}


@needs_bukhsh
@pytest.mark.slow
def test_walk_finds_case39mod2s_dispatch_optima():
    """case39mod2: 11 optima with the walk (7 before it; the archive lists 16), some first found by
    the walk.  (case118mod's intermediate optimum, also the walk's: ARCHIVE_REACHED above.)"""
    res = discover(_net(BUKHSH / "case39mod2.m"), escalate_below=ESCALATE_BELOW)
    assert len(res.optima) >= 11
    assert res.strategies["walk"]["new"] >= 1
