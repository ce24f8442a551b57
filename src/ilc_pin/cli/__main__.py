"""``python -m ilc_pin.cli``: the same as the ``ilc-pin`` console script."""

import sys

from .main import main

sys.exit(main())
