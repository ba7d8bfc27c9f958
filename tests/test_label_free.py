"""Tests of acopfbench/learning/self_supervised.py and acopfbench/learning/methods/label_free.py,
and of the torch form of the AC equations (acopfbench/opf/formulation.py, ``ACModel.with_arrays``):
the torch equations are the numpy ones (checked at a random point and, independently, at IPOPT's
optimum, where the residuals vanish and the cost is the objective); the label-free training cuts
the violations of the AC equations and reads no label."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import torch

from acopfbench.opf.acopf import ACOPF
from acopfbench.grid.cases import load_case
from acopfbench.learning.methods import Context
from acopfbench.learning.methods.label_free import LabelFree
from acopfbench.learning.self_supervised import ACOPFResiduals, PointMap, SelfSupervisedConfig, SelfSupervisedOPF
from acopfbench.learning.train_config import TrainConfig
from acopfbench.data.labelling import sample_loads


@pytest.fixture(scope="module")
def nlp22():
    return ACOPF(load_case("22"))


def _t(a):
    return torch.as_tensor(np.asarray(a, float), dtype=torch.float64)


def test_torch_equations_are_the_numpy_ones(nlp22):
    net, m = nlp22.net, nlp22.model
    rng = np.random.default_rng(0)
    vm = rng.uniform(0.95, 1.05, (3, net.n_bus))
    va = rng.normal(0, 0.2, (3, net.n_bus))
    pg, qg = rng.uniform(0, 2, (3, net.n_gen)), rng.uniform(-1, 1, (3, net.n_gen))
    tw = m.with_arrays(_t)
    flows_t = tw.branch_flows(_t(vm), _t(va))
    gp_t, gq_t = tw.balance(_t(vm), _t(va), _t(pg), _t(qg), _t(net.pd), _t(net.qd))
    cost_t = tw.cost(_t(pg))
    for b in range(3):
        for ft, fn in zip(flows_t, m.branch_flows(vm[b], va[b])):
            assert ft[b].numpy() == pytest.approx(fn, rel=1e-12, abs=1e-12)
        gp, gq = m.balance(vm[b], va[b], pg[b], qg[b], net.pd, net.qd)
        assert gp_t[b].numpy() == pytest.approx(gp, abs=1e-12) and gq_t[b].numpy() == pytest.approx(gq, abs=1e-12)
        assert float(cost_t[b]) == pytest.approx(net.total_cost(pg[b]), rel=1e-12)


@pytest.mark.parametrize("case", ["22", "39"])
def test_residuals_vanish_at_ipopts_optimum(case):
    nlp = ACOPF(load_case(case))
    r = nlp.solve()
    assert r.success
    res = ACOPFResiduals(nlp, dtype=torch.float64)
    f, h, g = res(*(_t(v)[None] for v in (r.va, r.vm, r.pg, r.qg, nlp.net.pd, nlp.net.qd)))
    assert float(f[0]) * res.f0 == pytest.approx(r.objective, rel=1e-10)
    assert float(h.abs().max()) < 1e-6
    assert float(g.max()) < 1e-6  # thermal (relative), angle and generator limits hold (IPOPT's tolerance)
    assert h.shape[1] == res.n_eq and g.shape[1] == res.n_ineq


def test_the_point_map_keeps_vm_in_bounds_and_the_reference_angle(nlp22):
    net = nlp22.net
    pm = PointMap.of(net, torch.float64, "cpu")
    z = torch.randn(5, pm.n_out, dtype=torch.float64) * 10
    va, vm, pg, qg = pm(z)
    assert (vm >= _t(net.vmin)).all() and (vm <= _t(net.vmax)).all()
    assert torch.equal(va[:, net.ref], _t(net.va0[net.ref]).expand(5, -1))
    assert pg.shape == (5, net.n_gen) and qg.shape == (5, net.n_gen)


def test_training_cuts_the_violation_and_reads_only_loads(nlp22):
    net = nlp22.net
    pds, qds = sample_loads(net, range(120), 0.01, 0)
    loads = np.hstack([np.stack(pds), np.stack(qds)])
    model = SelfSupervisedOPF(nlp22, TrainConfig(max_epochs=40, batch_size=32, device="cpu", seed=1),
                              SelfSupervisedConfig(rounds=4))
    torch.manual_seed(1)
    r = model.fit(loads)
    assert len(r.history.train_loss) == 40 and r.rho >= 10.0
    first = r.history.val_loss[0]
    assert r.violation_val < 0.5 * first, (first, r.violation_val)
    va, vm, pg, qg = model.predict(loads[:3])
    assert va.shape == (3, net.n_bus) and np.all(np.isfinite(pg))
    # the method's fit sees only the loads: a training set without a single label column
    ctx = Context(net=net, acopf=nlp22, seed=0, train=TrainConfig(max_epochs=4, batch_size=32, device="cpu"))
    method = LabelFree({"rounds": 2, "epochs": None, "batch_size": None}, ctx)  # null: the model group's
    train = pd.DataFrame({"sample": range(120), "pd": list(pds), "qd": list(qds)})
    info = method.fit(train)
    assert info["n_train"] == 120 and np.isfinite(info["violation_val_median"])
    pred = method.predict(train[["sample", "pd", "qd"]].iloc[:5])
    assert len(pred.starts) == 5 and all(s.x0.shape == (nlp22.nx,) for s in pred.starts)


def test_an_unknown_loss_is_refused(nlp22):
    from acopfbench.core.errors import ConfigError
    with pytest.raises(ConfigError, match="method.loss='dual': expected one of primal_dual, penalty"):
        SelfSupervisedOPF(nlp22, TrainConfig(device="cpu"), SelfSupervisedConfig(loss="dual"))
