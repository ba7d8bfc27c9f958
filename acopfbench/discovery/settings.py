"""The discovery's settings: one dataclass, the ``data.discovery`` group's schema and the keyword
arguments of :func:`acopfbench.discovery.search.discover` (what each start strategy does: that
module's docstring)."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field

from acopfbench.core.errors import ConfigError

#: Settings of the base search (the rest are the escalation's).
BASE_SETTINGS = ("seed", "n_gaussian", "n_uniform", "windings", "n_pairs")


@dataclass
class DiscoverySettings:
    """The starts of the search (see the module docstring) and their defaults.

    ``seed`` seeds the random starts; ``n_gaussian`` Gaussian and ``n_uniform`` uniform angle
    restarts; ``windings``: the numbers of turns wound round each fundamental cycle (``[1]``:
    +-2 pi; ``[1, 2]`` adds +-4 pi); ``n_pairs`` two-cycle winding starts.  Escalation (module
    docstring): ``escalate_below`` (fraction of converged base starts below which it starts; 0:
    never, unless an optimum has a single hit; negative: never at all), ``max_rounds``, and per
    round ``n_box``, ``n_objective`` and ``n_exclude`` starts, ``n_perturb`` and ``n_limits`` per
    optimum found since the round before, and at most ``n_walk`` ``walk`` starts per such
    optimum (its dispatch patterns one toggle away)."""

    seed: int = 0
    n_gaussian: int = 20
    n_uniform: int = 20
    windings: list[int] = field(default_factory=lambda: [1])
    n_pairs: int = 0
    escalate_below: float = 0.8  # escalate below 80 % converged base starts; negative: never
    max_rounds: int = 3
    n_box: int = 20
    n_objective: int = 20
    n_perturb: int = 3
    n_limits: int = 6
    n_exclude: int = 12
    n_walk: int = 120

    def as_dict(self) -> dict:
        """The settings as a JSON-serialisable dict (the form of ``data.discovery``, part of every
        dataset key).  Escalating (the default): every setting, base and escalation.  The base search
        alone (``escalate_below < 0``): the base settings and the escalation's that differ from their
        defaults, the form every dataset had while the base search was the datasets' default, so that
        ``data.discovery.escalate_below=-1`` finds the datasets, and reproduces the results, made then."""
        d = dataclasses.asdict(self)
        if self.escalate_below >= 0:
            return d
        default = dataclasses.asdict(DiscoverySettings())
        return {k: v for k, v in d.items() if k in BASE_SETTINGS or (k not in ("escalate_below", "n_walk")
                                                                      and v != default[k])}

    @classmethod
    def from_dict(cls, d: Mapping, where: str = "data.discovery") -> "DiscoverySettings":
        """The settings of ``d`` (a ``data.discovery`` dict); absent keys take the defaults, an
        unknown one raises :class:`ConfigError` naming it."""
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(d) - set(names))
        if unknown:
            raise ConfigError(f"{where}.{unknown[0]}: unknown discovery setting; valid: {', '.join(names)}")
        out = cls(**{k: d[k] for k in names if k in d})
        out.windings = list(out.windings)
        for k in names[5:]:
            v = getattr(out, k)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or (k != "escalate_below" and v < 0):
                raise ConfigError(f"{where}.{k}={v!r}: expected a number >= 0")
        return out

    def kwargs(self) -> dict:
        """Keyword arguments of :func:`discover` (``windings`` as a tuple)."""
        return dataclasses.asdict(self) | {"windings": tuple(self.windings)}
