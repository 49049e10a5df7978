"""``python -m wheelset_monitor VERB ...``: the ``wheelset-monitor`` command line."""

import sys

from .cli.main import main

sys.exit(main())
