"""One run: network -> dataset -> training set -> method -> harness -> metrics, and the tracked job
around it (how a run ends: FINISHED, FAILED or KILLED).

May import: ``core`` to ``reporting``.  Public names (imported on first use): see :data:`__all__`.
"""

from acopfbench.core.lazy import exports

__all__, __getattr__, __dir__ = exports(__name__, {
    'experiment': ['run_job', 'RunOutcome'],
    'run_data': ['dataset_spec', 'get_dataset', 'run_network'],
    'harness': ['evaluate'],
    'metrics': ['compute'],
    'settings': ['check_run_settings'],
    'tracked_job': ['tracked_run'],
})
