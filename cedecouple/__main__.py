"""``python -m cedecouple COMMAND ...``: the same as the ``cedecouple`` command."""

import sys

from .cli.main import main

sys.exit(main())
