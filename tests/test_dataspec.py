"""The dataset spec's cache keys: pinned, so that a refactor cannot silently orphan existing caches.

The keys below are those of the 22-bus default spec measured before the dataset module was split
(issue 9).  A deliberate change of a dataset's content (schema, solver options, relaxation version,
package version, ...) changes them, and then this test is updated with the change.
"""

from __future__ import annotations

import json

import pytest

from acopfbench.grid.cases import load_case
from acopfbench.data.spec import RELAXATION_VERSION, DatasetSpec
from acopfbench.discovery.search import DiscoverySettings
from acopfbench.core.errors import ConfigError


@pytest.fixture(scope="module")
def net22():
    return load_case("22")


def test_default_22_bus_keys_unchanged(net22):
    # the datasets made before the rigorous certificate (data.certificate=true, the legacy IPOPT SOC
    # bound) keep their keys; the default (rigorous SOC, issue 11) has its own, pinned here
    legacy = DatasetSpec(net22, certificate=True)
    assert legacy.key() == "61d03cd8b9ca4886"
    assert legacy.variant_key("faithful") == "725fe090fe11"
    spec = DatasetSpec(net22)
    assert spec.certificate == "soc"
    assert spec.key() == "94363c7c03cb077d"
    assert spec.variant_key("faithful") == "6658e7535670"
    plain = DatasetSpec(net22, certificate=False)
    assert plain.key() == "24d2d3c5d9f1b659"
    assert plain.variant_key("faithful") == "40db13044f04"


def test_content_names_relaxation_version_and_discovery_defaults(net22):
    content = DatasetSpec(net22).content()
    assert content["relaxation"]["version"] == RELAXATION_VERSION == 1
    assert content["discovery"] == {"seed": 0, "n_gaussian": 20, "n_uniform": 20, "windings": [1], "n_pairs": 0}
    assert json.dumps(content["discovery"], sort_keys=True) == json.dumps(DiscoverySettings().as_dict(), sort_keys=True)
    assert DatasetSpec(net22, certificate=False).content()["relaxation"] is None


def test_discovery_settings_from_dict():
    s = DiscoverySettings.from_dict({"seed": 3, "windings": (1, 2)})
    assert (s.seed, s.n_gaussian, s.windings) == (3, 20, [1, 2])
    assert s.kwargs()["windings"] == (1, 2)
    with pytest.raises(ConfigError, match=r"data\.discovery\.n_gausian: unknown discovery setting; valid: seed"):
        DiscoverySettings.from_dict({"n_gausian": 4})
