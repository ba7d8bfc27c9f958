"""The entry points: Hydra schemas, the command-line tools and how each ends (the only layer that
turns an exception into an exit status).

May import: every layer.  Public names (imported on first use): see :data:`__all__`.
"""

from acopfbench.core.lazy import exports

__all__, __getattr__, __dir__ = exports(__name__, {
    'schema': ['RunConfig', 'register'],
    'cli': ['run_entry', 'with_case', 'EXIT_INPUT_ERROR'],
})
