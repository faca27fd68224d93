"""``python -m softparticles``: the ``softparticles`` command (:mod:`softparticles.cli`)."""

import sys


def entry() -> int:
    """Run the command; a Ctrl-C during the import of the CLI exits quietly with 130."""
    try:
        from .cli import main
    except KeyboardInterrupt:
        return 130
    return main()


if __name__ == "__main__":  # not on import: a Dask worker started by spawn re-imports __main__
    sys.exit(entry())
