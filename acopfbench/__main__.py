"""``python -m acopfbench ...``: the ``acopfbench`` command (:mod:`acopfbench.app.main`)."""

from acopfbench.app.main import cli

if __name__ == "__main__":
    cli()
