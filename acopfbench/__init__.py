"""acopfbench: a benchmark suite for learning to solve the AC optimal power flow.

It reproduces and extends Zhang & Zhang, "Learning to Solve the AC Optimal Power Flow via a
Lagrangian Approach": labelled local/global ACOPF datasets with convex-relaxation certificates, and
a warm-start harness comparing learned starts under identical, logged IPOPT settings.

The package is layered; each subpackage is one layer and imports only from the layers below it
(``tests/test_layers.py`` holds the order):

    app        entry points: Hydra schemas, command-line tools, exit statuses
    bench      one run: method x dataset -> harness -> metrics, tracked
    reporting  REPORT.md, ATLAS.md and figures from tracked runs
    tracking   MLflow runs, provenance, sweeps
    learning   torch models and the warm-start methods
    data       labelled datasets: spec, labels, cache store, training sets
    discovery  the search for every local optimum
    certify    convex relaxations and rigorous lower bounds
    opf        ACOPF, partial Lagrangian, power flow, starts (CasADi/IPOPT)
    grid       MATPOWER files in and out, the Network, bundled cases
    core       errors, tolerances, progress, thread settings

The command modules keep their short names for ``python -m``: ``python -m acopfbench.solve`` runs
:mod:`acopfbench.app.solve` (likewise ``discover``, ``build_data``, ``export``, ``report``, ``atlas``,
``main_job``): each is a module of a few lines here, ``acopfbench/<command>.py``, above the app
layer; :data:`COMMANDS` maps each to the module it runs.

Importing the package (or any module of it) sets nothing: the entry points set one solver thread
per process (:mod:`acopfbench.core.threads`).  :data:`__version__` is
:data:`acopfbench.core.versions.__version__`.
"""

from acopfbench.core.versions import __version__

#: ``python -m acopfbench.<name>`` (the module ``acopfbench/<name>.py``) -> the module it runs
COMMANDS = {name: f"acopfbench.app.{name}" for name in
            ("solve", "discover", "build_data", "export", "report", "atlas", "main_job")}

__all__ = ["COMMANDS", "__version__"]
