"""``python -m acopfbench.build_data``: :mod:`acopfbench.app.build_data` (see ``acopfbench.COMMANDS``)."""

from acopfbench.app.build_data import main

if __name__ == "__main__":
    raise SystemExit(main())
