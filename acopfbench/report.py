"""``python -m acopfbench.report``: :mod:`acopfbench.app.report` (see ``acopfbench.COMMANDS``)."""

from acopfbench.app.report import main

if __name__ == "__main__":
    raise SystemExit(main())
