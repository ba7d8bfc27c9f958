"""Tests of acopfbench/reporting/claims.py: the verdicts read the intervals, a missing point is said so."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from acopfbench.reporting.claims import CLAIMS, Claim, claim_lines, claims_section, verdict


def _pts(method, vals, lo=None, hi=None, n=5, case="case22loop"):
    lfs = [0.0, 0.25, 0.5, 0.75, 1.0][:len(vals)]
    d = {"case": case, "method": method, "local_frac": lfs, "n_seeds": n, "m": vals}
    if lo is not None:
        d.update(m_lo=lo, m_hi=hi)
    return pd.DataFrame(d)


GLOBAL = Claim("g", "case22loop", "lagrangian", "m", None, "global")
RISES = Claim("r", "case22loop", "baker2020", "m", None, "rises")


def test_global_verdict_reads_the_lower_interval_end():
    ok = _pts("lagrangian", [1.0, 0.999], lo=[1.0, 0.995], hi=[1.0, 1.0])
    assert verdict(ok, GLOBAL).startswith("**holds**")
    low = _pts("lagrangian", [1.0, 0.995], lo=[1.0, 0.985], hi=[1.0, 1.0])  # mean above 0.99, interval not
    v = verdict(low, GLOBAL)
    assert v.startswith("**does not hold**") and "0.985" in v and "0.25" in v
    one = _pts("lagrangian", [1.0, 0.995], n=1)  # one seed: its value
    assert verdict(one, GLOBAL).startswith("**holds**") and "lowest value 0.995" in verdict(one, GLOBAL)


def test_rises_verdict_and_overlap():
    up = _pts("baker2020", [1.0, 1.1, 1.2], lo=[0.99, 1.09, 1.11], hi=[1.01, 1.12, 1.3])
    v = verdict(up, RISES)
    assert v.startswith("**holds**") and "1 of 2 neighbouring intervals disjoint" in v
    down = _pts("baker2020", [1.0, 1.2, 1.1], n=1)
    assert verdict(down, RISES).startswith("**does not hold**") and "no intervals (one seed)" in verdict(down, RISES)
    assert verdict(_pts("baker2020", [1.0]), RISES) == "one local fraction only: no trend"


def test_a_claim_without_its_point_says_so():
    line = claim_lines(_pts("lagrangian", [1.0]), Claim("x", "case118mod", "lagrangian", "m", (0.0,), "quote"))[0]
    assert "not in this selection" in line and "at local fraction 0" in line


def test_section_lists_every_claim_with_its_interval():
    pts = _pts("lagrangian", [1.0, 1.0], lo=[0.99, 0.995], hi=[1.0, 1.0]).rename(
        columns={"m": "global_rate", "m_lo": "global_rate_lo", "m_hi": "global_rate_hi"})
    lines = claims_section(pts, 0.95)
    assert len([x for x in lines if x.startswith("- **")]) == len(CLAIMS)
    first = next(x for x in lines if "22-bus: Algorithm 1 at the global" in x)
    assert "1.000 [0.990, 1.000] (n=5)" in first and "**holds**" in first


def test_unknown_verdict_is_refused():
    with pytest.raises(ValueError, match="unknown verdict"):
        verdict(_pts("lagrangian", [1.0]), Claim("x", "case22loop", "lagrangian", "m", None, "maybe"))
    assert np.isfinite(_pts("lagrangian", [1.0]).m).all()
