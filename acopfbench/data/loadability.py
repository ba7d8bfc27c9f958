"""The loadability of a network for the ``profile`` sampler's ``u: max_feasible``: u*, the largest
global load scaling at which IPOPT still solves the ACOPF (:func:`max_feasible_scaling`), solved once
per network and cache folder (:func:`resolve`)."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from acopfbench.core.errors import ConfigError
from acopfbench.data.samplers import KEY, Profile, Sampler


def max_feasible_scaling(net, tol: float = 1e-3, hi: float = 4.0, nlp=None, key: str = KEY) -> tuple[float, dict]:
    """u*: the largest global load scaling (every load's P and Q times u) at which IPOPT still
    solves the ACOPF, by bisection from the nominal optimum (each trial warm-started from the
    nearest feasible one below it, the flat start as the fallback), to ``tol`` relative; search up
    to ``hi``.  Returns (u*, a record of the trials).  IPOPT's failure is no proof of infeasibility:
    u* is the solver's loadability, as gridfm-datakit defines its bound.  ``key``: the sampler's
    setting, named where the nominal load has no solution (``data.sampler`` or ``data.test_sampler``)."""
    from acopfbench.opf.acopf import ACOPF
    from acopfbench.opf.start import warm_start
    nlp = nlp or ACOPF(net)
    trials = []

    def solve(u, near):
        res = None
        if near is not None:
            res = nlp.solve(net.pd * u, net.qd * u, start=warm_start(near))
        if res is None or not res.success:
            res = nlp.solve(net.pd * u, net.qd * u, start="flat")
        trials.append({"u": u, "success": bool(res.success), "status": res.status,
                       "objective": float(res.objective)})
        return res

    base = solve(1.0, None)
    if not base.success:
        raise ConfigError(f"{key}.u=max_feasible: {net.name} has no ACOPF solution at its nominal load "
                          f"({base.status}), so no feasible scaling to start the bisection from; give u as a number")
    lo, lo_res, up = 1.0, base, None
    u = 1.0
    while up is None:  # expand until a scaling fails (or the search bound)
        u = min(u * 1.25, hi)
        r = solve(u, lo_res)
        if r.success:
            lo, lo_res = u, r
            if u >= hi:
                return hi, {"trials": trials, "reached_search_bound": True}
        else:
            up = u
    while (up - lo) > tol * lo:
        mid = 0.5 * (lo + up)
        r = solve(mid, lo_res)
        if r.success:
            lo, lo_res = mid, r
        else:
            up = mid
    return lo, {"trials": trials, "reached_search_bound": False, "first_failure": up}


def resolve(sampler: Sampler, net, cache_dir: str | Path | None = None, key: str = KEY) -> tuple[Sampler, dict]:
    """``sampler`` ready to draw on ``net``: a profile with ``u: max_feasible`` gets its u*
    (:func:`max_feasible_scaling`); returns (sampler, what was solved, for the dataset's meta).
    ``cache_dir``: a folder keeping each network's u* (``max_feasible/<fingerprint>.json``, keyed
    by the network's arrays and the bisection's settings), so that later runs do not solve it again.
    ``key``: the sampler's setting, for :func:`max_feasible_scaling`'s refusal."""
    if isinstance(sampler, Profile) and sampler.u == "max_feasible" and sampler.u_star is None:
        import dataclasses
        import json
        path = None
        if cache_dir is not None:
            from acopfbench.opf.acopf import ACOPF_IPOPT_OPTIONS
            key = hashlib.sha256(json.dumps({"network": net.fingerprint(), "ipopt": ACOPF_IPOPT_OPTIONS, "tol": 1e-3,
                                             "hi": 4.0}, sort_keys=True, default=str).encode()).hexdigest()[:16]
            path = Path(cache_dir) / "max_feasible" / f"{key}.json"
        try:
            info = json.loads(path.read_text()) if path is not None and path.is_file() else None
        except (OSError, ValueError):
            info = None  # unreadable: solved again and rewritten
        if info is None or not isinstance(info.get("u_star"), (int, float)):
            u_star, found = max_feasible_scaling(net, key=key)
            info = {"u_star": float(u_star), **found}
            if path is not None:
                try:
                    path.parent.mkdir(parents=True, exist_ok=True)
                    tmp = path.with_suffix(f".tmp{os.getpid()}")
                    tmp.write_text(json.dumps(info))
                    os.replace(tmp, path)
                except OSError:
                    pass  # a cache that cannot be written: solved again next time
        return dataclasses.replace(sampler, u_star=float(info["u_star"])), info
    return sampler, {}
