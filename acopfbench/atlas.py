"""``python -m acopfbench.atlas``: :mod:`acopfbench.app.atlas` (see ``acopfbench.COMMANDS``)."""

from acopfbench.app.atlas import main

if __name__ == "__main__":
    raise SystemExit(main())
