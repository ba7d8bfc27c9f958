"""Discovery of the distinct local optima against the archived optima of the paper's networks
(Bukhsh et al.'s 22-bus ring and case118mod; case39 has one known optimum), the graph helpers that
build the winding starts, and the ``python -m acopfbench.discover`` command."""

from __future__ import annotations

import functools
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from acopfbench.grid.cases import load_case
from acopfbench.discovery.search import discover
from acopfbench.discovery.cycles import adjacency, fundamental_cycles, winding_angles

# Certified / archived optima, $/h (KNOWN_OPTIMA.md, as in test_acopf.py).
CASE22_GLOBAL, CASE22_LOOPFLOW = 4538.80093, 5929.14142
CASE39_OPT = 41864.1774
CASE118MOD_GLOBAL, CASE118MOD_LOOPFLOW = 129625.026, 195695.5
CASE118MOD_MIDDLE = 177984.33  # first found by the escalation's walk


@functools.lru_cache(maxsize=None)
def _net(name):
    return load_case(name)


@functools.lru_cache(maxsize=None)
def _discover(name):
    return discover(_net(name))


def _winding_number(va, cycle) -> float:
    """Sum of the wrapped angle differences round ``cycle`` (closing edge included), in turns."""
    cyc = np.asarray(cycle)
    d = np.angle(np.exp(1j * (va[np.roll(cyc, -1)] - va[cyc])))
    return float(d.sum() / (2 * np.pi))


def _bus_pairs(net) -> set[tuple[int, int]]:
    return {(min(f, t), max(f, t)) for f, t in zip(net.f_bus.tolist(), net.t_bus.tolist()) if f != t}


# ------------------------------------------------------------------------------------------------
# discovery
# ------------------------------------------------------------------------------------------------

@pytest.mark.slow  # 7 s: in make test-slow (make test under 3 minutes on a 2.0 GHz machine)
def test_case22_two_optima_loop_flow_both_ways():
    """Two optima: the global one (no winding) and the loop flow, found circulating either way round
    the ring (two KKT points of equal cost, winding +1 and -1 turn: one optimum, two variants)."""
    res = _discover("22")
    assert [o.objective for o in res.optima] == pytest.approx([CASE22_GLOBAL, CASE22_LOOPFLOW], rel=1e-6)
    glob, loop = res.optima
    assert glob.gap == 0.0 and loop.gap == pytest.approx((CASE22_LOOPFLOW - CASE22_GLOBAL) / CASE22_GLOBAL, rel=1e-6)
    assert glob.variants == [] and len(loop.variants) == 1
    (cycle,) = fundamental_cycles(_net("22"))
    assert _winding_number(glob.result.va, cycle) == pytest.approx(0.0, abs=1e-9)
    windings = sorted(round(_winding_number(r.va, cycle), 9) for r in (loop.result, *loop.variants))
    assert windings == [-1.0, 1.0]
    assert loop.result.objective == pytest.approx(loop.variants[0].objective, rel=1e-9)
    assert res.starts == sum(res.starts_by_kind.values()) == 1 + 20 + 20 + 2
    assert glob.hits + loop.hits == res.converged <= res.starts
    assert glob.found_by == "flat"


@pytest.mark.slow  # 39 buses: the discovery runs its starts on every core (about 20 CPU-seconds)
def test_case39_single_optimum():
    res = _discover("39")
    assert len(res.optima) == 1
    assert res.optima[0].objective == pytest.approx(CASE39_OPT, rel=1e-6)
    assert res.starts_by_kind["winding"] == 2 * len(fundamental_cycles(_net("39")))


@pytest.mark.slow
def test_case118mod_global_loop_flow_and_the_walks_optimum():
    """case118mod, the default (escalated) discovery: the certified global optimum, the loop-flow
    optimum, which only a winding start reaches (random restarts all land on the global one), and
    the intermediate optimum the walk finds: the archive's three."""
    res = _discover("118")
    objs = [o.objective for o in res.optima]
    assert len(objs) == 3 and objs[0] == pytest.approx(CASE118MOD_GLOBAL, rel=1e-6)
    assert objs[1] == pytest.approx(CASE118MOD_MIDDLE, rel=1e-6) and res.optima[1].found_by in ("walk", "limits")
    assert any(o == pytest.approx(CASE118MOD_LOOPFLOW, rel=1e-5) for o in objs[1:])
    loop = next(o for o in res.optima if o.objective == pytest.approx(CASE118MOD_LOOPFLOW, rel=1e-5))
    assert loop.found_by.startswith("winding")
    assert objs == sorted(objs)


# ------------------------------------------------------------------------------------------------
# graph helpers
# ------------------------------------------------------------------------------------------------

def _assert_is_cycle(net, cyc):
    adj = adjacency(net)
    assert len(cyc) >= 3 and len(set(cyc)) == len(cyc)
    for a, b in zip(cyc, np.roll(cyc, -1).tolist()):
        assert b in adj[a], (a, b)


def test_fundamental_cycle_of_22_ring():
    net = _net("22")
    cycles = fundamental_cycles(net)
    assert len(cycles) == 1
    assert sorted(cycles[0]) == list(range(net.n_bus))
    _assert_is_cycle(net, cycles[0])


@pytest.mark.parametrize("name", ["39", "118"])
def test_fundamental_cycles_count(name):
    """Cycle rank of a connected graph: distinct bus pairs - buses + 1 (case118mod has parallel
    branches: 186 branches on 179 pairs, which must add no cycle)."""
    net = _net(name)
    cycles = fundamental_cycles(net)
    assert len(cycles) == len(_bus_pairs(net)) - net.n_bus + 1
    for cyc in cycles:
        _assert_is_cycle(net, cyc)
    assert len({frozenset(c) for c in cycles}) == len(cycles)


@pytest.mark.parametrize("name", ["22", "39"])
@pytest.mark.parametrize("sign", [1, -1])
def test_winding_angles_wind_once(name, sign):
    """Round its own cycle the start winds exactly sign * 2 pi; every bus off the cycle copies a
    cycle bus's angle; the reference keeps its angle."""
    net = _net(name)
    for cyc in fundamental_cycles(net):
        va = winding_angles(net, [(cyc, sign)])
        assert _winding_number(va, cyc) == pytest.approx(sign, abs=1e-12)
        assert va[net.ref[0]] == pytest.approx(net.va0[net.ref[0]], abs=1e-12)
        on_cycle = va[cyc]
        off = np.setdiff1d(np.arange(net.n_bus), cyc)
        assert np.all(np.min(np.abs(va[off][:, None] - on_cycle[None, :]), axis=1) < 1e-12)


def test_winding_angles_of_two_cycles_add():
    net = _net("39")
    c1, c2 = fundamental_cycles(net)[:2]
    both = winding_angles(net, [(c1, 1), (c2, -1)])
    sep = winding_angles(net, [(c1, 1)]) + winding_angles(net, [(c2, -1)]) - net.va0[net.ref[0]]
    np.testing.assert_allclose(both, sep, atol=1e-12)


# ------------------------------------------------------------------------------------------------
# command line
# ------------------------------------------------------------------------------------------------

def _cli(*args):
    return subprocess.run([sys.executable, "-m", "acopfbench.discover", *args], capture_output=True, text=True,
                          timeout=300, env={**os.environ, "OMP_NUM_THREADS": "1"})


@pytest.mark.slow  # a test of about 5 s: in make test-slow, so that make test stays under 3 min
def test_cli_json_case22():
    p = _cli("22", "--json")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)  # exactly one JSON document on stdout, nothing else
    assert {"case", "optima", "starts", "time_s"} <= set(out)
    assert out["case"] == "case22loop"
    objs = [o["objective"] for o in out["optima"]]
    assert objs == sorted(objs)
    assert objs == pytest.approx([CASE22_GLOBAL, CASE22_LOOPFLOW], rel=1e-6)
    for o in out["optima"]:
        assert {"objective", "gap", "found_by", "hits"} <= set(o)
    assert out["optima"][0]["gap"] == 0.0 and out["optima"][1]["variants"] == 2
    assert out["starts"] == 43 and out["time_s"] > 0


def test_cli_bad_case_exits_2():
    p = _cli("no_such_case", "--json")
    assert p.returncode == 2
    assert "unknown case 'no_such_case'" in p.stderr and p.stdout == ""
