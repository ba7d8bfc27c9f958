"""Load samplers (acopfbench.data.samplers): each draws what its definition says, sample k depends on
(seed, k) alone, the paper's sampler is today's draw bit for bit, bad parameters are refused naming
the key."""

from __future__ import annotations

import numpy as np
import pytest

from acopfbench.core.errors import ConfigError
from acopfbench.data.samplers import SAMPLERS, example_profile, make_sampler, read_profile

N_BUS = 30
PD0 = np.linspace(0.5, 2.0, N_BUS)
QD0 = np.linspace(0.1, 0.4, N_BUS)


def _draw(cfg, idx=range(400), seed=3):
    return make_sampler(cfg).draw(PD0, QD0, idx, seed)


def test_uniform_per_bus_is_the_paper_draw():
    """The default sampler's draws are those of the rng the cache keys were made with."""
    pd, qd = _draw({"name": "uniform_per_bus", "variation": 0.01}, idx=[0, 7, 123], seed=5)
    for r, k in enumerate([0, 7, 123]):
        f = np.random.default_rng([5, k]).uniform(0.99, 1.01, N_BUS)
        assert np.array_equal(pd[r], PD0 * f) and np.array_equal(qd[r], QD0 * f)
    assert make_sampler({"variation": 0.01}).content(5) == {"kind": "uniform_per_bus", "variation": 0.01, "seed": 5}


@pytest.mark.parametrize("cfg", [
    {"name": "uniform_per_bus", "variation": 0.2},
    {"name": "glocal", "l": 0.8, "u": 1.2, "sigma": 0.15},
    {"name": "glocal", "l": 0.8, "u": 1.2, "sigma": 0.1, "noise": "uniform"},
    {"name": "per_load_uniform", "l": 0.8, "u": 1.2, "q": "own"},
    {"name": "profile", "file": str(example_profile()), "l": 0.7, "u": 1.1, "sigma": 0.02},
])
def test_sample_k_depends_on_seed_and_k_alone(cfg):
    whole = _draw(cfg, idx=range(50))
    part = _draw(cfg, idx=[49, 3, 17])
    for a, b in zip(whole, part):
        np.testing.assert_array_equal(a[[49, 3, 17]], b)
    assert not np.array_equal(_draw(cfg, idx=[0], seed=4)[0], _draw(cfg, idx=[0], seed=3)[0])


def test_glocal_total_load_spans_the_global_range():
    pd, qd = _draw({"name": "glocal", "l": 0.8, "u": 1.2, "sigma": 0.15}, idx=range(2000))
    total = pd.sum(1) / PD0.sum()
    assert 0.70 < total.min() < 0.82 and 1.18 < total.max() < 1.30
    assert (total.max() - total.min()) / np.median(total) > 0.25
    assert np.allclose(pd / PD0, qd / QD0)  # power factor kept
    eta = (pd / PD0) / total[:, None]  # ~ the per-bus factor: mean 1 (LogNormal(-s^2/2, s))
    assert abs(np.mean(pd / PD0) - 1.0) < 0.01 and 0.12 < np.std(np.log(eta)) < 0.18


def test_per_load_uniform_bounds_and_own_q():
    pd, qd = _draw({"name": "per_load_uniform", "l": 0.9, "u": 1.3, "q": "own"})
    fp, fq = pd / PD0, qd / QD0
    assert fp.min() >= 0.9 and fp.max() <= 1.3 and fq.min() >= 0.9 and fq.max() <= 1.3
    assert not np.allclose(fp, fq)
    pd, qd = _draw({"name": "per_load_uniform", "l": 0.9, "u": 1.3})
    assert np.allclose(pd / PD0, qd / QD0)


def test_profile_is_min_max_scaled_and_cycled(tmp_path):
    f = tmp_path / "p.csv"
    f.write_text("mw\n10\n20\n30\n")
    pd, _ = _draw({"name": "profile", "file": str(f), "l": 0.5, "u": 1.5, "sigma": 0.0}, idx=range(6))
    np.testing.assert_allclose(pd / PD0, np.repeat([[0.5], [1.0], [1.5], [0.5], [1.0], [1.5]], N_BUS, 1))
    s = make_sampler({"name": "profile", "file": str(f), "u": "max_feasible", "r": 0.4, "u_star": 2.0, "sigma": 0})
    assert s.bounds() == (pytest.approx(1.2), 2.0) and s.content(0)["u_star"] == 2.0
    assert len(read_profile(example_profile())) >= 24


@pytest.mark.parametrize("cfg, message", [
    ({"name": "glocal", "l": 1.3, "u": 1.2}, r"data\.sampler\.l=1\.3 is above data\.sampler\.u=1\.2"),
    ({"name": "glocal", "sigma": -0.1}, r"data\.sampler\.sigma=-0\.1: expected a number >= 0"),
    ({"name": "glocal", "noise": "gauss"}, r"data\.sampler\.noise='gauss'"),
    ({"name": "glocal", "sigmaa": 0.1}, r"data\.sampler\.sigmaa: not a parameter of the glocal sampler \(did you mean sigma\?\)"),
    ({"name": "glocl"}, r"data\.sampler\.name='glocl': no such load sampler \(did you mean glocal\?\)"),
    ({"name": "uniform_per_bus", "variation": 1.0}, r"data\.sampler\.variation=1\.0: expected a number < 1"),
    ({"name": "per_load_uniform", "l": "a"}, r"data\.sampler\.l='a': expected a finite number"),
    ({"name": "profile", "file": "/nonexistent.csv"}, r"data\.sampler\.file='/nonexistent\.csv': no such file"),
    ({"name": "profile", "file": str(example_profile()), "u": "max"}, r"data\.sampler\.u='max'"),
])
def test_bad_parameters_name_the_key(cfg, message):
    with pytest.raises(ConfigError, match=message):
        make_sampler(cfg)


@pytest.mark.parametrize("text, message", [
    ("", "empty"), ("mw\n", "empty"), ("mw\n1\nabc\n", "row 2 of column 'mw' is 'abc'"),
    ("a,b\n1,2\n", "2 columns"),
])
def test_bad_profiles_name_the_file(tmp_path, text, message):
    f = tmp_path / "p.csv"
    f.write_text(text)
    with pytest.raises(ConfigError, match=message):
        make_sampler({"name": "profile", "file": str(f)})


def test_every_sampler_has_a_sentence_and_a_content():
    for name, cls in SAMPLERS.items():
        extra = {"file": str(example_profile())} if name == "profile" else {}
        s = make_sampler({"name": name, **extra})
        assert s.content(0)["kind"] == name and len(s.sentence()) > 40


def test_a_spec_draws_with_its_sampler_and_keys_it():
    from acopfbench.data.spec import DatasetSpec
    from acopfbench.grid.cases import load_case
    net = load_case("22")
    plain = DatasetSpec(net, variation=0.01)
    same = DatasetSpec(net, sampler=make_sampler({"name": "uniform_per_bus", "variation": 0.01}))
    wide = DatasetSpec(net, sampler=make_sampler({"name": "glocal", "l": 0.8, "u": 1.2, "sigma": 0.15}))
    assert same.key() == plain.key() and same.sampler is None  # the paper's sampler keeps today's key
    assert wide.key() != plain.key() and wide.content()["sampler"]["kind"] == "glocal"
    np.testing.assert_array_equal(plain.loads([3])[0], same.loads([3])[0])
    pd_w, _ = wide.loads(range(200))
    total = pd_w.sum(1) / net.pd.sum()
    assert (total.max() - total.min()) / np.median(total) > 0.25


def test_max_feasible_scaling_brackets_the_solver_loadability():
    """WB2 solves at 1.2x its load and not at 1.3x (acopfbench-solve --modify '[{load: ...}]'): u*
    lies between, the first failing trial within the tolerance above it; a profile sampler with
    u: max_feasible gets it and scales into [(1 - r) u*, u*]."""
    from acopfbench.data.loadability import max_feasible_scaling, resolve
    from tests.conftest import shared_network
    net = shared_network("bukhsh/WB2.m")
    u, info = max_feasible_scaling(net, tol=1e-3)
    assert 1.2 <= u < 1.3 and info["first_failure"] - u <= 1e-3 * u + 1e-12
    s, meta = resolve(make_sampler({"name": "profile", "u": "max_feasible", "r": 0.4, "sigma": 0}), net)
    assert s.u_star == meta["u_star"] == u and s.bounds() == (pytest.approx(0.6 * u), u)
    pd, _ = s.draw(net.pd, net.qd, range(96), 0)
    f = pd.sum(1) / net.pd.sum()
    assert f.max() == pytest.approx(u) and f.min() == pytest.approx(0.6 * u)


def test_max_feasible_is_kept_per_network(tmp_path, monkeypatch):
    """u* is solved once per network and cache folder: a second resolve reads it back."""
    import acopfbench.data.loadability as samplers
    from tests.conftest import shared_network
    net = shared_network("bukhsh/WB2.m")
    s = make_sampler({"name": "profile", "u": "max_feasible"})
    first, _ = samplers.resolve(s, net, cache_dir=tmp_path)
    monkeypatch.setattr(samplers, "max_feasible_scaling", lambda *a, **k: (_ for _ in ()).throw(AssertionError("solved again")))
    again, info = samplers.resolve(s, net, cache_dir=tmp_path)
    assert again.u_star == first.u_star == info["u_star"] and len(list((tmp_path / "max_feasible").glob("*.json"))) == 1


def test_another_setting_names_its_own_key():
    """``data.test_sampler`` (the test loads' sampler) is checked by the same classes, each refusal
    naming its own key."""
    with pytest.raises(ConfigError, match=r"^data\.test_sampler\.l=1\.3 is above data\.test_sampler\.u=1\.2"):
        make_sampler({"name": "glocal", "l": 1.3, "u": 1.2}, key="data.test_sampler")
    with pytest.raises(ConfigError, match=r"^data\.test_sampler\.file='/nonexistent\.csv': no such file"):
        make_sampler({"name": "profile", "file": "/nonexistent.csv"}, key="data.test_sampler")
