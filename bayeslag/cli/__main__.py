"""``python -m bayeslag.cli``."""

from bayeslag.cli.main import console_main

console_main()
