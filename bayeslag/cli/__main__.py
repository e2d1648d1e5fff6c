"""``python -m bayeslag.cli``."""

import sys

from bayeslag.cli.main import main

sys.exit(main())
