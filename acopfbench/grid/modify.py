"""Network modifications as configuration: a case plus a list of changes of the kinds the Bukhsh et
al. archive uses to make its variants, so that a variant needs no edited file.

Each modification is a one-key mapping (several keys in one mapping apply in the order written),
values in MATPOWER's units (MW, MVAr, p.u. voltages, as in the file), optionally restricted to
some elements by ``buses`` (bus numbers), ``gens`` (1-based rows of ``mpc.gen``) or ``branches``
(1-based rows of ``mpc.branch``).  The kinds are the entries of :data:`KINDS`, each with what it
does (``load: 0.9`` scales every load, ``vm: [0.9, 1.1]`` sets the voltage bounds, ``rate: 2``
doubles the line limits, ``drop_line_limits: true``, ``linear_cost: true``, ...).

A modification changes the parsed case's tables only (MATPOWER's units, through the named columns
of :mod:`acopfbench.grid.matpower`); the network is then built and validated once from the
modified tables (:func:`~acopfbench.grid.network.from_case`), so that the network solved and a
file written from its ``case`` are the same network.

``apply_modifications`` returns a modified copy; its name carries a short label of the changes
(``WB5+vm0.9_1.1``), its :meth:`~acopfbench.grid.network.Network.fingerprint` (hence every cache
key) changes with the arrays, and ``modifications`` lists what was applied.  A modification that
makes no sense (unknown key, negative scale, vmin above vmax, an element that does not exist) is
a :class:`~acopfbench.core.errors.ConfigError` naming it.
"""

from __future__ import annotations

import copy
import functools
import json
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from acopfbench.core.errors import ConfigError, NetworkError
from acopfbench.grid import matpower as mp
from acopfbench.grid.network import from_case

#: the key that selects each element's entries, and the element (file rows) it selects
SELECTORS = ("buses", "gens", "branches")
_SELECTOR = {"bus": "buses", "gen": "gens", "branch": "branches"}


# ------------------------------------------------------------------------------------------------
# checks of a modification's value: (value, where) -> the value to apply, or ConfigError
# ------------------------------------------------------------------------------------------------

def _scale(value, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) or value < 0:
        raise ConfigError(f"{where}={value!r}: expected a scale factor >= 0")
    return float(value)


def _limit_scale(value, where: str) -> float:
    """A scale factor of a limit: > 0, since a RATE_A of 0 is MATPOWER's "unlimited" (a scale of 0
    would remove the limits it means to tighten)."""
    s = _scale(value, where)
    if s <= 0:
        raise ConfigError(f"{where}={value!r}: expected a scale factor > 0 (a RATE_A of 0 is MATPOWER's "
                          f"'unlimited'; to remove line limits say drop_line_limits: true)")
    return s


def _number(value, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        raise ConfigError(f"{where}={value!r}: expected a finite number")
    return float(value)


def _pair(value, where: str, check=_number) -> tuple[float, float]:
    if not isinstance(value, Sequence) or isinstance(value, str) or len(value) != 2:
        raise ConfigError(f"{where}={value!r}: expected a pair [low, high]")
    return check(value[0], where), check(value[1], where)


def _scale_pair(value, where: str) -> tuple[float, float]:
    return _pair(value, where, _scale)


def _true(value, where: str) -> bool:
    if value is not True:
        raise ConfigError(f"{where}={value!r}: expected true")
    return True


# ------------------------------------------------------------------------------------------------
# changes to the tables: (case, rows, every, value) -> what is wrong with the result, or None;
# ``rows``: the file rows selected, ``every``: the rows of every in-service entry of the element
# ------------------------------------------------------------------------------------------------

def _columns(table: str, *cols: int, scale: bool = False, after: Callable | None = None) -> Callable:
    """Set (``scale``: multiply) columns ``cols`` of ``table`` at the selected rows to the value, a
    pair giving one value per column; then ``after`` (the rows of every in-service entry) says what
    is wrong, if anything."""
    def change(case, rows, every, value):
        t = case.tables[table]
        for col, v in zip(cols, value if isinstance(value, tuple) else (value,) * len(cols)):
            t[rows, col] = t[rows, col] * v if scale else v
        return after(t[every]) if after else None
    return change


def _voltage_order(bus: np.ndarray) -> str | None:
    if np.any(bus[:, mp.VMIN] < 0) or np.any(bus[:, mp.VMIN] > bus[:, mp.VMAX]):
        return "leaves vmin above vmax (or below 0) at some bus"
    return None


def _q_order(gen: np.ndarray) -> str | None:
    return "leaves Qmin above Qmax at some generator" if np.any(gen[:, mp.QMIN] > gen[:, mp.QMAX]) else None


def _limit(rate: np.ndarray, base: float) -> np.ndarray:
    """The limit the network reads from RATE_A (p.u.; 0: MATPOWER's "unlimited")."""
    return np.abs(rate) / base


def _scale_rates(case, rows, every, s: float) -> str | None:
    """RATE_A times ``s``; refused where a limit would underflow to 0, MATPOWER's "unlimited"."""
    br = case.tables["branch"]
    before, scaled = br[rows, mp.RATE_A], br[rows, mp.RATE_A] * s
    limited = np.isfinite(_limit(before, case.base_mva)) & (_limit(before, case.base_mva) > 0)
    lost = np.flatnonzero(limited & (_limit(scaled, case.base_mva) <= 0))
    if lost.size:
        return (f"scales the limit of branch row {int(rows[lost[0]]) + 1} to 0, which MATPOWER reads as "
                f"unlimited; expected a larger factor")
    br[rows, mp.RATE_A] = scaled
    return None


def _drop_line_limits(case, rows, every, _) -> None:
    case.tables["branch"][rows, mp.RATE_A] = 0.0  # MATPOWER's "unlimited"


def _linear_cost(case, rows, every, _) -> None:
    """Zero the polynomial costs' coefficients above the linear one (gencost row r is gen row r's)."""
    gc = case.tables["gencost"]
    for r in rows:
        n = int(gc[r, mp.NCOST])  # coefficients from the highest degree down, from column COST
        if int(gc[r, mp.MODEL]) == mp.POLYNOMIAL and n > 2:
            gc[r, mp.COST:mp.COST + n - 2] = 0.0


# ------------------------------------------------------------------------------------------------
# the kinds
# ------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Kind:
    """A kind of modification: the ``element`` whose entries it changes (``"bus"``, ``"gen"`` or
    ``"branch"``, selected by ``buses``, ``gens`` or ``branches``), the ``check`` of its value
    (value, where) -> the value to apply, and its ``change`` to the MATPOWER tables (case, rows,
    every, value) -> what is wrong with the result or None (module comments above)."""

    element: str
    check: Callable
    change: Callable
    doc: str


#: Every kind of modification, by its key (a new kind is one entry here, and its test).
KINDS: dict[str, Kind] = {
    "load": Kind("bus", _scale, _columns("bus", mp.PD, mp.QD, scale=True), "scale every load's P and Q by s"),
    "load_p": Kind("bus", _scale, _columns("bus", mp.PD, scale=True), "scale every load's P by s"),
    "load_q": Kind("bus", _scale, _columns("bus", mp.QD, scale=True), "scale every load's Q by s"),
    "vm": Kind("bus", _pair, _columns("bus", mp.VMIN, mp.VMAX, after=_voltage_order),
               "set the voltage bounds to [lo, hi] (p.u.)"),
    "vmin": Kind("bus", _number, _columns("bus", mp.VMIN, after=_voltage_order), "set the voltage lower bound"),
    "vmax": Kind("bus", _number, _columns("bus", mp.VMAX, after=_voltage_order), "set the voltage upper bound"),
    "vm_scale": Kind("bus", _scale_pair, _columns("bus", mp.VMIN, mp.VMAX, scale=True, after=_voltage_order),
                     "[a, b]: multiply vmin by a and vmax by b"),
    "qmin": Kind("gen", _number, _columns("gen", mp.QMIN, after=_q_order), "set generators' Qmin (MVAr)"),
    "qmax": Kind("gen", _number, _columns("gen", mp.QMAX, after=_q_order), "set generators' Qmax (MVAr)"),
    "pg_scale": Kind("gen", _scale, _columns("gen", mp.PMIN, mp.PMAX, scale=True),
                     "scale generators' Pmin and Pmax by s"),
    "qg_scale": Kind("gen", _scale, _columns("gen", mp.QMIN, mp.QMAX, scale=True),
                     "scale generators' Qmin and Qmax by s"),
    "rate": Kind("branch", _limit_scale, _scale_rates,
                 "scale line limits (RATE_A) by s > 0 (unlimited lines stay unlimited)"),
    "drop_line_limits": Kind("branch", _true, _drop_line_limits, "true: no thermal limits"),
    "linear_cost": Kind("gen", _true, _linear_cost, "true: keep only the constant and linear cost terms"),
}


# ------------------------------------------------------------------------------------------------
# applying them
# ------------------------------------------------------------------------------------------------

def _where(i: int, key: str) -> str:
    return f"modify[{i}].{key}"


def _shown(values, n: int = 8) -> str:
    """At most ``n`` of ``values`` for an error message, with the count of the rest."""
    values = list(values)
    more = f", ... ({len(values) - n} more)" if len(values) > n else ""
    return "[" + ", ".join(str(v) for v in values[:n]) + more + "]"


def _selected(net, mod: Mapping, i: int, element: str) -> tuple[np.ndarray, np.ndarray]:
    """(the file rows of the ``element`` ("bus", "gen", "branch") entries a modification selects,
    the file rows of every in-service entry of ``element``)."""
    key = _SELECTOR[element]
    every = {"bus": net.bus_rows, "gen": net.gen_rows, "branch": net.branch_rows}[element]
    others = [s for s in SELECTORS if s in mod and s != key]
    if others:
        raise ConfigError(f"{_where(i, others[0])}: this modification acts on {element} entries; select them with {key}")
    if key not in mod:
        return every, every
    want = [int(x) for x in np.atleast_1d(mod[key])]
    if element == "bus":
        lookup = {int(b): k for k, b in enumerate(net.bus_ids)}
    else:
        lookup = {int(r) + 1: k for k, r in enumerate(every)}
    bad = [x for x in want if x not in lookup]
    if bad:
        raise ConfigError(f"{_where(i, key)}={_shown(want)}: {element} {bad[0]} is not in {net.name}"
                          f"{f' ({len(bad)} of the {len(want)} given are not)' if len(bad) > 1 else ''}")
    return every[np.array([lookup[x] for x in want], dtype=int)], every


def _apply(case, net, key: str, value, mod: Mapping, i: int) -> None:
    """Modification ``key: value`` of ``mod`` (the ``i``-th) on ``case``'s tables (``net``: the
    network they give, for the selection)."""
    kind, where = KINDS[key], _where(i, key)
    checked = kind.check(value, where)
    rows, every = _selected(net, mod, i, kind.element)
    problem = kind.change(case, rows, every, checked)
    if problem:
        raise ConfigError(f"{where}={value!r}: {problem}")


def _fmt(x) -> str:
    """A value in a label: numbers as ``%g``, anything else (not yet checked) as its text."""
    return f"{x:g}" if isinstance(x, (int, float)) and not isinstance(x, bool) else str(x)


def label(mods: list[dict]) -> str:
    """A short, file-name-safe label of ``mods`` (``vm0.9_1.1+load0.9``)."""
    parts = []
    for mod in mods:
        for k, v in mod.items():
            if k in SELECTORS:
                continue
            val = "_".join(_fmt(x) for x in v) if isinstance(v, (list, tuple)) else ("" if v is True else _fmt(v))
            parts.append(f"{k}{val}")
    return re.sub(r"[^A-Za-z0-9._-]", "", "+".join(parts))[:60]


@functools.cache
def _yaml_loader():
    """PyYAML's safe loader with YAML 1.2's floats (``1e-3``, ``2E5``: text under YAML 1.1), so that
    ``--modify`` reads numbers as Hydra's overrides of a run do."""
    import yaml

    class Loader(yaml.SafeLoader):
        pass

    Loader.add_implicit_resolver(
        "tag:yaml.org,2002:float",
        re.compile(r"^[-+]?(?:[0-9][0-9_]*)?\.?[0-9_]*(?:[eE][-+]?[0-9]+)$|^[-+]?(?:[0-9][0-9_]*)\.[0-9_]*$"
                   r"|^[-+]?\.[0-9_]+$|^[-+]?\.(?:inf|Inf|INF)$|^\.(?:nan|NaN|NAN)$"),
        list("-+0123456789."))
    return Loader


def normalise(mods) -> list[dict]:
    """``mods`` (None, a list of mappings, or its JSON/YAML text) as a list of plain dicts; a key
    that is no modification raises :class:`ConfigError` naming the nearest one."""
    if mods is None or mods == "" or (isinstance(mods, Sequence) and not isinstance(mods, str) and not len(mods)):
        return []
    if isinstance(mods, str):
        text = mods
        import yaml
        try:
            mods = yaml.load(text, Loader=_yaml_loader())
        except yaml.YAMLError as exc:
            raise ConfigError(f"modify={text!r}: not a YAML/JSON list ({str(exc).splitlines()[0]})") from None
        if not isinstance(mods, (Mapping, list)):
            raise ConfigError(f"modify={text!r}: expected a list of modifications such as '[{{load: 1.1}}]' "
                              f"(or one mapping '{{load: 1.1}}'), not a single {type(mods).__name__}")
    if isinstance(mods, Mapping):
        mods = [mods]
    if not isinstance(mods, Sequence) or isinstance(mods, (str, bytes)):
        raise ConfigError(f"modify={mods!r}: expected a list of modifications such as [{{load: 1.1}}]")
    out = []
    for i, mod in enumerate(mods):
        try:
            from omegaconf import OmegaConf
            mod = OmegaConf.to_container(mod) if OmegaConf.is_config(mod) else mod
        except ImportError:
            pass
        if not isinstance(mod, Mapping) or not mod:
            raise ConfigError(f"modify[{i}]={mod!r}: expected a mapping such as {{vm: [0.9, 1.1]}}")
        for k in mod:
            if k not in KINDS and k not in SELECTORS:
                import difflib
                near = difflib.get_close_matches(str(k), (*KINDS, *SELECTORS), n=1)
                raise ConfigError(f"modify[{i}].{k}: unknown modification"
                                  f"{f' (did you mean {near[0]}?)' if near else ''}; valid: {', '.join(KINDS)}")
        if not any(k in KINDS for k in mod):
            raise ConfigError(f"modify[{i}]={dict(mod)!r}: names elements but no change; valid: {', '.join(KINDS)}")
        out.append(json.loads(json.dumps(dict(mod))))
    return out


def apply_modifications(net, mods):
    """A copy of ``net`` with ``mods`` applied (``net`` itself when there are none): each
    modification changes a copy of the parsed case's tables, and the network is built (and
    validated) once from them."""
    mods = normalise(mods)
    if not mods:
        return net
    if net.case is None:
        raise NetworkError(f"{net.name}: no parsed case to modify (a network built by from_case has one)")
    case = copy.deepcopy(net.case)
    for i, mod in enumerate(mods):
        for k, v in mod.items():
            if k not in SELECTORS:
                _apply(case, net, k, v, mod, i)
    case.modifications = [*case.modifications, *(f"acopfbench modify: {json.dumps(m)}" for m in mods)]
    out = from_case(case)  # the network exactly as its (modified) tables give it
    out.source, out.warnings = net.source, list(net.warnings)
    out.modified_from = net.modified_from or net.name
    out.modifications = [*net.modifications, *mods]
    out.name = f"{net.name}+{label(mods)}"
    return out
