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
``main_job``); :data:`COMMANDS` maps each to its module.
"""

import importlib.abc
import importlib.util
import sys

__version__ = "0.1.0"

from acopfbench.core.threads import one_thread_per_process  # noqa: E402

one_thread_per_process()

#: ``python -m acopfbench.<name>`` -> the module it runs
COMMANDS = {name: f"acopfbench.app.{name}" for name in
            ("solve", "discover", "build_data", "export", "report", "atlas", "main_job")}


class _CommandFinder(importlib.abc.MetaPathFinder):
    """Finds ``acopfbench.<command>`` (for ``python -m``) as the file of ``acopfbench.app.<command>``."""

    def find_spec(self, fullname, path=None, target=None):
        if not fullname.startswith("acopfbench.") or fullname[len("acopfbench."):] not in COMMANDS:
            return None
        real = importlib.util.find_spec(COMMANDS[fullname[len("acopfbench."):]])
        return importlib.util.spec_from_file_location(fullname, real.origin)


if not any(isinstance(f, _CommandFinder) for f in sys.meta_path):
    sys.meta_path.append(_CommandFinder())
