"""``python -m fin_env.cli``: the ``fin-env`` command."""

import sys

from fin_env.cli import main

sys.exit(main())
