"""``python -m master.cli``: the ``aefmu`` command."""
import sys

from master.cli.main import main

sys.exit(main())
