"""``python -m acopfbench.solve``: :mod:`acopfbench.app.solve` (see ``acopfbench.COMMANDS``)."""

from acopfbench.app.solve import main

if __name__ == "__main__":
    raise SystemExit(main())
