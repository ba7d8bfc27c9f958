"""Label-free training of a load -> ACOPF-point network on the ACOPF itself (no solver labels).

The self-supervised primal-dual learning of Park and Van Hentenryck (AAAI 2023), on the ACOPF of
eq. (1): a primal network maps the load ``(pd, qd)`` to a point ``x = (va, vm, pg, qg)`` (:class:`PointMap`:
``vm`` within its bounds by construction, the rest linear, reference angles fixed); the AC equations
and limits are the constraints
of an augmented Lagrangian

    L_rho(x; lam, mu) = f(pg) / f0 + lam' h(x) + rho/2 |h(x)|^2 + mu' g+(x) + rho/2 |g+(x)|^2

with ``h = (gp, gq)`` the power-balance residuals (eq. 1b-1c, p.u.), ``g+`` the excess of the
thermal rows (eq. 1i, ``|S|^2 / rate_a^2 - 1``), of the angle-difference limits (rad) and of the
generators' bounds (p.u.), each clipped at 0, ``f0`` the cost of a load-proportional dispatch
(:func:`share_dispatch`: the cost's scale).  The expressions are
those of the ACOPF (:class:`acopfbench.opf.formulation.ACModel`, torch twin).

* ``loss="primal_dual"`` (PDL): a dual network maps the load to ``(lam, mu)``.  Each of ``rounds``
  outer rounds trains the primal network on ``L_rho`` with the dual network fixed, then the dual
  network on the first-order update ``lam + rho h(x)``, ``max(0, mu + rho g+(x))`` at the primal
  network's points; ``rho`` is multiplied by ``rho_growth`` (up to ``rho_max``) after a round whose
  largest violation did not fall below ``tau`` times the last one's, and the primal network's
  learning rate by ``lr_decay`` after every round.
* ``loss="penalty"``: no dual network (``lam = mu = 0``): the quadratic penalty alone, ``rho``
  grown the same way.

Nothing here reads a label: the only data are the loads.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np
import torch

from acopfbench.learning.models import History, Standardizer, mlp, resolve_device
from acopfbench.learning.train_config import LOSSES, SelfSupervisedConfig, TrainConfig
from acopfbench.core.progress import emit_metrics

log = logging.getLogger(__name__)


def share_dispatch(net) -> np.ndarray:
    """A label-free dispatch scale: the nominal total load (real part) shared among the generators
    in proportion to their finite ``pmax``, clipped into ``[pmin, pmax]`` (p.u.)."""
    cap = np.where(np.isfinite(net.pmax), np.maximum(net.pmax, 0.0), 0.0)
    share = cap / cap.sum() if cap.sum() > 0 else np.full(net.n_gen, 1.0 / net.n_gen)
    lo = np.where(np.isfinite(net.pmin), net.pmin, -np.inf)
    return np.clip(share * float(np.sum(net.pd)), lo, net.pmax)


@dataclass
class PointMap:
    """Network outputs -> ``(va, vm, pg, qg)`` (batch-first, p.u. and rad): ``vm`` by a sigmoid
    onto ``[vmin, vmax]``; ``pg = pg_share + z`` (:func:`share_dispatch`) and ``qg = z`` in p.u.,
    their bounds left to the loss (a sigmoid onto boxes of 100 p.u., the 22-bus ring's, would
    saturate); free angles ``va_ref + z`` (rad), reference angles fixed."""

    vmin: torch.Tensor
    vmax: torch.Tensor
    pg_base: torch.Tensor
    va_ref: torch.Tensor  # (n_bus,) the reference angles where ref, else va_ref of the first reference
    free: torch.Tensor  # (n_bus,) bool: not a reference bus
    n_bus: int
    n_gen: int

    @classmethod
    def of(cls, net, dtype, device) -> "PointMap":
        t = lambda a: torch.as_tensor(np.asarray(a, float), dtype=dtype, device=device)  # noqa: E731
        va = np.full(net.n_bus, float(net.va0[net.ref[0]]))
        va[net.ref] = net.va0[net.ref]
        free = np.ones(net.n_bus, bool)
        free[net.ref] = False
        return cls(t(net.vmin), t(net.vmax), t(share_dispatch(net)), t(va), torch.as_tensor(free, device=device),
                   net.n_bus, net.n_gen)

    @property
    def n_out(self) -> int:
        return 2 * self.n_bus + 2 * self.n_gen

    def __call__(self, z: torch.Tensor):
        nb, ng = self.n_bus, self.n_gen
        va = self.va_ref + torch.where(self.free, z[..., :nb], torch.zeros_like(z[..., :nb]))
        vm = self.vmin + (self.vmax - self.vmin) * torch.sigmoid(z[..., nb:2 * nb])
        pg = self.pg_base + z[..., 2 * nb:2 * nb + ng]
        qg = z[..., 2 * nb + ng:]
        return va, vm, pg, qg


class ACOPFResiduals:
    """The ACOPF's cost, equality residuals ``h`` and inequality excesses ``g+`` of a batch of
    points, in torch (the ACModel's equations on its torch twin)."""

    def __init__(self, nlp, dtype=torch.float32, device="cpu"):
        net = nlp.net
        conv = lambda a: torch.as_tensor(a, dtype=dtype, device=device)  # noqa: E731
        self.model = nlp.model.with_arrays(conv)
        self.net = net
        self.lim = np.flatnonzero(net.has_flow_limits)
        self.rate2 = conv(net.rate_a[self.lim] ** 2)
        self.angl = np.flatnonzero(net.has_angle_limits)
        self.angmin, self.angmax = conv(net.angmin[self.angl]), conv(net.angmax[self.angl])
        self.bounds = [(k, conv(np.where(np.isfinite(a), a, sgn * 1e30)))
                       for k, a, sgn in (("plo", net.pmin, -1), ("phi", net.pmax, 1), ("qlo", net.qmin, -1),
                                         ("qhi", net.qmax, 1))]
        self.n_eq = 2 * net.n_bus
        self.n_ineq = 2 * len(self.lim) + 2 * len(self.angl) + 4 * net.n_gen
        self.f0 = float(abs(net.total_cost(share_dispatch(net)))) or 1.0

    def __call__(self, va, vm, pg, qg, pd, qd):
        """``(f / f0, h, g+)``: (B,), (B, n_eq), (B, n_ineq)."""
        m = self.model
        flows = m.branch_flows(vm, va)
        gp, gq = m.balance(vm, va, pg, qg, pd, qd, flows)
        parts = []
        if len(self.lim):
            pf, qf, pt, qt = (v[..., torch.as_tensor(self.lim, device=v.device)] for v in flows)
            parts += [torch.relu((pf**2 + qf**2) / self.rate2 - 1), torch.relu((pt**2 + qt**2) / self.rate2 - 1)]
        if len(self.angl):
            d = va[..., self.net.f_bus[self.angl]] - va[..., self.net.t_bus[self.angl]]
            parts += [torch.relu(d - self.angmax), torch.relu(self.angmin - d)]
        b = dict(self.bounds)
        parts += [torch.relu(b["plo"] - pg), torch.relu(pg - b["phi"]), torch.relu(b["qlo"] - qg), torch.relu(qg - b["qhi"])]
        return m.cost(pg) / self.f0, torch.cat([gp, gq], dim=-1), torch.cat(parts, dim=-1)


@dataclass
class SelfSupervisedResult:
    history: History
    rho: float
    rounds: int
    violation_val: float  # median over validation loads of the largest violation (p.u. / relative)
    objective_val: float  # mean f / f0 on the validation loads
    time_s: float
    info: dict = field(default_factory=dict)


class SelfSupervisedOPF:
    """The primal (and dual) network and their label-free training (module docstring)."""

    def __init__(self, nlp, train: TrainConfig, settings: SelfSupervisedConfig, name: str = "primal"):
        if settings.loss not in LOSSES:
            from acopfbench.core.errors import ConfigError
            raise ConfigError(f"method.loss={settings.loss!r}: expected one of {', '.join(LOSSES)}")
        self.nlp, self.cfg, self.s, self.name = nlp, train, settings, name
        self.device = resolve_device(train.device)
        self.res = ACOPFResiduals(nlp, device=self.device)
        self.map = PointMap.of(nlp.net, torch.float32, self.device)
        self.primal = self.dual = None

    def _tensor(self, a) -> torch.Tensor:
        return torch.as_tensor(np.asarray(a, np.float32), device=self.device)

    def _terms(self, x, loads):
        nb = self.nlp.net.n_bus
        pt = self.map(self.primal(x))
        return pt, self.res(*pt, loads[:, :nb], loads[:, nb:])

    def _multipliers(self, x):
        if self.dual is None:
            return 0.0, 0.0
        with torch.no_grad():
            y = self.dual(x)
        return y[:, :self.res.n_eq], torch.relu(y[:, self.res.n_eq:])

    def _primal_loss(self, x, loads, rho: float):
        _, (f, h, g) = self._terms(x, loads)
        lam, mu = self._multipliers(x)
        aug = (lam * h).sum(-1) + (mu * g).sum(-1) + 0.5 * rho * ((h**2).sum(-1) + (g**2).sum(-1))
        return (f + aug).mean()

    def _epoch(self, opt, lossf, xt, lt, order) -> float:
        tot = 0.0
        for i in range(0, len(order), self.cfg.batch_size):
            b = order[i:i + self.cfg.batch_size]
            opt.zero_grad()
            loss = lossf(xt[b], lt[b])
            loss.backward()
            opt.step()
            tot += loss.item() * len(b)
        return tot / max(1, len(order))

    def violation(self, x, loads) -> tuple[np.ndarray, np.ndarray]:
        """Per load: the largest violation (balance p.u., thermal relative, angle rad) and f / f0."""
        with torch.no_grad():
            _, (f, h, g) = self._terms(x, loads)
            v = torch.cat([h.abs(), g], dim=-1).amax(-1)
        return v.cpu().numpy(), f.cpu().numpy()

    def _dual_round(self, x, loads, rho: float, epochs: int, gen) -> None:
        """Train the dual network on the first-order multiplier update at the primal points."""
        with torch.no_grad():
            _, (_, h, g) = self._terms(x, loads)
            lam, mu = self._multipliers(x)
            target = torch.cat([lam + rho * h, torch.relu(mu + rho * g)], dim=-1)
        opt = torch.optim.Adam(self.dual.parameters(), lr=self.cfg.lr)
        mse = torch.nn.MSELoss()
        for _ in range(epochs):
            self._epoch(opt, lambda xb, tb: mse(self.dual(xb), tb), x, target,
                        torch.randperm(len(x), generator=gen))

    def fit(self, loads: np.ndarray) -> SelfSupervisedResult:
        """Train on the loads ``(n, 2 n_bus)`` (p.u.) alone."""
        cfg, s = self.cfg, self.s
        torch.manual_seed(cfg.seed)
        rng = np.random.default_rng(cfg.seed)
        gen = torch.Generator().manual_seed(cfg.seed)
        self.xs = Standardizer(loads)
        xall, lall = self._tensor(self.xs(loads)), self._tensor(loads)
        perm = rng.permutation(len(loads))
        n_val = max(1, int(round(cfg.val_frac * len(loads)))) if len(loads) > 10 else 0
        val, tr = torch.as_tensor(perm[:n_val]), torch.as_tensor(perm[n_val:])
        self.primal = mlp(loads.shape[1], self.map.n_out, cfg.hidden, cfg.activation, "linear").to(self.device)
        if s.loss == "primal_dual":
            self.dual = mlp(loads.shape[1], self.res.n_eq + self.res.n_ineq, cfg.hidden, cfg.activation,
                            "linear").to(self.device)
            torch.nn.init.zeros_(self.dual[-1].weight)
            torch.nn.init.zeros_(self.dual[-1].bias)
        opt = torch.optim.Adam(self.primal.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
        rounds, per = max(1, int(s.rounds)), max(1, cfg.max_epochs // max(1, int(s.rounds)))
        hist, rho, last, t0 = History(), float(s.rho), np.inf, time.perf_counter()
        log.info("train %s (label-free, %s): %d loads, %d rounds of %d epochs, rho %g on %s", self.name, s.loss,
                 len(tr), rounds, per, rho, self.device)
        for k in range(rounds):
            for _ in range(per):
                tl = self._epoch(opt, lambda xb, lb: self._primal_loss(xb, lb, rho), xall[tr], lall[tr],
                                 torch.randperm(len(tr), generator=gen))
                vv, _ = self.violation(xall[val], lall[val]) if n_val else (np.array([np.nan]), None)
                hist.train_loss.append(tl)
                hist.val_loss.append(float(np.median(vv)))
                emit_metrics({f"curve.{self.name}.train_loss": tl, f"curve.{self.name}.val_loss": hist.val_loss[-1]},
                             step=len(hist.train_loss) - 1)
            vmax, _ = self.violation(xall[tr], lall[tr])
            worst = float(np.median(vmax))
            log.info("train %s: round %d/%d, rho %g, median largest violation %.3g", self.name, k + 1, rounds, rho, worst)
            if self.dual is not None:
                self._dual_round(xall[tr], lall[tr], rho, per, gen)
            if worst > s.tau * last:
                rho = min(rho * s.rho_growth, s.rho_max)
            last = min(last, worst)
            for group in opt.param_groups:
                group["lr"] *= s.lr_decay
        self.primal.eval()
        hist.best_epoch = len(hist.train_loss) - 1
        hist.time_s = time.perf_counter() - t0
        vv, fv = self.violation(xall[val], lall[val]) if n_val else self.violation(xall[tr], lall[tr])
        return SelfSupervisedResult(hist, rho, rounds, float(np.median(vv)), float(np.mean(fv)), hist.time_s)

    def predict(self, loads: np.ndarray):
        """``(va, vm, pg, qg)`` as float64 arrays ``(n, .)`` for the loads ``(n, 2 n_bus)``."""
        with torch.inference_mode():
            pt = self.map(self.primal(self._tensor(self.xs(np.atleast_2d(loads)))))
        return tuple(p.cpu().numpy().astype(np.float64) for p in pt)

    def state_dict(self) -> dict:
        out = {"primal": {k: v.cpu() for k, v in self.primal.state_dict().items()}, "x_scaler": self.xs.state()}
        if self.dual is not None:
            out["dual"] = {k: v.cpu() for k, v in self.dual.state_dict().items()}
        return out
