"""``python -m acopfbench.main_job``: :mod:`acopfbench.app.main_job` (see ``acopfbench.COMMANDS``)."""

from acopfbench.app.main_job import main

if __name__ == "__main__":
    raise SystemExit(main())
