"""``python -m lcgp_gtsam``: the same as the ``lcgp`` command."""

import sys

from lcgp_gtsam.cli import main

sys.exit(main())
