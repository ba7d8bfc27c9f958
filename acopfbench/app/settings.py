"""The entry points' settings pass, before any network is read or dataset built: no key that the
schema (:mod:`acopfbench.app.schema`) does not know, then every value
(:func:`acopfbench.bench.settings.check_run_settings`, :func:`~acopfbench.bench.settings.check_run_values`).

Hydra refuses an unknown key given as ``key=value``, but a key added with ``+key=value`` or
``++key=value`` (the form Hydra's own error message suggests) passes its struct check: such a key
is refused here, with the nearest known key named.  Free-form values a user wants kept with a run
(a note, a tag) go under ``extra`` (``++extra.note=baseline``): recorded in the run's config and
its MLflow params, never read by the code.  The other mappings whose keys are free by design:
``solver.ipopt`` (IPOPT's options, checked against IPOPT itself), ``method`` (the method's
parameters, checked by its class: :func:`acopfbench.learning.method_params.check_method`),
``data.sampler`` and ``data.test_sampler`` (checked by the sampler's class), ``data.topology``
(checked by the topology's class), ``case_defaults``
(network names) and ``grid`` (an experiment's jobs).
"""

from __future__ import annotations

import functools

from omegaconf import DictConfig, OmegaConf

from acopfbench.core.checks import nearest
from acopfbench.core.errors import ConfigError

#: Config paths whose keys no schema fixes (see the module docstring).
FREE_FORM = ("extra", "solver.ipopt", "case_defaults", "grid", "hydra", "data.sampler", "data.test_sampler",
             "data.topology", "method")

#: Settings that moved: the old key -> the new one (an old key is refused naming the new).
RENAMED = {"data.variation": "data.sampler.variation"}


def renamed_line(key: str) -> str | None:
    """The one-line refusal of a key that moved (:data:`RENAMED`), else None."""
    new = RENAMED.get(key)
    if new is None:
        return None
    return (f"{key} is now {new} (the load samplers, conf/data/sampler/: data/sampler=uniform_per_bus "
            f"{new}=..., or data/sampler=glocal|per_load_uniform|profile)")


@functools.lru_cache(maxsize=None)
def schema_keys(schema) -> tuple[str, ...]:
    """Every dotted key of the structured ``schema`` (a dataclass), mappings of free keys excluded."""
    return tuple(sorted(_keys(OmegaConf.structured(schema), "")))


def _keys(node, prefix: str) -> set[str]:
    out: set[str] = set()
    for k in node.keys():
        key = f"{prefix}{k}"
        if key in FREE_FORM:
            out.add(key)
            continue
        v = node._get_node(k)
        if isinstance(v, DictConfig) and not v._is_none() and not v._is_missing():
            out |= _keys(v, key + ".") or {key}
        else:
            out.add(key)
    return out


def unknown_keys(cfg, schema) -> list[str]:
    """The dotted keys of ``cfg`` that ``schema`` does not know (added with ``+``/``++``)."""
    known = set(schema_keys(schema))
    found: list[str] = []

    def walk(node, prefix: str) -> None:
        for k in node.keys():
            key = f"{prefix}{k}"
            if key in FREE_FORM:
                continue
            v = node._get_node(k)
            if isinstance(v, DictConfig) and not v._is_none() and not v._is_missing() and \
                    any(s.startswith(key + ".") for s in known):
                walk(v, key + ".")
            elif key not in known:
                found.append(key)
    walk(cfg, "")
    return found


def check_known_keys(cfg, schema) -> None:
    """Refuse the first key of ``cfg`` that ``schema`` does not know, naming the nearest known one
    and where free-form values go."""
    bad = unknown_keys(cfg, schema)
    if not bad:
        return
    key = bad[0]
    if renamed_line(key):
        raise ConfigError(renamed_line(key))
    value = OmegaConf.select(cfg, key)
    hit = nearest(key, schema_keys(schema))
    near = f"; did you mean {hit}?" if hit else ""
    raise ConfigError(f"{key}={value!r}: no such setting{near} (keys added with + or ++ must be settings of "
                      f"the schema, acopfbench/app/schema.py; a free-form value goes under extra: "
                      f"++extra.{key.rsplit('.', 1)[-1]}=...)")


def check_run_config(cfg) -> None:
    """The whole settings pass of a run's composed config (see the module docstring)."""
    from acopfbench.app.schema import RunConfig
    from acopfbench.bench.settings import check_run
    check_known_keys(cfg, RunConfig)
    check_run(cfg)
