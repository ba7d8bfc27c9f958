"""CI regression of cost ratios: a reduced 22-bus sweep against the committed baseline.

The sweep is the ``experiment=ci`` settings (300 samples, both methods at local_frac 0 and 1), run
in-process through :func:`acopfbench.bench.experiment.run`.  Baseline: tests/regression_baseline.json
(regenerate with ``python tests/test_regression.py --update`` and commit the diff with a reason).
A regression is: Algorithm 1's cost ratio above baseline + tol or its global rate below baseline -
tol, or Baker's cost ratio moving by more than tol either way (its cost ratio is the paper's
measure of how much the local labels cost; a change means the baseline changed).

The tolerances (:data:`TOLERANCES`) are derived from the measured seed spread and the number of
test loads by ``benchmarks/seed_spread.py``, and quoted from ``benchmarks/RESULTS_seed_spread.md``
(its last table and JSON block); they supersede the ``tolerances`` the baseline file still holds
(that file is not changed).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

#: four in-process runs of 300 samples (about 45 s): in `make test-slow`, which `.ci/run` runs after `make test`
pytestmark = pytest.mark.slow

BASELINE = Path(__file__).with_name("regression_baseline.json")
CONF = Path(__file__).resolve().parent.parent / "conf"
POINTS = [("lagrangian", 0.0), ("lagrangian", 1.0), ("baker2020", 0.0), ("baker2020", 1.0)]
#: the baseline's Baker numbers were measured with the paper's output mapping (sigmoid onto the
#: variables' bounds); the default became ``labels`` later (fair on unbounded generators), so the
#: regression pins the mapping it measured
METHOD_OVERRIDES = {"baker2020": ["method.output_map=bounds"]}
#: benchmarks/RESULTS_seed_spread.md, "Tolerances of tests/test_regression.py" (applied column):
#: the largest over the key's points of 1.96 sqrt(2) x the SD at the CI's 30 test loads (the
#: paper grid's spread over 5 seeds split into model and test-load parts, and the CI points run
#: over 5 seeds), with floors GLOBAL_RTOL for a cost ratio and a binomial bound for a rate, and
#: never above the tolerance before the derivation (baseline file: 1e-3, 0.05, 0.01).
#: lagrangian_cost_ratio: derived 1e-4 (the GLOBAL_RTOL floor: every seed's spread is < 1e-12);
#: global_rate: derived 0.067 (no failure in 150 CI-size loads bounds the failure rate by 2 %,
#: at which 2 of 30 may fail), above 0.05, so 0.05 is kept; baker_cost_ratio: derived 0.0061.
TOLERANCES = {"lagrangian_cost_ratio": 1e-4, "global_rate": 0.05, "baker_cost_ratio": 0.0061}


def compose(method: str, local_frac: float, cache: Path):
    from hydra import compose as hcompose
    from hydra import initialize_config_dir

    from acopfbench.app.schema import register
    register()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return hcompose("config", overrides=[
            "experiment=ci", f"method={method}", f"local_frac={local_frac}", "tracking.enabled=false",
            f"data.cache_dir={cache}", "parallel.n_jobs=1", "progress=false",
            *METHOD_OVERRIDES.get(method, [])])


def run_point(method: str, local_frac: float, tmp: Path, cache: Path | None = None) -> dict:
    """One point of the sweep, run in ``tmp``; its dataset from ``cache`` (default ``tmp/datasets``)."""
    from acopfbench.bench.experiment import run
    cfg = compose(method, local_frac, cache or tmp / "datasets")
    return run(cfg, tmp / f"{method}-{local_frac}", progress=False)


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    """``sweep(method, local_frac)``: that point's metrics, each point run once per session (by
    whichever xdist worker asks first) on the session's shared 22-bus dataset."""
    from tests.conftest import once_per_session, shared_cache
    cache = shared_cache(tmp_path_factory)

    def point(method: str, local_frac: float) -> dict:
        return once_per_session(tmp_path_factory, f"regression-{method}@{local_frac}",
                                lambda d: run_point(method, local_frac, d, cache))
    return point


@pytest.mark.parametrize("method,local_frac", POINTS)
def test_cost_ratio_regression(sweep, method, local_frac):
    base = json.loads(BASELINE.read_text())
    key = f"{method}@{local_frac}"
    got, ref = sweep(method, local_frac), base["points"][key]
    tol = TOLERANCES
    if method == "lagrangian":
        assert got["cost_ratio_mean"] <= ref["cost_ratio_mean"] + tol["lagrangian_cost_ratio"], (key, got, ref)
        assert got["global_rate"] >= ref["global_rate"] - tol["global_rate"], (key, got, ref)
        assert got["convergence_rate"] >= ref["convergence_rate"] - tol["global_rate"], (key, got, ref)
    else:
        assert abs(got["cost_ratio_mean"] - ref["cost_ratio_mean"]) <= tol["baker_cost_ratio"], (key, got, ref)


def test_paper_claim_at_reduced_size(sweep):
    """The paper's 22-bus claim holds at this size: Algorithm 1 global with only local labels,
    while the baseline inherits the local cost (30.6 % above)."""
    assert sweep("lagrangian", 1.0)["cost_ratio_mean"] <= 1.001
    assert sweep("lagrangian", 1.0)["global_rate"] >= 0.95
    assert sweep("baker2020", 1.0)["cost_ratio_mean"] >= 1.2


if __name__ == "__main__" and "--update" in sys.argv:
    import tempfile
    with tempfile.TemporaryDirectory() as d:
        pts = {f"{m}@{lf}": run_point(m, lf, Path(d)) for m, lf in POINTS}
    keep = ("cost_ratio_mean", "cost_ratio_max", "global_rate", "convergence_rate", "pf_cost_ratio_mean")
    out = {"note": "reduced 22-bus sweep (conf/experiment/ci.yaml); regenerate with "
                   "`python tests/test_regression.py --update`",
           "tolerances": {"lagrangian_cost_ratio": 1e-3, "global_rate": 0.05, "baker_cost_ratio": 0.01},
           "points": {k: {q: v[q] for q in keep if q in v} for k, v in pts.items()}}
    BASELINE.write_text(json.dumps(out, indent=2, sort_keys=True) + "\n")
    print(json.dumps(out, indent=2))
