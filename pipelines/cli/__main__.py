"""``python -m pipelines.cli.main``: the ``hst`` command line."""
import sys

from pipelines.cli.main import main

sys.exit(main())
