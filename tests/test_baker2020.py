"""Tests of acopfbench/learning/methods/baker2020.py: the output maps of the Baker (2020) baseline.

The reference is the ACOPF itself: on ``$ACOPFBENCH_CASES/bukhsh/case30loopmod.m`` (Pmax 300000 MW on
every generator, dispatch about 95 MW) the paper's map onto [Pmin, Pmax] cannot resolve the
set-points, the map onto the labels' range can.  The end-to-end runs through the Hydra configs are
in tests/test_methods.py (22-bus) and the Must-show commands of the report (case30loopmod)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hydra import compose, initialize_config_dir

from acopfbench.opf.acopf import ACOPF
from acopfbench.grid.cases import load_case
from acopfbench.app.schema import register
from acopfbench.data.labelling import sample_loads
from acopfbench.core.errors import ConfigError
from acopfbench.learning.methods import Context, get_method
from acopfbench.learning.methods.baker2020 import LABEL_MARGIN, MIN_MARGIN, OUTPUT_MAPS, output_interval
from acopfbench.learning.models import TrainConfig

from tests.conftest import CASES_DIR  # noqa: E402

CASE30LOOPMOD = CASES_DIR / "bukhsh" / "case30loopmod.m"
CONF_DIR = Path(__file__).resolve().parents[1] / "conf"


def test_output_interval_labels_within_bounds():
    y = np.array([[1.0, 1.10, 5.0], [2.0, 1.10, 5.0], [1.5, 1.10, 5.0]])
    lo, hi = np.array([0.0, 0.9, 5.0]), np.array([3000.0, 1.1, 5.0])
    a, b = output_interval(y, lo, hi, "labels")
    np.testing.assert_allclose(a, [1.0 - LABEL_MARGIN, 1.10 - MIN_MARGIN, 5.0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(b, [2.0 + LABEL_MARGIN, 1.10, 5.0], rtol=0, atol=1e-15)  # clipped at vmax, pmax
    a, b = output_interval(y, lo, hi, "bounds")
    assert np.array_equal(a, lo) and np.array_equal(b, hi)
    with pytest.raises(ConfigError, match="method.output_map='clip'"):
        output_interval(y, lo, hi, "clip")


def test_default_map_is_labels_and_config_accepts_both():
    assert OUTPUT_MAPS[0] == "labels"
    register()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=["method=baker2020"])
        assert cfg.method.output_map == "labels"
        cfg = compose("config", overrides=["method=baker2020", "method.output_map=bounds"])
        assert cfg.method.output_map == "bounds"


def test_unknown_map_is_a_config_error():
    net = load_case("22")
    with pytest.raises(ConfigError, match="method.output_map='sigmoid'.*labels, bounds"):
        get_method("baker2020")({"output_map": "sigmoid"}, Context(net=net, acopf=ACOPF(net)))


def _labelled(net, n):
    """(train frame, test frame) of global ACOPF labels at n sampled loads (+-1 %)."""
    ac = ACOPF(net)
    pds, qds = sample_loads(net, range(n), 0.01, 0)
    rows = []
    for pd_, qd_ in zip(pds, qds):
        r = ac.solve(pd_, qd_, start="flat")
        assert r.success
        rows.append({"pd": pd_, "qd": qd_, "vm": r.vm, "pg": r.pg, "f_global": r.objective})
    df = pd.DataFrame(rows)
    return df.iloc[: n - 10].reset_index(drop=True), df.iloc[n - 10:].reset_index(drop=True)


@pytest.fixture(scope="module")
def case30loopmod():
    if not CASE30LOOPMOD.is_file():
        pytest.skip(f"{CASE30LOOPMOD} not available")
    net = load_case(str(CASE30LOOPMOD))
    assert np.all(net.pmax == 3000.0)  # 300000 MW at 100 MVA
    return net, *_labelled(net, 90)


def _run(net, train, test, output_map):
    ctx = Context(net=net, acopf=ACOPF(net), train=TrainConfig(max_epochs=300, device="cpu"))
    m = get_method("baker2020")({"output_map": output_map}, ctx)
    info = m.fit(train)
    assert info["output_map"] == output_map
    pred = m.predict(test)
    recs = [m.solve_instance(i, row, pred) for i, row in enumerate(test.itertuples())]
    assert all(r["output_map"] == output_map for r in recs)
    ratio = np.array([r["predicted_cost"] for r in recs]) / test["f_global"].to_numpy()
    conv = np.array([r["pf_converged"] for r in recs])
    lo, hi = np.r_[net.pmin, net.vmin[net.gen_bus]], np.r_[net.pmax, net.vmax[net.gen_bus]]
    y = np.hstack([pred.extra["pg"], pred.extra["vg"]])
    assert np.all(y >= lo) and np.all(y <= hi)  # either map predicts within the bounds
    return ratio, conv


@pytest.mark.slow  # about 5 s: in make test-slow to keep make test under 3 min
def test_labels_map_resolves_unbounded_generators(case30loopmod):
    net, train, test = case30loopmod
    ratio, conv = _run(net, train, test, "labels")
    assert np.all(np.abs(ratio - 1) <= 0.01)
    assert conv.all()


@pytest.mark.slow  # 4 s: make test-slow, so that make test stays under 3 min
def test_paper_map_fails_there(case30loopmod):
    """The contrast: the same data through the paper's map onto [0, 300000 MW]."""
    net, train, test = case30loopmod
    ratio, conv = _run(net, train, test, "bounds")
    assert np.mean(ratio) > 2.0
    assert not conv.any()
