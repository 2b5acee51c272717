"""``python -m eventgeom``: see :mod:`eventgeom.cli`."""

import sys

from .cli import main

sys.exit(main())
