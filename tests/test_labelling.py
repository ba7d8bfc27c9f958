"""Labelling: the per-sample certificate (rigorous by default, :mod:`acopfbench.certify.certificate`) and
the per-solution suboptimality bounds, on the 22-bus ring (global 4538.80, loop flow 5929.14)."""

from __future__ import annotations

import numpy as np
import pytest

from acopfbench.grid.cases import load_case
from acopfbench.data.dataset import nominal_branches
from acopfbench.data.labelling import label_samples
from acopfbench.data.spec import DatasetSpec
from acopfbench.data.checks import certificate_choice
from acopfbench.core.errors import ConfigError, InputError
from acopfbench.core.tolerances import CERTIFIED_GAP

SAMPLES = [0, 1, 2, 3]


@pytest.fixture(scope="module")
def net22():
    return load_case("22")


@pytest.fixture(scope="module")
def branches22(net22):
    spec = DatasetSpec(net22, n_samples=len(SAMPLES), certificate=False, lagrangian_variants=())
    branches, _ = nominal_branches(spec)
    assert len(branches) == 2
    return branches


def _label(net, branches, certificate):
    spec = DatasetSpec(net, n_samples=len(SAMPLES), certificate=certificate, lagrangian_variants=())
    return label_samples(spec, branches, SAMPLES)


def test_default_certificate_is_rigorous_soc(net22):
    assert DatasetSpec(net22).certificate == "soc"
    assert DatasetSpec(net22).certificate_kind == "soc"


@pytest.mark.parametrize("kind", ["soc", "sdp"])
def test_rigorous_certificate_certifies_22_ring(net22, branches22, kind):
    """Every global label of the ring is certified (gap <= 1e-4; the proved SOC gap is ~1e-11,
    benchmarks/RESULTS_certificate.md), the bound never exceeds the global label, and the loop-flow
    labels are proven suboptimal by ~23 % (5929 against 4539)."""
    smp, sol = _label(net22, branches22, kind)
    assert (smp.global_branch == 0).all()
    assert smp.certified.all() and (smp.gap <= CERTIFIED_GAP).all() and (smp.gap >= -1e-9).all()
    assert (smp.lower_bound <= smp.f_global).all()
    assert (smp.cert_relaxation == kind).all() and smp.cert_rigorous.all()
    assert set(smp.cert_status) <= {"Solved", "AlmostSolved"}
    assert (smp.cert_time_s > 0).all()
    glob, loc = sol[sol.label == "global"], sol[sol.label == "local"]
    assert len(glob) == len(SAMPLES) and len(loc) == len(SAMPLES)
    np.testing.assert_allclose(glob.bound_gap.to_numpy(), smp.set_index("sample").loc[glob["sample"], "gap"].to_numpy(),
                               rtol=1e-9, atol=1e-12)
    assert (glob.suboptimality_at_least.abs() < 1e-12).all()
    assert ((loc.suboptimality_at_least > 0.2) & (loc.suboptimality_at_least < 0.25)).all()
    assert (loc.bound_gap >= loc.suboptimality_at_least).all()


def test_legacy_certificate_is_labelled_not_rigorous(net22, branches22):
    smp, _ = _label(net22, branches22, True)
    assert (smp.cert_relaxation == "soc_ipopt").all() and not smp.cert_rigorous.any()
    assert smp.certified.all()  # the ring's SOC relaxation is tight either way
    assert "soc_status" in smp and "soc_time_s" in smp


def test_no_certificate_no_columns(net22, branches22):
    smp, sol = _label(net22, branches22, False)
    assert "lower_bound" not in smp and "bound_gap" not in sol


@pytest.mark.parametrize("value, expected", [("soc", "soc"), ("SDP", "sdp"), (False, False), ("false", False),
                                             (None, False), (True, True), ("true", True)])
def test_certificate_choice(value, expected):
    assert certificate_choice(value) == expected


@pytest.mark.parametrize("value", ["qc", 3, "soc,sdp"])
def test_unknown_certificate_refused(net22, value):
    with pytest.raises(ConfigError) as ei:
        DatasetSpec(net22, certificate=value)
    assert isinstance(ei.value, InputError)
    msg = str(ei.value)
    assert "data.certificate" in msg and repr(value) in msg and "soc" in msg and "sdp" in msg


def test_cache_key_depends_on_certificate_kind(net22):
    keys = {DatasetSpec(net22, certificate=c).key() for c in ("soc", "sdp", True, False)}
    assert len(keys) == 4


def test_every_start_labelling_finds_the_optima_and_records_the_infeasible(net22, branches22):
    """From every start (data.random_starts set): a row per nominal branch, then the flat start and
    the random starts; on the 22-bus ring at +-20 % loads both optima persist (n_optima 2, the
    extra starts merged with them), the default labelling's rows and key are untouched."""
    from acopfbench.data.samplers import make_sampler
    wide = make_sampler({"name": "glocal", "l": 0.8, "u": 1.2, "sigma": 0.15})
    spec = DatasetSpec(net22, n_samples=2, sampler=wide, random_starts=2, lagrangian_variants=())
    smp, sol = label_samples(spec, branches22, [0, 1])
    assert list(smp.n_optima) == [2, 2] and list(smp.status) == ["ok", "ok"]
    assert sol.groupby("sample").size().tolist() == [5, 5]  # 2 nominal + flat + 2 random
    extra = sol[sol.branch >= 2]
    assert list(extra.attempt[:3]) == ["flat", "random0", "random1"]
    assert extra.status.str.startswith("merged_with_").all()
    assert (smp.f_global == sol[sol.label == "global"].set_index("sample").objective.loc[smp["sample"]].values).all()
    assert "label_starts" in spec.content() and "label_starts" not in DatasetSpec(net22).content()
    plain_smp, _ = label_samples(DatasetSpec(net22, n_samples=1, lagrangian_variants=()), branches22, [0])
    assert "status" not in plain_smp and "n_optima" not in plain_smp


def test_a_load_beyond_loadability_is_infeasible_not_dropped():
    """WB2 at 1.4x its load: no start converges and the SOC relaxation is proved infeasible, so
    the sample is kept with status infeasible (no global label, no bound)."""
    from tests.conftest import shared_network
    from acopfbench.data.samplers import make_sampler
    net = shared_network("bukhsh/WB2.m")
    spec = DatasetSpec(net, n_samples=1, random_starts=1, lagrangian_variants=(),
                       sampler=make_sampler({"name": "glocal", "l": 1.4, "u": 1.4, "sigma": 0.0}))
    branches, _ = nominal_branches(DatasetSpec(net, n_samples=1, lagrangian_variants=(), certificate=False))
    smp, sol = label_samples(spec, branches, [0])
    assert smp.status.tolist() == ["infeasible"] and smp.n_optima.tolist() == [0]
    assert smp.global_branch.tolist() == [-1] and np.isnan(smp.lower_bound.iloc[0])
    assert (sol.status == "failed").all() and len(sol) == len(branches) + 2
    # the relaxation came first and proved it: no start was run, each one recorded as not run
    assert (sol.ipopt_status == "Not_Run_Relaxation_Infeasible").all() and (sol.iterations == 0).all()
    assert sol.attempt.tolist()[-2:] == ["flat", "random0"] and sol.vm.map(lambda v: np.isnan(v).all()).all()
    # without a certificate every start runs (and fails) and the sample is failed, not infeasible
    smp2, sol2 = label_samples(DatasetSpec(net, n_samples=1, random_starts=1, lagrangian_variants=(),
                                           certificate=False, sampler=spec.sampler), branches, [0])
    assert smp2.status.tolist() == ["failed"] and (sol2.ipopt_status != "Not_Run_Relaxation_Infeasible").all()
    assert (sol2.iterations > 0).all()


def test_every_start_labelling_has_no_flat_retry_of_the_global_branch():
    """From every start, the flat start is one of the starts: the nominal global branch is not
    retried from it as well (the continuation labelling keeps that retry), and the key says so."""
    from tests.conftest import shared_network
    from acopfbench.data import labelling
    from acopfbench.data.samplers import make_sampler
    net = shared_network("bukhsh/WB2.m")
    spec = DatasetSpec(net, n_samples=1, random_starts=0, lagrangian_variants=(), certificate=False,
                       sampler=make_sampler({"name": "glocal", "l": 1.0, "u": 1.0, "sigma": 0.0}))
    branches, _ = nominal_branches(DatasetSpec(net, n_samples=1, lagrangian_variants=(), certificate=False))
    calls = []

    class Counting:
        def __init__(self, nlp):
            self.nlp = nlp

        def solve(self, pd, qd, start="flat", **kw):
            calls.append(start if isinstance(start, str) else start.kind)
            return self.nlp.solve(pd, qd, start=start, **kw)

        def __getattr__(self, name):
            return getattr(self.nlp, name)

    nlp = Counting(labelling.spec_acopf(spec))
    labelling._solve_branches(nlp, branches, net.pd * 1.5, net.qd * 1.5, spec)  # beyond WB2's loadability
    assert "flat" not in calls
    calls.clear()
    plain = DatasetSpec(net, n_samples=1, lagrangian_variants=(), certificate=False)
    labelling._solve_branches(nlp, branches, net.pd * 1.5, net.qd * 1.5, plain)
    assert "flat" in calls
    assert spec.content()["label_starts"]["version"] == 2
