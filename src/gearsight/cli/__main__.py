"""``python -m gearsight.cli``: the same as the ``gearsight`` command."""

import sys

from gearsight.cli import main

sys.exit(main())
