"""acopfbench/opf/nlp.py: one reading of IPOPT's answer and one set of success statuses for every
problem (the SOC relaxation narrows it to full convergence: only that certifies a bound)."""

from __future__ import annotations

import numpy as np

from acopfbench.opf.acopf import ACOPF
from acopfbench.grid.cases import load_case
from acopfbench.opf.lagrangian import PartialLagrangian
from acopfbench.opf.nlp import IPOPT_SUCCESS_STATUSES, _casadi_name
from acopfbench.certify.relaxation import SOCRelaxation


class _Fake:
    def __init__(self, x, status, f):
        self.x, self.status, self.f = x, status, f

    def __call__(self, **kw):
        return {"x": self.x, "f": self.f, "lam_g": np.zeros(2), "lam_x": np.zeros(len(self.x))}

    def stats(self):
        return {"return_status": self.status, "iter_count": 7, "t_wall_total": 0.5}


def test_success_statuses():
    assert ACOPF.success_statuses == PartialLagrangian.success_statuses == IPOPT_SUCCESS_STATUSES
    assert SOCRelaxation.success_statuses == ("Solve_Succeeded",)


def test_run_reads_status_point_and_counts():
    m = ACOPF(load_case("22"))
    x = np.ones(m.nx)
    out = m.run(_Fake(x, "Solved_To_Acceptable_Level", 3.0))
    assert out.converged and out.finite and out.f == 3.0
    assert (out.iterations, out.solve_time_s, out.status) == (7, 0.5, "Solved_To_Acceptable_Level")
    x[2] = np.nan
    out = SOCRelaxation(load_case("22")).run(_Fake(x, "Solved_To_Acceptable_Level", 3.0))
    assert not out.converged and not out.finite


def test_solver_cached_per_option_set_and_named_validly():
    m = ACOPF(load_case("22"))
    assert m.solver() is m.solver({}) and m.solver({"max_iter": 3}) is not m.solver()
    assert _casadi_name("acopf_case 22-loop") == "acopf_case_22_loop" and _casadi_name("9x")[:4] == "nlp_"
