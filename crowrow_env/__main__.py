"""``python -m crowrow_env ...`` is the ``crowrow`` command."""

import sys

from crowrow_env.study.cli import main

sys.exit(main())
