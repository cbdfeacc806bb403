"""``python -m akhcfs_sumo.cli``: the ``akhcfs`` command."""

import sys

from akhcfs_sumo.cli import main

if __name__ == "__main__":  # a spawned worker imports this module as __mp_main__: it must not run the command
    sys.exit(main())
