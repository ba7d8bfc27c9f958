"""Tests of acopfbench/bench/harness.py and the method contract of acopfbench/learning/methods/base.py: one loop
over the test loads, the default final step (the ACOPF from the method's start, flat when the start
is missing or holds NaN), records of methods with their own final step, and paired baselines that
reuse the method's solve only when IPOPT would repeat it.  On the bundled 22-bus loop (no shared
files needed); four test loads."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from acopfbench.opf.acopf import ACOPF
from acopfbench.opf.start import Start, flat_start
from acopfbench.grid.cases import load_case
from acopfbench.data.labelling import sample_loads
from acopfbench.bench.harness import evaluate
from acopfbench.learning.methods import Context, Method, Prediction, get_method
from acopfbench.learning.methods.base import InstanceRecord, baseline_start, paired_random_start

N = 4
BASE = ["instance", "sample", "method", "f_global", "inference_time_s", "fallback"]
SOLVE = ["status", "success", "objective", "iterations", "time_s"]


@pytest.fixture(scope="module")
def setup():
    net = load_case("22")
    nlp = ACOPF(net)
    pds, qds = sample_loads(net, range(10, 10 + N), 0.01, 0)
    rows = []
    for k, (pd_, qd_) in enumerate(zip(pds, qds)):
        r = nlp.solve(pd_, qd_, start="flat")
        assert r.success
        rows.append({"sample": 10 + k, "pd": pd_, "qd": qd_, "f_global": r.objective})
    return Context(net=net, acopf=nlp, seed=3), pd.DataFrame(rows)


class _Starts(Method):
    """Hands over the starts given (one per test load)."""

    name = "given"

    def __init__(self, starts, ctx, inference=0.0):
        super().__init__({}, ctx)
        self.starts, self.inference = starts, inference

    def predict(self, test):
        return Prediction(starts=list(self.starts), inference_time_s=self.inference)


def _run(method, ctx, test, baselines=("flat", "random")):
    return evaluate(method, test, ctx, method.predict(test), baselines=baselines)


def test_one_row_per_load_with_the_documented_columns(setup):
    ctx, test = setup
    df = _run(_Starts([flat_start(ctx.acopf)] * N, ctx, inference=0.4), ctx, test)
    assert list(df.columns) == (BASE + SOLVE + ["start_kind", "start_options", "load_factor", "n_optima"]
                                + [f"{b}_{c}" for b in ("flat", "random") for c in SOLVE])
    # the test frame here has no n_optima (-1: unknown); the load factor is the total over the nominal total
    assert (df["n_optima"] == -1).all()
    assert df["load_factor"].to_numpy() == pytest.approx([p.sum() / ctx.net.pd.sum() for p in test["pd"]], rel=1e-12)
    assert 0.98 < df["load_factor"].min() <= df["load_factor"].max() < 1.02
    assert list(df["instance"]) == list(range(N)) and list(df["sample"]) == list(test["sample"])
    assert (df["method"] == "given").all()
    assert df["inference_time_s"].to_numpy() == pytest.approx(np.full(N, 0.4 / N), rel=1e-15)
    assert df["objective"].to_numpy() == pytest.approx(test["f_global"].to_numpy(), rel=1e-9)
    assert (df["start_kind"] == "flat").all() and (df["start_options"] == "{}").all()
    assert not df["fallback"].any()


def test_flat_baseline_reuses_an_identical_flat_solve(setup):
    """The method's start is the flat start with no options: the flat baseline is that same solve
    (the same IPOPT time to the last digit), the random one a solve of its own."""
    ctx, test = setup
    df = _run(_Starts([flat_start(ctx.acopf)] * N, ctx), ctx, test)
    assert (df["flat_time_s"] == df["time_s"]).all()
    assert (df["flat_iterations"] == df["iterations"]).all()
    assert (df["random_iterations"] != df["iterations"]).any()


def test_random_method_shares_the_paired_random_solve(setup):
    ctx, test = setup
    m = get_method("random")({}, ctx)
    df = _run(m, ctx, test)
    assert (df["random_time_s"] == df["time_s"]).all() and (df["start_kind"] == "random").all()
    st = paired_random_start(ctx.acopf, 3, 12)
    assert np.array_equal(st.x0, baseline_start(ctx.acopf, "random", 3, 12).x0)
    assert not np.array_equal(st.x0, paired_random_start(ctx.acopf, 4, 12).x0)  # seeded by the run's seed


def test_missing_or_nan_start_falls_back_to_flat(setup):
    ctx, test = setup
    bad = np.array(flat_start(ctx.acopf).x0, float)
    bad[3] = np.inf
    starts = [None, Start("given", bad), flat_start(ctx.acopf), None]
    df = _run(_Starts(starts, ctx), ctx, test)
    assert list(df["fallback"]) == [True, True, False, True]
    assert (df["start_kind"] == "flat").all() and df["success"].all()
    assert (df["iterations"] == df["flat_iterations"]).all()


def test_a_start_with_options_is_not_shared_and_a_failure_keeps_its_status(setup):
    ctx, test = setup
    st = flat_start(ctx.acopf)
    capped = Start("capped", np.array(st.x0, float), options={"max_iter": 2})
    df = _run(_Starts([capped] * N, ctx), ctx, test, baselines=("flat",))
    assert (df["status"] == "Maximum_Iterations_Exceeded").all()
    assert (~df["success"]).all() and df["objective"].isna().all() and (df["iterations"] == 2).all()
    assert df["flat_success"].all() and (df["flat_iterations"] > 2).all()
    assert json.loads(df["start_options"].iloc[0]) == {"max_iter": 2}
    assert not any(c.startswith("random_") for c in df.columns)


class _NoSolve(Method):
    """A final step without an ACOPF (as baker2020's power flow): its own columns only."""

    name = "nosolve"
    kind = "power_flow"

    def predict(self, test):
        return Prediction(starts=[None] * len(test), inference_time_s=0.0, extra={"v": np.arange(len(test)) * 1.5})

    def solve_instance(self, i, row, pred):
        return InstanceRecord(fallback=i == 1, extra={"value": float(pred.extra["v"][i]), "sample_seen": row.sample})


def test_a_method_with_its_own_final_step(setup):
    ctx, test = setup
    df = _run(_NoSolve({}, ctx), ctx, test)
    assert list(df.columns) == BASE + ["value", "sample_seen", "load_factor", "n_optima"] + [f"{b}_{c}" for b in ("flat", "random")
                                                                  for c in SOLVE]
    assert list(df["value"]) == [0.0, 1.5, 3.0, 4.5] and list(df["sample_seen"]) == list(test["sample"])
    assert list(df["fallback"]) == [False, True, False, False]
    assert df["flat_success"].all() and df["random_success"].all()


def test_record_columns_charge_summed_time_and_iterations(setup):
    ctx, test = setup
    r = test.iloc[0]
    res = ctx.acopf.solve(r.pd, r.qd, start="flat")
    rec = InstanceRecord(result=res, time_s=1.25, iterations=77, start_kind="flat", extra={"rounds": 2})
    assert list(rec.columns()) == ["fallback"] + SOLVE + ["rounds", "start_kind"]
    assert (rec["time_s"], rec["iterations"], rec["rounds"], rec["objective"]) == (1.25, 77, 2, res.objective)
    assert rec.reuses(flat_start(ctx.acopf)) is None  # no start of its own: nothing to share
    own = InstanceRecord(result=res, start=flat_start(ctx.acopf))
    assert own.reuses(flat_start(ctx.acopf)) is res
    assert own.reuses(paired_random_start(ctx.acopf, 0, 0)) is None


def test_default_baseline_and_method_share_ipopts_default_start(setup):
    """``default`` as a paired baseline solves from IPOPT's own start (bounds' midpoints); the
    ``default`` method's solve is reused by it (same point, no options)."""
    ctx, test = setup
    st = baseline_start(ctx.acopf, "default", ctx.seed, 10)
    assert st.kind == "default"
    m = get_method("default")({}, ctx)
    df = _run(m, ctx, test, baselines=("flat", "default"))
    assert (df["start_kind"] == "default").all()
    assert (df["default_time_s"] == df["time_s"]).all() and (df["default_iterations"] == df["iterations"]).all()
    assert df["success"].all() and df["default_success"].all() and df["flat_success"].all()
    assert df["objective"].to_numpy() == pytest.approx(test["f_global"].to_numpy(), rel=1e-6)
    with pytest.raises(ValueError, match="unknown paired baseline 'ipopt'"):
        baseline_start(ctx.acopf, "ipopt", ctx.seed, 10)
