"""A test plugin whose methods break the method contract, one way each (tests/test_contract.py):
installed for a test by :func:`tests.conftest.fake_install` under the distribution name
``acopfbench-broken`` 0.3.0."""

import sys
import time

import numpy as np

from acopfbench.learning.methods.base import Method, Prediction
from acopfbench.opf.start import Start, flat_start


class _Flat(Method):
    def starts(self, test):
        return [flat_start(self.ctx.acopf) for _ in range(len(test))]

    def predict(self, test):
        return Prediction(starts=self.starts(test), inference_time_s=0.0)


class WrongShape(_Flat):
    """Starts one entry short."""

    def predict(self, test):
        return Prediction(starts=[Start("short", s.x0[:-1]) for s in self.starts(test)], inference_time_s=0.0)


class TooFew(_Flat):
    """One start fewer than test loads."""

    def predict(self, test):
        return Prediction(starts=self.starts(test)[1:], inference_time_s=0.0)


class NaNStart(_Flat):
    """NaN in the third start's x0."""

    def predict(self, test):
        starts = self.starts(test)
        x0 = np.array(starts[2].x0, float)
        x0[3] = np.nan
        starts[2] = Start("nan", x0)
        return Prediction(starts=starts, inference_time_s=0.0)


class Raises(_Flat):
    """Raises in fit."""

    def fit(self, train):
        raise RuntimeError("boom in fit")


class CallsIpopt(_Flat):
    """Solves the test loads in predict."""

    def predict(self, test):
        for r in test.itertuples():
            self.ctx.acopf.solve(r.pd, r.qd)
        return super().predict(test)


class ReadsLabels(_Flat):
    """Reads the test labels in predict."""

    def predict(self, test):
        _ = test["vm"]
        return super().predict(test)


class WithParams(_Flat):
    """Declares its parameters (method.params is checked against them)."""

    param_defaults = {"k": 1}

    def fit(self, train):
        return {"k": float(self.params["k"])}


class Exits(_Flat):
    """Calls sys.exit in fit (as argparse or a library might): ``params.code`` (0 by default)."""

    param_defaults = {"code": 0}

    def fit(self, train):
        sys.exit(self.params["code"])


class Interrupts(_Flat):
    """Raises KeyboardInterrupt in predict, without any signal."""

    def predict(self, test):
        raise KeyboardInterrupt


class Sleeps(_Flat):
    """Sleeps ``params.fit_s`` in fit and ``params.predict_s`` in predict, in short naps (a
    Python-level hang when the time is large); ``params.swallow``: catches every exception while it
    sleeps (a method that retries whatever happens)."""

    param_defaults = {"fit_s": 0.0, "predict_s": 0.0, "swallow": False}

    def _sleep(self, seconds):
        t_end = time.monotonic() + float(seconds)
        while time.monotonic() < t_end:
            try:
                time.sleep(min(0.05, max(0.0, t_end - time.monotonic())))
            except Exception:
                if not self.params["swallow"]:
                    raise

    def fit(self, train):
        self._sleep(self.params["fit_s"])

    def predict(self, test):
        self._sleep(self.params["predict_s"])
        return super().predict(test)


class Hangs(Sleeps):
    """Hangs in fit (a Python-level hang: short sleeps for 60 s, far past any limit a test sets,
    so that a test of a limit that does not hold fails instead of waiting for ever)."""

    param_defaults = {"fit_s": 60.0, "predict_s": 0.0, "swallow": False}


ENTRY_POINTS = {"wrong_shape": "WrongShape", "too_few": "TooFew", "nan_start": "NaNStart", "raises": "Raises",
                "calls_ipopt": "CallsIpopt", "reads_labels": "ReadsLabels", "with_params": "WithParams",
                "exits": "Exits", "interrupts": "Interrupts", "sleeps": "Sleeps", "hangs": "Hangs"}
