"""Workflows: one function per result folder, writing outputs and provenance atomically.

:func:`run_fit` (``bayeslag fit``), :func:`run_compare` (``bayeslag compare``) and
:func:`reproduce` (``bayeslag reproduce``) each take parsed inputs, run the library and write
one folder through :mod:`bayeslag._internal.jsonio`. The command line (:mod:`bayeslag.cli`)
parses arguments and calls them; :mod:`bayeslag` offers them as its top-level entry points.
"""

from bayeslag.workflows.compare import run_compare
from bayeslag.workflows.fit import merge_priors, run_fit
from bayeslag.workflows.reproduce import QUICK, reproduce

__all__ = ["QUICK", "merge_priors", "reproduce", "run_compare", "run_fit"]
