"""Single outages (acopfbench.grid.outage) and the ACOPF that takes them as parameters: a bridge is never
eligible, the generator rule keeps the reference bus supplied and the load covered, and the ACOPF
with a status at 0 is the ACOPF of the network with that element switched off in its case."""

from __future__ import annotations

import numpy as np
import pytest

from acopfbench.grid import matpower as mp
from acopfbench.grid.cases import load_case
from acopfbench.grid.network import read_network
from acopfbench.grid.outage import Outage, eligible_branches, eligible_generators, islands, without
from acopfbench.opf.acopf import ACOPF

#: Four buses: a triangle 1-2-3 with a second line 1-2 in parallel, and bus 4 hanging off bus 3 by
#: one line (a bridge); G1 (150 MW) and G2 (10 MW) at the reference bus 1, G3 (20 MW) at bus 4;
#: 120 MW of load at bus 3.
TINY = """function mpc = tiny4
mpc.version = '2';
mpc.baseMVA = 100;
mpc.bus = [
	1	3	0	0	0	0	1	1	0	100	1	1.1	0.9;
	2	1	0	0	0	0	1	1	0	100	1	1.1	0.9;
	3	1	120	20	0	0	1	1	0	100	1	1.1	0.9;
	4	2	0	0	0	0	1	1	0	100	1	1.1	0.9;
];
mpc.gen = [
	1	50	0	100	-100	1	100	1	150	0;
	1	5	0	100	-100	1	100	1	10	0;
	4	10	0	100	-100	1	100	1	20	0;
];
mpc.branch = [
	1	2	0.01	0.1	0	0	0	0	0	0	1	-360	360;
	1	2	0.01	0.1	0	0	0	0	0	0	1	-360	360;
	2	3	0.01	0.1	0	0	0	0	0	0	1	-360	360;
	3	1	0.01	0.1	0	0	0	0	0	0	1	-360	360;
	3	4	0.01	0.1	0	0	0	0	0	0	1	-360	360;
];
mpc.gencost = [
	2	0	0	3	0.01	20	5;
	2	0	0	3	0.01	30	5;
	2	0	0	3	0.01	10	5;
];
"""


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    p = tmp_path_factory.mktemp("tiny") / "tiny4.m"
    p.write_text(TINY)
    return read_network(p)


@pytest.fixture(scope="module")
def net22():
    return load_case("22")


def test_a_bridge_is_never_eligible_and_a_parallel_line_is(tiny):
    assert tiny.n_branch == 5 and islands(tiny.n_bus, tiny.f_bus, tiny.t_bus) == 1
    assert eligible_branches(tiny).tolist() == [0, 1, 2, 3]  # 3-4 (index 4) is the bridge
    assert islands(tiny.n_bus, tiny.f_bus, tiny.t_bus, skip=4) == 2
    assert islands(tiny.n_bus, tiny.f_bus, tiny.t_bus, skip=0) == 1  # one of the two parallel lines


def test_eligible_branches_keep_every_network_connected():
    """case39's generator transformers are bridges (bus 30 hangs off bus 2 alone): never eligible;
    every eligible branch's outage leaves one island, every other's two."""
    net = load_case("39")
    ok = set(eligible_branches(net).tolist())
    assert 0 < len(ok) < net.n_branch
    for line in range(net.n_branch):
        assert (islands(net.n_bus, net.f_bus, net.t_bus, skip=line) == 1) == (line in ok), line
    bus30 = int(net.ext2int(30)[0])
    assert not any((net.f_bus[line] == bus30 or net.t_bus[line] == bus30) for line in ok)


def test_eligible_generators_keep_the_reference_supplied_and_the_load_covered(tiny, net22):
    # G1 out leaves 30 MW for 120 MW of load; G2 out leaves G1 at the reference bus; G3 out is fine
    assert eligible_generators(tiny).tolist() == [1, 2]
    # the 22-bus ring's reference bus has one generator (gen 0): never out; every other may be
    assert eligible_generators(net22).tolist() == list(range(1, net22.n_gen))


def test_without_switches_the_element_off_in_the_case(tiny):
    br = without(tiny, Outage(branch=2))
    assert br.n_branch == 4 and br.name == "tiny4-br2"
    assert br.case.branch[tiny.branch_rows[2], mp.BR_STATUS] == 0 and tiny.case.branch[2, mp.BR_STATUS] == 1
    gen = without(tiny, Outage(gen=1))
    assert gen.n_gen == 2 and gen.gen_rows.tolist() == [0, 2]
    assert without(tiny, Outage()) is tiny
    with pytest.raises(ValueError, match="names no element"):
        without(tiny, Outage(branch=7))


@pytest.mark.parametrize("outage", [Outage(branch=3), Outage(branch=11), Outage(gen=4), Outage(branch=5, gen=7)])
def test_statuses_as_parameters_are_the_network_without_the_element(net22, outage):
    """One NLP, statuses as parameters: the same optimum (1e-9) and generation as the ACOPF built on
    the network without the element; the point is feasible under the outage (with a line out, not on
    the intact network)."""
    nlp = ACOPF(net22, outages=True)
    res = nlp.solve(outage=outage)
    ref = ACOPF(without(net22, outage)).solve()
    assert res.success and ref.success
    assert res.objective == pytest.approx(ref.objective, rel=1e-9)
    keep = np.arange(net22.n_gen) != outage.gen
    np.testing.assert_allclose(res.pg[keep], ref.pg, atol=1e-6)
    if outage.gen >= 0:
        assert res.pg[outage.gen] == 0 and res.qg[outage.gen] == 0
    assert res.max_violation < 1e-6
    if outage.branch >= 0:  # a point with a line out breaks the intact network's balance at its ends
        assert nlp.violation(res.x, res.pd, res.qd) > 1e-3


def test_the_intact_statuses_are_the_plain_acopf(net22):
    plain, param = ACOPF(net22), ACOPF(net22, outages=True)
    a, b = plain.solve(), param.solve(outage=Outage())
    assert a.objective == pytest.approx(b.objective, rel=1e-12) and a.iterations == b.iterations
    assert plain.solve(outage=Outage()).objective == a.objective  # an empty outage is no outage
    with pytest.raises(ValueError, match="without outage parameters"):
        plain.solve(outage=Outage(branch=0))
