"""``python -m acopfbench.discover``: :mod:`acopfbench.app.discover` (see ``acopfbench.COMMANDS``)."""

from acopfbench.app.discover import main

if __name__ == "__main__":
    raise SystemExit(main())
