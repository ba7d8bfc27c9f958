"""Network modifications as configuration: a case plus a list of changes of the kinds the Bukhsh et
al. archive uses to make its variants, so that a variant needs no edited file.

Each modification is a one-key mapping (several keys in one mapping apply in the order written),
values in MATPOWER's units (MW, MVAr, p.u. voltages, as in the file), optionally restricted to
some elements by ``buses`` (bus numbers), ``gens`` (1-based rows of ``mpc.gen``) or ``branches``
(1-based rows of ``mpc.branch``):

============================  =================================================================
``load: s``                   scale every load's P and Q by ``s`` (``load_p``, ``load_q``: one of them)
``vm: [lo, hi]``              set the voltage bounds (``vmin: lo``, ``vmax: hi``: one side)
``vm_scale: [a, b]``          multiply vmin by ``a`` and vmax by ``b``
``qmin: q``, ``qmax: q``      set generators' Q bounds (MVAr)
``pg_scale: s``               scale generators' Pmin and Pmax by ``s`` (``qg_scale``: Qmin, Qmax)
``rate: s``                   scale line limits (RATE_A) by ``s > 0`` (unlimited lines stay unlimited)
``drop_line_limits: true``    no thermal limits
``linear_cost: true``         keep only the constant and linear cost terms
============================  =================================================================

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
from collections.abc import Mapping, Sequence

import numpy as np

from acopfbench.core.errors import ConfigError
from acopfbench.grid.network import from_case

SELECTORS = ("buses", "gens", "branches")
KINDS = ("load", "load_p", "load_q", "vm", "vmin", "vmax", "vm_scale", "qmin", "qmax", "pg_scale", "qg_scale",
         "rate", "drop_line_limits", "linear_cost")


def _where(i: int, key: str) -> str:
    return f"modify[{i}].{key}"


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


def _shown(values, n: int = 8) -> str:
    """At most ``n`` of ``values`` for an error message, with the count of the rest."""
    values = list(values)
    more = f", ... ({len(values) - n} more)" if len(values) > n else ""
    return "[" + ", ".join(str(v) for v in values[:n]) + more + "]"


def _number(value, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        raise ConfigError(f"{where}={value!r}: expected a finite number")
    return float(value)


def _pair(value, where: str, check=_number) -> tuple[float, float]:
    if not isinstance(value, Sequence) or isinstance(value, str) or len(value) != 2:
        raise ConfigError(f"{where}={value!r}: expected a pair [low, high]")
    return check(value[0], where), check(value[1], where)


def _selected(net, mod: Mapping, i: int, element: str) -> np.ndarray:
    """Internal indices of the ``element`` ("bus", "gen", "branch") entries a modification selects."""
    key = {"bus": "buses", "gen": "gens", "branch": "branches"}[element]
    n = {"bus": net.n_bus, "gen": net.n_gen, "branch": net.n_branch}[element]
    others = [s for s in SELECTORS if s in mod and s != key]
    if others:
        raise ConfigError(f"{_where(i, others[0])}: this modification acts on {element} entries; select them with {key}")
    if key not in mod:
        return np.arange(n)
    want = [int(x) for x in np.atleast_1d(mod[key])]
    if element == "bus":
        lookup = {int(b): k for k, b in enumerate(net.bus_ids)}
        bad = [b for b in want if int(b) not in lookup]
        idx = [lookup.get(int(b), -1) for b in want]
    else:
        rows = net.gen_rows if element == "gen" else net.branch_rows
        lookup = {int(r) + 1: k for k, r in enumerate(rows)}
        bad = [r for r in want if int(r) not in lookup]
        idx = [lookup.get(int(r), -1) for r in want]
    if bad:
        raise ConfigError(f"{_where(i, key)}={_shown(want)}: {element} {bad[0]} is not in {net.name}"
                          f"{f' ({len(bad)} of the {len(want)} given are not)' if len(bad) > 1 else ''}")
    return np.array(idx, dtype=int)


def _apply_one(net, key: str, value, mod: Mapping, i: int) -> None:
    w = _where(i, key)
    base = net.base_mva
    if key in ("load", "load_p", "load_q"):
        s, b = _scale(value, w), _selected(net, mod, i, "bus")
        if key != "load_q":
            net.pd[b] = net.pd[b] * s
        if key != "load_p":
            net.qd[b] = net.qd[b] * s
    elif key in ("vm", "vmin", "vmax", "vm_scale"):
        b = _selected(net, mod, i, "bus")
        if key == "vm":
            net.vmin[b], net.vmax[b] = _pair(value, w)
        elif key == "vm_scale":
            a, c = _pair(value, w, _scale)
            net.vmin[b], net.vmax[b] = net.vmin[b] * a, net.vmax[b] * c
        else:
            getattr(net, key)[b] = _number(value, w)
        if np.any(net.vmin < 0) or np.any(net.vmin > net.vmax):
            raise ConfigError(f"{w}={value!r}: leaves vmin above vmax (or below 0) at some bus")
    elif key in ("qmin", "qmax"):
        g = _selected(net, mod, i, "gen")
        getattr(net, key)[g] = _number(value, w) / base
        if np.any(net.qmin > net.qmax):
            raise ConfigError(f"{w}={value!r}: leaves Qmin above Qmax at some generator")
    elif key in ("pg_scale", "qg_scale"):
        s, g = _scale(value, w), _selected(net, mod, i, "gen")
        lo, hi = ("pmin", "pmax") if key == "pg_scale" else ("qmin", "qmax")
        getattr(net, lo)[g] *= s
        getattr(net, hi)[g] *= s
    elif key == "rate":
        b = _selected(net, mod, i, "branch")
        s = _limit_scale(value, w)
        scaled = net.rate_a[b] * s
        lost = np.flatnonzero(np.isfinite(net.rate_a[b]) & (scaled <= 0))
        if lost.size:  # an underflow to 0 would read as MATPOWER's "unlimited"
            raise ConfigError(f"{w}={value!r}: scales the limit of branch row {int(net.branch_rows[b[lost[0]]]) + 1} "
                              f"to 0, which MATPOWER reads as unlimited; expected a larger factor")
        net.rate_a[b] = scaled
    elif key in ("drop_line_limits", "linear_cost"):
        if value is not True:
            raise ConfigError(f"{w}={value!r}: expected true")
        if key == "drop_line_limits":
            net.rate_a[_selected(net, mod, i, "branch")] = np.inf
        else:
            net.cost = net.cost.copy()
            net.cost[_selected(net, mod, i, "gen"), 2:] = 0.0


# MATPOWER columns (0-based) each modification changes in the parsed case's tables
_BUS = {"pd": 2, "qd": 3, "vmax": 11, "vmin": 12}
_GEN = {"qmax": 3, "qmin": 4, "pmax": 8, "pmin": 9}
_RATE_A = 5


def _apply_to_case(case, net, key: str, value, mod: Mapping, i: int) -> None:
    """The same modification on the parsed case's tables (MATPOWER units), so that a network file
    written from ``net.case`` is the modified network."""
    t = case.tables
    if key in ("load", "load_p", "load_q", "vm", "vmin", "vmax", "vm_scale"):
        rows = net.bus_rows[_selected(net, mod, i, "bus")]
        bus = t["bus"]
        if key in ("load", "load_p"):
            bus[rows, _BUS["pd"]] *= value
        if key in ("load", "load_q"):
            bus[rows, _BUS["qd"]] *= value
        if key == "vm":
            bus[rows, _BUS["vmin"]], bus[rows, _BUS["vmax"]] = value
        elif key == "vm_scale":
            bus[rows, _BUS["vmin"]] *= value[0]
            bus[rows, _BUS["vmax"]] *= value[1]
        elif key in ("vmin", "vmax"):
            bus[rows, _BUS[key]] = value
    elif key in ("qmin", "qmax", "pg_scale", "qg_scale"):
        rows = net.gen_rows[_selected(net, mod, i, "gen")]
        gen = t["gen"]
        if key in ("qmin", "qmax"):
            gen[rows, _GEN[key]] = value
        else:
            for c in (("pmin", "pmax") if key == "pg_scale" else ("qmin", "qmax")):
                gen[rows, _GEN[c]] *= value
    elif key in ("rate", "drop_line_limits"):
        rows = net.branch_rows[_selected(net, mod, i, "branch")]
        t["branch"][rows, _RATE_A] = t["branch"][rows, _RATE_A] * value if key == "rate" else 0.0
    elif key == "linear_cost":
        gc = t["gencost"]
        for r in net.gen_rows[_selected(net, mod, i, "gen")]:
            n = int(gc[r, 3])  # NCOST: coefficients from the highest degree down, from column 4
            if int(gc[r, 0]) == 2 and n > 2:
                gc[r, 4:4 + n - 2] = 0.0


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
                near = difflib.get_close_matches(str(k), KINDS + SELECTORS, n=1)
                raise ConfigError(f"modify[{i}].{k}: unknown modification"
                                  f"{f' (did you mean {near[0]}?)' if near else ''}; valid: {', '.join(KINDS)}")
        if not any(k in KINDS for k in mod):
            raise ConfigError(f"modify[{i}]={dict(mod)!r}: names elements but no change; valid: {', '.join(KINDS)}")
        out.append(json.loads(json.dumps(dict(mod))))
    return out


def apply_modifications(net, mods):
    """A copy of ``net`` with ``mods`` applied (``net`` itself when there are none)."""
    mods = normalise(mods)
    if not mods:
        return net
    case, net.case = net.case, None
    try:
        out = copy.deepcopy(net)
    finally:
        net.case = case
    out.case = copy.deepcopy(case) if case is not None else None
    for i, mod in enumerate(mods):
        for k, v in mod.items():
            if k not in SELECTORS:
                _apply_one(out, k, v, mod, i)
                if out.case is not None:
                    _apply_to_case(out.case, out, k, v, mod, i)
    if out.case is not None:
        out.case.modifications = [*out.case.modifications, *(f"acopfbench modify: {json.dumps(m)}" for m in mods)]
        rebuilt = from_case(out.case)  # the network exactly as its (modified) tables give it
        rebuilt.source, rebuilt.warnings = out.source, out.warnings
        out = rebuilt
    out.modified_from = net.modified_from or net.name
    out.modifications = [*net.modifications, *mods]
    out.name = f"{net.name}+{label(mods)}"
    return out
