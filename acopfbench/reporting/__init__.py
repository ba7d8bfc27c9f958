"""Tables and figures from tracked runs: REPORT.md and the paper's figures, the intervals over seeds,
the claims, the local-optima atlas, the scale figure and the regime map (global rates against the
load factor).

May import: ``core`` to ``tracking``.  Public names (imported on first use): see :data:`__all__`.
"""

from acopfbench.core.lazy import exports

__all__, __getattr__, __dir__ = exports(__name__, {
    'paper_report': ['generate', 'load_runs'],
    'intervals': ['aggregate', 'interval'],
    'atlas_table': ['markdown'],
})
