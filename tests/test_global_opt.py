"""The global solver (acopfbench.certify.global_opt, SCIP): on networks whose global optimum is known
and certified, the lower bound SCIP proves equals it within 1e-6 relative, with no convex bound given
(no cut); an IPOPT solution may be given as the first incumbent, which only helps pruning."""

from __future__ import annotations

import pytest

from tests.conftest import shared_network

pytest.importorskip("pyscipopt")

from acopfbench.certify.global_opt import GLOBAL_GAP, global_bound  # noqa: E402
from acopfbench.grid.cases import load_case  # noqa: E402
from acopfbench.opf.acopf import ACOPF  # noqa: E402

#: case22loop's global (KNOWN_OPTIMA.md, certified by the SOC bound to 1e-10)
CASE22_GLOBAL = 4538.80093


def _check(net, known: float, limit: float, start=None):
    g = global_bound(net, time_limit_s=limit, start=start)
    assert g.proved, g.as_dict()
    assert g.gap <= GLOBAL_GAP
    assert abs(g.lower_bound - known) / known <= 1e-6, g.as_dict()  # the proved optimum
    assert abs(g.upper_bound - known) / known <= 1e-5, g.as_dict()  # a point feasible to SCIP's 1e-6
    assert not g.relaxed
    return g


def test_wb2_global_proved_equals_the_certified_optimum():
    net = shared_network("bukhsh/WB2.m")
    known = ACOPF(net).solve().objective  # the flat start reaches WB2's global (877.78 $/h)
    _check(net, known, limit=120)


def test_the_start_and_the_cut_are_taken():
    """Given the known optimum as incumbent and a valid bound as cut, SCIP keeps both: its upper
    bound is at most the start's cost, its lower bound at least the cut."""
    net = shared_network("bukhsh/WB2.m")
    res = ACOPF(net).solve()
    g = global_bound(net, time_limit_s=60, start=res, lower=res.objective * (1 - 1e-3))
    assert g.upper_bound <= res.objective * (1 + 1e-9)
    assert g.lower_bound >= res.objective * (1 - 1e-3) - 1e-9
    assert g.proved


def test_a_cubic_cost_is_refused():
    from acopfbench.core.errors import CertificateError
    net = load_case("22")
    import numpy as np
    net.cost = np.hstack([net.cost, np.ones((net.n_gen, 1))])
    with pytest.raises(CertificateError, match="degree <= 2"):
        global_bound(net, time_limit_s=1)


@pytest.mark.slow
def test_case22loop_global_proved_equals_the_certified_optimum():
    """The ring's two optima (4538.80, 5929.14): SCIP proves the lower one (217 s here under load),
    from the flat start's IPOPT solution as its first incumbent."""
    net = load_case("22")
    _check(net, CASE22_GLOBAL, limit=2400, start=ACOPF(net).solve())
