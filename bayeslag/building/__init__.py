"""Building source cards from data: emission-time templates from photon arrival times.

* :mod:`bayeslag.building.templates` — :func:`build_template` (kernel density, Bayesian blocks
  or a maximum-likelihood fit of pulses, optionally corrected for a time-dependent exposure).
"""

from bayeslag.building.templates import TemplateBuildError, build_template

__all__ = ["TemplateBuildError", "build_template"]

# issue 13 (source build): selection, spectra, background, card writer and pipeline.
from bayeslag.building.background import BackgroundEstimate
from bayeslag.building.cardio import card_toml, write_card
from bayeslag.building.pipeline import (
    BuildConfig,
    BuildResult,
    build_source,
    write_build,
)
from bayeslag.building.selection import BuildError, read_source_events
from bayeslag.building.spectra import SpectralFit, fit_spectrum

__all__ += ["BackgroundEstimate", "BuildConfig", "BuildError", "BuildResult",
            "SpectralFit", "build_source", "card_toml", "fit_spectrum", "read_source_events",
            "write_build", "write_card"]
