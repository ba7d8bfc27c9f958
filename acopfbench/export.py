"""``python -m acopfbench.export``: :mod:`acopfbench.app.export` (see ``acopfbench.COMMANDS``)."""

from acopfbench.app.export import main

if __name__ == "__main__":
    raise SystemExit(main())
