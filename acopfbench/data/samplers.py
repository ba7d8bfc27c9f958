"""Load samplers: how the loads of a dataset are drawn around the network's nominal loads.

Each sampler is one class: it declares its parameters with their checks (:meth:`Sampler.check`,
a :class:`~acopfbench.core.errors.ConfigError` naming ``data.sampler.<key>``, or the prefix the
caller gives: ``data.test_sampler.<key>`` for the test loads' sampler), draws sample ``k``
from ``numpy.random.default_rng([seed, k])`` alone (so shards, sizes and workers never change a
sample), and gives its content for the cache key (:meth:`Sampler.content`) and its sentence for the
data card (:meth:`Sampler.sentence`).  P and Q of a bus are scaled by the same factor (the power
factor kept) unless a sampler says otherwise.

=====================  ==============================================================================
``uniform_per_bus``    each bus load times its own U(1 - variation, 1 + variation) (the paper's, the default)
``glocal``             PGLearn's: a global alpha ~ U[l, u] times a per-bus eta_i, LogNormal(-sigma^2/2, sigma)
                       (``noise: lognormal``) or U[1 - sigma, 1 + sigma] (``noise: uniform``)
``per_load_uniform``   OPFData's: each bus load times its own U[l, u]; Q by the same factor or its own
``profile``            a series of aggregate load (CSV or Parquet, one column) min-max scaled into [l, u]
                       (or [(1 - r) u*, u*] with ``u: max_feasible``), sample k at entry k modulo its
                       length, times per-bus U[1 - sigma, 1 + sigma] noise
=====================  ==============================================================================

:func:`make_sampler` builds one from the ``data.sampler`` mapping (``name`` plus its parameters), or
from any mapping of that schema (``data.test_sampler``) with its key as the prefix of its refusals.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from acopfbench.core import checks
from acopfbench.core.errors import ConfigError

#: The setting a sampler's refusals name by default (``data.test_sampler`` passes its own).
KEY = "data.sampler"


def _number(name: str, value, lo=None, hi=None, lo_open=False, hi_open=False, key: str = KEY) -> float:
    """``value`` as a finite float within the bounds, else :class:`ConfigError` naming ``<key>.<name>``."""
    where = f"{key}.{name}={value!r}"
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"{where}: expected a finite number")
    v = float(value)
    if lo is not None and (v < lo or (lo_open and v == lo)):
        raise ConfigError(f"{where}: expected a number {'>' if lo_open else '>='} {lo:g}")
    if hi is not None and (v > hi or (hi_open and v == hi)):
        raise ConfigError(f"{where}: expected a number {'<' if hi_open else '<='} {hi:g}")
    return v


def _range(lo: float, hi: float, key: str = KEY) -> None:
    if lo > hi:
        raise ConfigError(f"{key}.l={lo:g} is above {key}.u={hi:g}: expected l <= u (the range of the load factor)")


def _factor_range(lo, hi, key: str = KEY) -> None:
    """``<key>.l`` and ``.u``: finite, >= 0 and ``l <= u``."""
    _number("l", lo, 0, key=key)
    _number("u", hi, 0, key=key)
    _range(lo, hi, key)


@dataclass(frozen=True)
class Sampler:
    """A load sampler (subclasses set :attr:`name` and their parameter fields)."""

    name = "sampler"

    def check(self, key: str = KEY) -> None:
        """:class:`ConfigError` naming the first parameter out of its range (``<key>.<parameter>``)."""

    def prepare(self):
        """What every draw of one call shares (a profile's scaled series), passed to :meth:`factors`."""
        return None

    def factors(self, rng: np.random.Generator, k: int, n_bus: int, ctx=None) -> tuple[np.ndarray, np.ndarray]:
        """The (P, Q) factors of sample ``k``, each (n_bus,), drawn from ``rng`` alone."""
        raise NotImplementedError

    def params(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self) if f.repr}

    def content(self, seed: int) -> dict:
        """What defines the draws, for the cache key (``kind``, parameters, ``seed``)."""
        return {"kind": self.name, **self.params(), "seed": int(seed)}

    def sentence(self) -> str:
        """One sentence for the data card."""
        raise NotImplementedError

    def draw(self, pd0: np.ndarray, qd0: np.ndarray, indices, seed: int) -> tuple[np.ndarray, np.ndarray]:
        """Loads (pd, qd), each (len(indices), n_bus), of the sample ``indices``."""
        indices = np.atleast_1d(np.asarray(indices, dtype=int))
        n_bus = len(pd0)
        fp, fq = np.empty((len(indices), n_bus)), np.empty((len(indices), n_bus))
        ctx = self.prepare()
        for r, k in enumerate(indices):
            fp[r], fq[r] = self.factors(np.random.default_rng([int(seed), int(k)]), int(k), n_bus, ctx)
        return pd0 * fp, qd0 * fq


@dataclass(frozen=True)
class UniformPerBus(Sampler):
    """Each bus load times its own factor U(1 - variation, 1 + variation): the paper's sampler."""

    variation: float = 0.01
    name = "uniform_per_bus"

    def check(self, key: str = KEY) -> None:
        _number("variation", self.variation, 0, 1, hi_open=True, key=key)

    def factors(self, rng, k, n_bus, ctx=None):
        f = rng.uniform(1 - self.variation, 1 + self.variation, n_bus)
        return f, f

    def sentence(self) -> str:
        return (f"each bus load (P and Q alike) is scaled by its own factor drawn from U(1 - v, 1 + v), "
                f"v = {self.variation:g} (acopfbench's `uniform_per_bus`, the paper's sampler)")


@dataclass(frozen=True)
class Glocal(Sampler):
    """PGLearn's glocal draw: alpha ~ U[l, u] for the whole network times a per-bus factor eta_i."""

    l: float = 0.8  # noqa: E741  (PGLearn's name)
    u: float = 1.2
    sigma: float = 0.15
    noise: str = "lognormal"
    name = "glocal"

    def check(self, key: str = KEY) -> None:
        _factor_range(self.l, self.u, key)
        if self.noise not in ("lognormal", "uniform"):
            raise ConfigError(f"{key}.noise={self.noise!r}: expected lognormal or uniform")
        _number("sigma", self.sigma, 0, 1 if self.noise == "uniform" else None, hi_open=True, key=key)

    def factors(self, rng, k, n_bus, ctx=None):
        alpha = rng.uniform(self.l, self.u)
        if self.noise == "lognormal":
            eta = rng.lognormal(-self.sigma ** 2 / 2, self.sigma, n_bus)
        else:
            eta = rng.uniform(1 - self.sigma, 1 + self.sigma, n_bus)
        return alpha * eta, alpha * eta

    def sentence(self) -> str:
        noise = (f"LogNormal(-sigma^2/2, sigma)" if self.noise == "lognormal" else "U[1 - sigma, 1 + sigma]")
        return (f"every load is scaled by a global factor alpha ~ U[{self.l:g}, {self.u:g}] times its own factor "
                f"eta_i ~ {noise}, sigma = {self.sigma:g}, P and Q alike (PGLearn's `glocal` sampler)")


@dataclass(frozen=True)
class PerLoadUniform(Sampler):
    """OPFData's draw: each bus load times its own factor U[l, u]; Q by the same or its own factor."""

    l: float = 0.8  # noqa: E741
    u: float = 1.2
    q: str = "same"  # "same": the power factor kept; "own": Q drawn separately
    name = "per_load_uniform"

    def check(self, key: str = KEY) -> None:
        _factor_range(self.l, self.u, key)
        if self.q not in ("same", "own"):
            raise ConfigError(f"{key}.q={self.q!r}: expected same (Q scaled with P) or own (its own factor)")

    def factors(self, rng, k, n_bus, ctx=None):
        fp = rng.uniform(self.l, self.u, n_bus)
        return fp, (fp if self.q == "same" else rng.uniform(self.l, self.u, n_bus))

    def sentence(self) -> str:
        q = "Q by the same factor" if self.q == "same" else "Q by its own factor from the same range"
        return (f"each bus load is scaled by its own factor drawn from U[{self.l:g}, {self.u:g}], {q} "
                f"(OPFData's sampler, acopfbench's `per_load_uniform`)")


def read_profile(path: str | Path, column: str | None = None, key: str = KEY) -> np.ndarray:
    """The one numeric column of aggregate load in the CSV or Parquet file ``path`` (``column`` names it
    where the file has several), as floats; :class:`ConfigError` naming the file (``<key>.file``) otherwise."""
    import pandas as pd
    p = Path(path)
    where = f"{key}.file={str(path)!r}"
    if not p.is_file():
        raise ConfigError(f"{where}: {'a folder, not a file' if p.is_dir() else 'no such file'}; expected a CSV or "
                          f"Parquet file with one column of aggregate load")
    if p.stat().st_size == 0:
        raise ConfigError(f"{where}: empty (0 bytes); expected a series of aggregate load")
    try:
        df = pd.read_parquet(p) if p.suffix.lower() in (".parquet", ".pq") else pd.read_csv(p)
    except Exception as exc:  # noqa: BLE001  (any reader's failure is the file's)
        raise ConfigError(f"{where}: cannot be read as {'Parquet' if p.suffix.lower() in ('.parquet', '.pq') else 'CSV'} "
                          f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})") from None
    if column is not None:
        if column not in df.columns:
            raise ConfigError(f"{key}.column={column!r}: not a column of {p.name} (it has {', '.join(map(str, df.columns[:8]))})")
        series = df[column]
    else:
        numeric = [c for c in df.columns if pd.api.types.is_numeric_dtype(df[c])]
        if len(df.columns) != 1 and len(numeric) != 1:
            raise ConfigError(f"{where}: {len(df.columns)} columns ({', '.join(map(str, df.columns[:8]))}); "
                              f"name the load's with {key}.column=...")
        series = df[numeric[0]] if numeric else df[df.columns[0]]
    values = pd.to_numeric(series, errors="coerce").to_numpy(float)
    if len(values) == 0:
        raise ConfigError(f"{where}: empty (no rows); expected a series of aggregate load")
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        raise ConfigError(f"{where}: row {int(bad[0]) + 1} of column {series.name!r} is {series.iloc[bad[0]]!r}, "
                          f"not a finite number ({bad.size} such rows)")
    return values


@dataclass(frozen=True)
class Profile(Sampler):
    """A user's aggregate-load series, min-max scaled into [l, u] (or [(1 - r) u*, u*] with
    ``u: max_feasible``, u* the largest feasible global scaling, :attr:`u_star`), times per-bus noise."""

    file: str = ""
    column: str | None = None
    l: float | None = 0.8  # noqa: E741
    u: float | str = 1.2
    r: float = 0.4
    sigma: float = 0.05
    #: the solved u* of ``u: max_feasible`` (set by the dataset's build, recorded in its meta)
    u_star: float | None = None
    name = "profile"

    def check(self, key: str = KEY) -> None:
        if not self.file:
            raise ConfigError(f"{key}.file is not set: give a CSV or Parquet file with one column of aggregate load "
                              f"(the package ships one: {example_profile()})")
        read_profile(self.file, self.column, key)
        _number("sigma", self.sigma, 0, 1, hi_open=True, key=key)
        if self.u == "max_feasible":
            _number("r", self.r, 0, 1, lo_open=True, hi_open=True, key=key)
            if self.u_star is not None:
                _number("u_star", self.u_star, 0, lo_open=True, key=key)
        else:
            if isinstance(self.u, str):
                raise ConfigError(f"{key}.u={self.u!r}: expected a number or max_feasible")
            if self.l is None:
                raise ConfigError(f"{key}.l is not set: expected a number (the profile's minimum maps to it)")
            _factor_range(self.l, self.u, key)

    def bounds(self) -> tuple[float, float]:
        """The [lo, hi] the profile is scaled into."""
        if self.u == "max_feasible":
            if self.u_star is None:
                raise ConfigError(f"{KEY}.u=max_feasible: u* not solved yet (the dataset's build finds it)")
            return (1 - self.r) * self.u_star, self.u_star
        return float(self.l), float(self.u)

    def scaled(self) -> np.ndarray:
        v = read_profile(self.file, self.column)
        lo, hi = self.bounds()
        span = v.max() - v.min()
        return np.full(len(v), (lo + hi) / 2) if span == 0 else lo + (v - v.min()) / span * (hi - lo)

    def prepare(self):
        return self.scaled()

    def factors(self, rng, k, n_bus, ctx=None):
        f = ctx[k % len(ctx)] * rng.uniform(1 - self.sigma, 1 + self.sigma, n_bus)
        return f, f

    def series(self) -> np.ndarray:
        """The profile's values as read (float64), before scaling."""
        return read_profile(self.file, self.column)

    def content(self, seed: int) -> dict:
        # the digest of the values (not of the file's bytes: the same series as CSV or Parquet is the same data)
        out = {"kind": self.name, "profile_sha256": values_sha256(self.series()), "sigma": self.sigma,
               "seed": int(seed)}
        if self.u == "max_feasible":
            return {**out, "u": "max_feasible", "r": self.r, "u_star": self.u_star}
        return {**out, "l": self.l, "u": self.u}

    def sentence(self) -> str:
        lo, hi = ("(1 - r) u*", "u*") if self.u == "max_feasible" else (f"{self.l:g}", f"{self.u:g}")
        star = (f", u* = {self.u_star:.6g} the largest global load scaling at which the ACOPF is still feasible "
                f"(bisection), r = {self.r:g}" if self.u == "max_feasible" else "")
        return (f"the aggregate load profile {Path(self.file).name} is min-max scaled into [{lo}, {hi}]{star}; sample k "
                f"takes entry k (modulo its length) times per-bus noise U[1 - sigma, 1 + sigma], sigma = {self.sigma:g}, "
                f"P and Q alike (gridfm-datakit's scheme, acopfbench's `profile`)")


#: The samplers by name (``data/sampler=<name>``).
SAMPLERS: dict[str, type[Sampler]] = {c.name: c for c in (UniformPerBus, Glocal, PerLoadUniform, Profile)}


def example_profile() -> Path:
    """The small example profile shipped with the package (one column, ``load_mw``)."""
    return Path(__file__).with_name("profiles") / "example_daily.csv"


def make_sampler(cfg, key: str = KEY) -> Sampler:
    """The checked sampler of the ``data.sampler`` mapping (``name`` and its parameters); ``key``: the
    setting the mapping is (``data.test_sampler``), named in every refusal as ``<key>.<parameter>``."""
    d = dict(cfg or {})
    name = d.pop("name", "uniform_per_bus")
    if name not in SAMPLERS:
        raise ConfigError(f"{key}.name={name!r}: no such load sampler{checks.did_you_mean(name, SAMPLERS)}; "
                          f"valid: {', '.join(SAMPLERS)}")
    cls = SAMPLERS[name]
    if name == "profile" and not d.get("file"):
        d["file"] = str(example_profile())  # the shipped example, as conf/data/sampler/profile.yaml says
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(d) - known)
    if unknown:
        import difflib
        near = difflib.get_close_matches(unknown[0], sorted(known), n=1)
        raise ConfigError(f"{key}.{unknown[0]}: not a parameter of the {name} sampler"
                          f"{f' (did you mean {near[0]}?)' if near else ''}; its parameters: {', '.join(sorted(known))}")
    s = cls(**{k: v for k, v in d.items() if v is not None or k in ("column", "u_star")})
    s.check(key)
    return s


def values_sha256(values) -> str:
    """The SHA-256 of a series' float64 values (little-endian bytes)."""
    return hashlib.sha256(np.ascontiguousarray(values, dtype="<f8").tobytes()).hexdigest()


def from_content(content: dict, profile_file: str | Path | None = None) -> tuple[Sampler, int]:
    """(sampler, seed) of a dataset's recorded ``content["sampler"]`` (:meth:`Sampler.content`), so
    that a reader can draw its loads again.  A profile sampler needs its series: ``profile_file`` (a
    one-column CSV, as an export ships it), whose values' SHA-256 must be the recorded one
    (:class:`ConfigError` otherwise, or without it)."""
    c = dict(content)
    kind, seed = c.pop("kind", None), c.pop("seed", 0)
    if kind not in SAMPLERS:
        raise ConfigError(f"load sampler {kind!r}: not one this acopfbench knows ({', '.join(SAMPLERS)})")
    if kind == "profile":
        digest = c.pop("profile_sha256", None)
        if profile_file is None or values_sha256(read_profile(profile_file)) != digest:
            raise ConfigError(f"the profile sampler's series (values' SHA-256 {str(digest)[:12]}...) is needed to draw "
                              f"its loads again{'' if profile_file is None else f'; {profile_file} holds another one'}")
        c["file"] = str(profile_file)
    return make_sampler({"name": kind, **c}), int(seed)


def profile_csv(sampler: Sampler) -> bytes | None:
    """A profile sampler's series as a one-column CSV (``load``; values written exactly), for an
    export to ship (None for the other samplers)."""
    if not isinstance(sampler, Profile):
        return None
    return ("load\n" + "".join(f"{float(v)!r}\n" for v in sampler.series())).encode()
