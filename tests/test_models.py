"""Tests of acopfbench/learning/models.py: the MLP regressor and its standardisation, on the CPU."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from acopfbench.learning.models import MLPRegressor, Standardizer, TrainConfig, mlp


def smooth_data(n, seed):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1, 1, (n, 2))
    y = np.c_[np.sin(np.pi * x[:, 0]) * np.cos(x[:, 1]), x[:, 0] ** 2 + 0.5 * x[:, 1]]
    return x, y


def small_cfg(**kw):
    base = dict(hidden=(32, 32), max_epochs=40, patience=40, lr=3e-3, batch_size=32, device="cpu", seed=0)
    return TrainConfig(**{**base, **kw})


@pytest.mark.slow  # a test of about 5 s: in make test-slow, so that make test stays under 3 min
def test_fits_a_smooth_function():
    x, y = smooth_data(400, 0)
    model = MLPRegressor(small_cfg(hidden=(64, 64), max_epochs=300, patience=60))
    h = model.fit(x, y)
    assert h.val_loss[h.best_epoch] < 5e-3  # standardised units: < 0.5 % of the variance
    assert h.val_loss[h.best_epoch] < 0.05 * h.val_loss[0]
    assert h.best_epoch > 0 and len(h.train_loss) == len(h.val_loss)
    xt, yt = smooth_data(200, 1)
    rmse = np.sqrt(np.mean((model.predict(xt) - yt) ** 2, axis=0))
    assert np.all(rmse < 0.1 * yt.std(axis=0))


def test_early_stopping_restores_the_best_epoch():
    x, y = smooth_data(200, 0)
    model = MLPRegressor(small_cfg(max_epochs=200, patience=3, lr=3e-2))
    h = model.fit(x, y)
    assert len(h.val_loss) < 200  # stopped early
    assert len(h.val_loss) - 1 - h.best_epoch == 3
    # the restored weights are those of the best epoch: their validation loss is the best one
    n_val = int(round(model.cfg.val_frac * len(x)))
    val = np.random.default_rng(model.cfg.seed).permutation(len(x))[:n_val]
    z = (model.predict(x[val]) - model.ys.mean) / model.ys.scale
    yz = model.ys(y[val])
    assert np.mean((z - yz) ** 2) == pytest.approx(h.val_loss[h.best_epoch], rel=1e-4)


def test_reproducible_with_the_same_seed_on_cpu():
    x, y = smooth_data(150, 0)
    xt, _ = smooth_data(50, 1)
    a = MLPRegressor(small_cfg(seed=7))
    a.fit(x, y)
    b = MLPRegressor(small_cfg(seed=7))
    b.fit(x, y)
    np.testing.assert_array_equal(a.predict(xt), b.predict(xt))
    assert a.history.train_loss == b.history.train_loss
    c = MLPRegressor(small_cfg(seed=8))
    c.fit(x, y)
    assert not np.array_equal(a.predict(xt), c.predict(xt))  # the seed matters


def test_refit_starts_a_fresh_history():
    """A second fit() trains a new network; its History must describe that training only
    (otherwise ``val_loss[best_epoch]``, as the methods read it, points into the first one)."""
    x, y = smooth_data(100, 0)
    model = MLPRegressor(small_cfg(max_epochs=5, patience=100))
    first = model.fit(x, y)
    n_first = len(first.train_loss)
    second = model.fit(x, y)
    assert len(second.train_loss) == len(second.val_loss) == 5 == n_first
    assert second.val_loss[second.best_epoch] == min(second.val_loss)


def test_standardizer_constant_columns_get_unit_scale():
    x = np.c_[np.linspace(0, 1, 10), np.full(10, 3.0), np.full(10, 1e6), np.zeros(10)]
    s = Standardizer(x)
    np.testing.assert_array_equal(s.scale[1:], 1.0)
    z = s(x)
    assert np.all(np.isfinite(z))
    np.testing.assert_allclose(z[:, 1:], 0.0, atol=1e-9)
    np.testing.assert_allclose(z[:, 0].std(), 1.0)
    np.testing.assert_allclose(s.inverse(z), x, rtol=1e-12)


def test_constant_input_and_output_columns():
    rng = np.random.default_rng(0)
    x = np.c_[rng.uniform(-1, 1, 120), np.full(120, 2.5)]  # a load that never varies
    y = np.c_[3 * x[:, 0], np.full(120, -4.0)]  # a target that never varies
    model = MLPRegressor(small_cfg(max_epochs=80))
    model.fit(x, y)
    p = model.predict(x)
    assert np.all(np.isfinite(p))
    np.testing.assert_allclose(p[:, 1], -4.0, atol=0.05)
    assert np.corrcoef(p[:, 0], y[:, 0])[0, 1] > 0.99


def test_sigmoid_output_stays_within_bounds():
    rng = np.random.default_rng(0)
    x = rng.uniform(-1, 1, (150, 3))
    lo, hi = np.array([0.0, -1.0, 2.0]), np.array([1.0, 1.0, 2.0])  # the last output has no range
    y = np.c_[0.5 + 0.4 * x[:, 0], 0.9 * np.tanh(x[:, 1]), np.full(150, 2.0)]
    model = MLPRegressor(small_cfg(activation="sigmoid", output="sigmoid", max_epochs=60), y_lo=lo, y_hi=hi)
    model.fit(x, y)
    xt = np.r_[x, 100 * rng.normal(size=(200, 3))]  # far outside the training inputs
    p = model.predict(xt)
    assert np.all(p >= lo - 1e-12) and np.all(p <= hi + 1e-12)
    np.testing.assert_allclose(p[:, 2], 2.0)


def test_sigmoid_output_needs_bounds():
    x, y = smooth_data(50, 0)
    with pytest.raises(ValueError, match="y_lo"):
        MLPRegressor(small_cfg(output="sigmoid")).fit(x, y)


@pytest.mark.parametrize("where, bad", [("x", np.nan), ("y", np.nan), ("x", np.inf), ("y", -np.inf)])
def test_nan_or_inf_training_data_raise(where, bad):
    x, y = smooth_data(50, 0)
    (x if where == "x" else y)[3, 1] = bad
    with pytest.raises(ValueError, match="NaN or inf"):
        MLPRegressor(small_cfg()).fit(x, y)


def test_shape_errors_and_untrained_predict():
    x, y = smooth_data(50, 0)
    with pytest.raises(ValueError, match="equal rows"):
        MLPRegressor(small_cfg()).fit(x, y[:-1])
    with pytest.raises(RuntimeError, match="not trained"):
        MLPRegressor(small_cfg()).predict(x)


def test_mlp_architecture():
    net = mlp(4, 3, (8, 6), "relu", "linear")
    linears = [m for m in net if isinstance(m, torch.nn.Linear)]
    assert [(m.in_features, m.out_features) for m in linears] == [(4, 8), (8, 6), (6, 3)]
    assert isinstance(mlp(4, 3, (8,), "sigmoid", "sigmoid")[-1], torch.nn.Sigmoid)
    with pytest.raises(ValueError, match="activation"):
        mlp(4, 3, (8,), "gelu", "linear")
    with pytest.raises(ValueError, match="output"):
        mlp(4, 3, (8,), "relu", "softmax")
