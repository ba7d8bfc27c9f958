"""The dataset spec's cache keys: pinned, so that a refactor cannot silently orphan existing caches.

The keys below are those of the 22-bus default spec measured before the dataset module was split
(issue 9).  A deliberate change of a dataset's content (schema, solver options, relaxation version,
package version, ...) changes them, and then this test is updated with the change.
"""

from __future__ import annotations

import json

import pytest

from acopfbench.grid.cases import load_case
from acopfbench.data.spec import DatasetSpec
from acopfbench.certify.relaxation import RELAXATION_VERSION
from acopfbench.discovery.settings import DiscoverySettings
from acopfbench.core.errors import ConfigError


@pytest.fixture(scope="module")
def net22():
    return load_case("22")


def test_default_22_bus_keys_unchanged(net22):
    # pinned since the datasets' discovery became the escalated one (every discovery setting in the
    # key; before: 61d03cd8b9ca4886 legacy, 94363c7c03cb077d soc, 24d2d3c5d9f1b659 none); the legacy
    # IPOPT SOC bound (data.certificate=true), the default rigorous SOC and no certificate each have their own
    legacy = DatasetSpec(net22, certificate=True)
    assert legacy.key() == "fb87cb60e1adef92"
    assert legacy.variant_key("faithful") == "342ae7a46ddb"
    spec = DatasetSpec(net22)
    assert spec.certificate == "soc"
    assert spec.key() == "04d2e243f52342d2"
    assert spec.variant_key("faithful") == "738ffbfed35a"
    plain = DatasetSpec(net22, certificate=False)
    assert plain.key() == "d33fd6b0ef609c61"
    assert plain.variant_key("faithful") == "0a800d4e46df"
    # the base search alone (data.discovery.escalate_below=-1): the keys the datasets had before
    base = {"discovery": DiscoverySettings(escalate_below=-1).as_dict()}
    assert DatasetSpec(net22, certificate=True, **base).key() == "61d03cd8b9ca4886"
    assert DatasetSpec(net22, **base).key() == "94363c7c03cb077d"
    assert DatasetSpec(net22, **base).variant_key("faithful") == "6658e7535670"
    assert DatasetSpec(net22, certificate=False, **base).key() == "24d2d3c5d9f1b659"


def test_content_names_relaxation_version_and_discovery_defaults(net22):
    content = DatasetSpec(net22).content()
    assert content["relaxation"]["version"] == RELAXATION_VERSION == 1
    assert content["discovery"]["escalate_below"] == 0.8 and content["discovery"]["n_walk"] == 120
    assert json.dumps(content["discovery"], sort_keys=True) == json.dumps(DiscoverySettings().as_dict(), sort_keys=True)
    assert DatasetSpec(net22, certificate=False).content()["relaxation"] is None


def test_discovery_settings_from_dict():
    s = DiscoverySettings.from_dict({"seed": 3, "windings": (1, 2)})
    assert (s.seed, s.n_gaussian, s.windings) == (3, 20, [1, 2])
    assert s.kwargs()["windings"] == (1, 2)
    with pytest.raises(ConfigError, match=r"data\.discovery\.n_gausian: unknown discovery setting; valid: seed"):
        DiscoverySettings.from_dict({"n_gausian": 4})


def test_paper_experiment_keeps_the_base_search_and_its_keys():
    """``experiment=paper`` pins the base search, so its runs find the datasets (keys) its committed
    reports were made on; a plain run gets the escalated default.  Keys as a run resolves its spec."""
    from acopfbench.bench.run_data import dataset_spec
    from tests.test_schema import compose_cfg
    paper = compose_cfg(["experiment=paper", "case=22", "method=lagrangian", "local_frac=0.0"])
    plain = compose_cfg(["case=22"])
    assert paper.data.discovery.escalate_below < 0 <= plain.data.discovery.escalate_below
    net = load_case("22")
    assert dataset_spec(paper, net).key() == "94363c7c03cb077d"  # the 22-bus default's key before the change
    assert dataset_spec(plain, net).key() == "04d2e243f52342d2"
