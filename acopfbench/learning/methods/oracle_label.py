"""The oracle from the stored labels: each test load started at its own global label's full state.

The same speed limit as ``oracle`` (:class:`acopfbench.learning.methods.baselines.OracleStart`), without its
re-solve of every test load: the labels keep the full primal point and both multiplier vectors
(:mod:`acopfbench.data.state`), solved to IPOPT's tolerance at this very load, so they are the exact
point.  ``dual: true`` (default): primal-dual start with the warm-start options
(:data:`acopfbench.opf.start.WARM_START_OPTIONS`); ``dual: false``: the primal point with the
near-optimum options (:data:`acopfbench.opf.start.NEAR_START_OPTIONS`).  Not timed (an oracle is free).
"""

from __future__ import annotations

import pandas as pd

from acopfbench.core import checks
from acopfbench.opf.start import NEAR_START_OPTIONS, WARM_START_OPTIONS, Start
from acopfbench.data.state import stack_state
from acopfbench.learning.methods.base import Method, Prediction


class LabelOracle(Method):
    name = "oracle_label"
    oracle = True  # reads the test labels
    topology_agnostic = True  # each load's own stored solution (under its own outage, where the topology varies)
    param_defaults = {"dual": True}
    param_checks = {"dual": checks.boolean}

    def predict(self, test: pd.DataFrame) -> Prediction:
        nlp = self.ctx.acopf
        nx, ng = nlp.nx, nlp.ng_constraints
        y = stack_state(test, nx, ng, "test set")
        dual = bool(self.params["dual"])
        starts = []
        for row in y:
            if dual:
                starts.append(Start("oracle_label", row[:nx], lam_g0=row[nx:nx + ng], lam_x0=row[nx + ng:],
                                    options=dict(WARM_START_OPTIONS)))
            else:
                starts.append(Start("oracle_label_primal", row[:nx], options=dict(NEAR_START_OPTIONS)))
        return Prediction(starts=starts, inference_time_s=0.0)
