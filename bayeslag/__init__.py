"""bayeslag: Bayesian tests of modified photon dispersion relations with gamma-ray time lags.

Importing the package turns on JAX's float64 mode (in :mod:`bayeslag._internal.config`, the one
place that does it). The physics layer is importable without numpyro or matplotlib.
"""

from bayeslag._internal import config  # noqa: F401  (float64 before anything touches JAX)
from bayeslag._internal.config import Float64Error, require_x64
from bayeslag.cards import CardError, DispersionCard, Term, available, load, load_file
from bayeslag.physics import (
    DEFAULT_COSMOLOGY,
    PLANCK_ENERGY_GEV,
    Cosmology,
    delay,
    kappa_basis,
    kappa_star,
    lambda_from_scale,
    lambda_planck,
    scale_from_lambda,
)

__version__ = "0.1.0"

__all__ = [
    "DEFAULT_COSMOLOGY",
    "PLANCK_ENERGY_GEV",
    "CardError",
    "Cosmology",
    "DispersionCard",
    "Float64Error",
    "Term",
    "__version__",
    "available",
    "delay",
    "kappa_basis",
    "kappa_star",
    "lambda_from_scale",
    "lambda_planck",
    "load",
    "load_file",
    "require_x64",
    "scale_from_lambda",
]
