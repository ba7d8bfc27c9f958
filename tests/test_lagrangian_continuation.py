"""The continuation solve of the Lagrangian targets (``data.lagrangian_solve=continuation``,
issue 12): its settings, its keys, and what a continuation solve returns.

Whether continuation finds the same or a lower L_mu than the flat start is measured, not tested
(it is not guaranteed on a non-convex L_mu): ``benchmarks/bench_dataset.py --compare-joint K``.
"""

from __future__ import annotations

import numpy as np
import pytest

from acopfbench.opf.acopf import ACOPF
from acopfbench.grid.cases import load_case
from acopfbench.data.spec import DatasetSpec
from acopfbench.core.errors import ConfigError
from acopfbench.bench.run_data import case_settings
from acopfbench.data.targets import continued_minimiser
from acopfbench.opf.lagrangian import make_lagrangian

from tests.test_schema import compose_cfg


@pytest.fixture(scope="module")
def net22():
    return load_case("22")


def test_flat_keys_unchanged_and_continuation_has_its_own(net22):
    flat = DatasetSpec(net22)
    assert flat.lagrangian_solve == "flat"
    assert flat.variant_key("faithful") == "738ffbfed35a"  # as pinned in test_spec.py
    assert "solve" not in flat.variant_content("faithful")
    cont = DatasetSpec(net22, lagrangian_solve="continuation")
    assert cont.key() == flat.key()  # the labels are the same; only the targets differ
    assert cont.variant_key("faithful") != flat.variant_key("faithful")
    assert cont.variant_content("faithful")["solve"]["kind"] == "continuation"


def test_unknown_solve_is_refused_naming_the_key(net22):
    with pytest.raises(ConfigError, match=r"data\.lagrangian_solve='warm'.*flat, continuation"):
        DatasetSpec(net22, lagrangian_solve="warm")


def test_case_defaults_choose_the_solve_and_the_paper_grid_pins_flat():
    assert case_settings(compose_cfg(["case=118"]), load_case("118"))["lagrangian_solve"] == "continuation"
    assert case_settings(compose_cfg(["case=22"]), load_case("22"))["lagrangian_solve"] == "flat"
    assert case_settings(compose_cfg(["case=118", "data.lagrangian_solve=flat"]),
                         load_case("118"))["lagrangian_solve"] == "flat"
    assert case_settings(compose_cfg(["experiment=paper", "case=118"]), load_case("118"))["lagrangian_solve"] == "flat"
    assert case_settings(compose_cfg(["experiment=atlas", "case=118"]), load_case("118"))["lagrangian_solve"] == "flat"


def test_continuation_from_a_minimiser_returns_it_and_picks_the_lowest(net22):
    r = ACOPF(net22).solve()
    lag = make_lagrangian(net22, "faithful")
    cold = lag.solve(r.lam_p, r.lam_q)
    assert cold.success and cold.x is not None and cold.lam_x is not None
    again = lag.solve(r.lam_p, r.lam_q, warm=cold)
    assert again.success and again.start == "anchor"
    assert again.iterations < cold.iterations
    assert abs(again.value - cold.value) <= 1e-6 * abs(cold.value)
    assert np.max(np.abs(again.vm - cold.vm)) < 1e-5
    # two anchors: the result is the lower of the two continuations, iterations summed
    other = lag.solve(0.9 * r.lam_p, 0.9 * r.lam_q)
    best, label = continued_minimiser(lag, [other, cold], r.lam_p, r.lam_q, net22.pd, net22.qd)
    tries = [lag.solve(r.lam_p, r.lam_q, warm=a) for a in (other, cold)]
    assert label == f"anchor{int(np.argmin([t.value for t in tries]))}"
    assert best.value == pytest.approx(min(t.value for t in tries), rel=1e-9)
    assert best.iterations == sum(t.iterations for t in tries)
    # no anchor: the flat start
    flat, label = continued_minimiser(lag, [], r.lam_p, r.lam_q, net22.pd, net22.qd)
    assert label == "flat" and flat.value == pytest.approx(cold.value, rel=1e-9)


def test_a_warm_start_needs_a_successful_solve(net22):
    lag = make_lagrangian(net22, "faithful")
    r = ACOPF(net22).solve()
    bad = lag.solve(r.lam_p, r.lam_q)
    bad.success = False
    with pytest.raises(ValueError, match="successful solve"):
        lag.solve(r.lam_p, r.lam_q, warm=bad)


@pytest.mark.slow  # a test of about 5 s: in make test-slow, so that make test stays under 3 min
def test_continuation_dataset_records_each_targets_start(tmp_path, net22):
    from acopfbench.data.dataset import build_dataset
    spec = DatasetSpec(net22, n_samples=6, certificate=False, shard_size=3, lagrangian_solve="continuation")
    ds = build_dataset(spec, cache_dir=tmp_path, n_jobs=1)
    sol = ds.solutions
    ok = sol[sol.status == "ok"]
    assert len(ok) and ok.lag_faithful_success.all()
    assert ok.lag_faithful_start.str.match(r"^(anchor\d+|flat)$").all()
    assert (sol.loc[sol.status != "ok", "lag_faithful_start"] == "").all()
    assert ds.meta["variants"]["faithful"]["solve"]["kind"] == "continuation"
