"""acopfbench-nn: the nearest-neighbour warm start as an acopfbench method plugin.

Kept light on purpose: acopfbench imports this package (to find ``conf``) whenever it composes a
configuration; the method itself is in :mod:`acopfbench_nn.method`, imported only when it runs.
"""

__version__ = "0.1.0"
