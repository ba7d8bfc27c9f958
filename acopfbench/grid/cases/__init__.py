"""Bundled networks and the name registry.

=========  ==================  ==============================================================
name       file                network
=========  ==================  ==============================================================
``22``     case22loop.m        Bukhsh et al.'s 22-bus loop, loads x2.15 applied (22 buses, 11 gens)
``39``     case39.m            MATPOWER's standard case39 (New England)
``118``    case118mod.m        Bukhsh et al.'s case118mod: generator Qmax, Qmin, Pmax x7 applied
=========  ==================  ==============================================================

The files here are written by :func:`regenerate` from the public originals with the modification
statements already applied; each has a header naming source and modification.  Any other
MATPOWER file is loaded by path.
"""

from __future__ import annotations

import logging
from pathlib import Path

from acopfbench.core.errors import InputError
from acopfbench.grid.matpower import read_case, write_case
from acopfbench.grid.network import Network, from_case

HERE = Path(__file__).resolve().parent
log = logging.getLogger(__name__)

#: registry name -> (bundled file, source description, modification description)
BUNDLED: dict[str, tuple[str, str, str]] = {
    "case22loop": (
        "case22loop.m",
        "W. A. Bukhsh, A. Grothey, K. McKinnon, P. Trodden, 'Local Solutions of the Optimal Power Flow "
        "Problem', IEEE Trans. Power Systems 28(4), 2013; LocalOpt archive file case22loop.m "
        "(via aoustry/SDP-MILP4OPF data/benchmark_godard/case22loop.m)",
        "the file's own statements after its tables applied: bus Pd and Qd multiplied by 2.15",
    ),
    "case39": (
        "case39.m",
        "MATPOWER case39 (39-bus New England system), MATPOWER 7 distribution "
        "(via aoustry/SDP-MILP4OPF data/benchmark_godard/case39.m)",
        "none",
    ),
    "case118mod": (
        "case118mod.m",
        "W. A. Bukhsh et al. (2013), LocalOpt archive file case118mod.m "
        "(via aoustry/SDP-MILP4OPF data/benchmark_godard/case118mod.m)",
        "the file's own statements after its tables applied: generator Qmax, Qmin and Pmax multiplied by 7",
    ),
}

ALIASES: dict[str, str] = {"22": "case22loop", "39": "case39", "118": "case118mod"}


class UnknownCaseError(InputError):
    pass


def valid_names() -> list[str]:
    return sorted(ALIASES) + sorted(BUNDLED)


def resolve(name_or_path: str | int) -> Path:
    """Path of the network ``name_or_path`` names: a file that exists there is the user's file,
    always (``case22loop.m`` in the working directory is that file, not the bundled network of the
    same name); otherwise a bundled network by alias or name (``22``, ``case22loop``,
    ``case22loop.m``); otherwise :class:`UnknownCaseError`."""
    given = str(name_or_path)
    p = Path(given).expanduser()
    if p.is_file():
        return p
    key = ALIASES.get(given, given)
    stem = key[:-2] if key.endswith(".m") and key[:-2] in BUNDLED else key
    if stem in BUNDLED and "/" not in given:
        return HERE / BUNDLED[stem][0]
    if p.suffix == ".m" or "/" in given:
        raise UnknownCaseError(f"case file {str(p)!r} does not exist")
    raise UnknownCaseError(
        f"unknown case {key!r}; valid: {', '.join(valid_names())}, or a path to a MATPOWER .m file")


def is_bundled(path: Path) -> bool:
    """Whether ``path`` (from :func:`resolve`) is one of the bundled files."""
    return Path(path).resolve().parent == HERE


def load_case(name_or_path: str | int) -> Network:
    """The :class:`Network` of a registry name (``22``, ``39``, ``118``, ``case22loop``, ...) or a
    path (:func:`resolve`: an existing file first); logs which of the two it took."""
    path = resolve(name_or_path)
    net = from_case(read_case(path))
    if is_bundled(path):
        net.name = path.stem
        log.info("case %r: the bundled network %s (%s)", str(name_or_path), path.stem, path)
    else:
        log.info("case %r: the file %s", str(name_or_path), path.resolve())
    return net


def case_defaults(name: str) -> dict:
    """The paper's dataset size and load variation of network ``name`` (``n_samples``,
    ``variation``), read from ``case_defaults`` of the primary config ``conf/config.yaml`` (their
    one definition, which runs compose); ``{}`` for a network it does not list.  For scripts
    that build datasets without composing a run's config (the benchmarks)."""
    from omegaconf import OmegaConf

    from acopfbench.core.confpath import config_path

    where = config_path()
    if where.startswith("pkg://"):
        from importlib.resources import files
        cfg = OmegaConf.create(files("acopfbench.conf").joinpath("config.yaml").read_text())
    else:
        cfg = OmegaConf.load(Path(where) / "config.yaml")
    key = ALIASES.get(str(name), str(name))
    return dict(OmegaConf.to_container(cfg.case_defaults).get(key) or {})


def regenerate(shared_cases: str | Path) -> list[Path]:
    """Maintainer tool: rewrite the bundled files from the originals in ``shared_cases``
    (the folder holding ``bukhsh/``); returns the written paths."""
    shared_cases = Path(shared_cases)
    sources = {"case22loop": "bukhsh/case22loop.m", "case39": "bukhsh/base_matpower/case39.m",
               "case118mod": "bukhsh/case118mod.m"}
    out = []
    for name, rel in sources.items():
        fname, source, modification = BUNDLED[name]
        case = read_case(shared_cases / rel)
        header = (f"{name}: bundled with acopfbench.\nSource: {source}.\nModification: {modification}.\n"
                  f"Network parameters as published; rewritten by acopfbench.grid.cases.regenerate().")
        write_case(case, HERE / fname, header)
        out.append(HERE / fname)
    return out
