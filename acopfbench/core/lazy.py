"""Lazy re-exports for the layers' ``__init__`` modules: ``from acopfbench.opf import ACOPF`` works,
and importing one module of a layer (``acopfbench.opf.start``) does not import all the others."""

from __future__ import annotations

import importlib


def exports(package: str, names: dict[str, list[str]]):
    """``(__all__, __getattr__, __dir__)`` for ``package``, whose public ``names`` are given per
    submodule (``{"acopf": ["ACOPF", "SolveResult"]}``); each submodule is imported on first use."""
    where = {name: f"{package}.{module}" for module, ns in names.items() for name in ns}

    def __getattr__(name: str):
        if name not in where:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(where[name]), name)

    def __dir__():
        return sorted(where)

    return sorted(where), __getattr__, __dir__
