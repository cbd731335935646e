"""``python -m crowdnav_mif ...``: the same as the ``crowdnav-mif`` console script."""

from __future__ import annotations

import sys

from crowdnav_mif.cli import main

if __name__ == "__main__":
    sys.exit(main())
