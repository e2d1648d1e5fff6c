"""The instrument response in the lag likelihood (DL3 data: effective area, dispersion, GTIs).

* :mod:`bayeslag.irf.dl3` — reading the run IRFs (gammapy) and headers/GTIs (astropy);
* :mod:`bayeslag.irf.exposure` — exposure segments A_j(E) ℓ_j in time (zenith through each
  run, GTIs, live time), dispersions, :func:`band_exposure`;
* :mod:`bayeslag.irf.likelihood` — :class:`IRFSourceModel`, :class:`IRFData` and the
  exactly normalised likelihood in (t, E');
* :mod:`bayeslag.irf.simulate` — DL3-like simulated data (10 % migration, moving threshold,
  GTIs with a gap, background);
* :mod:`bayeslag.irf.limits` — :func:`irf_lag_limits`, the 3.84 limits with IRFs (one data
  set or several, summing −2 ln L);
* :mod:`bayeslag.irf.runs` — :func:`irf_sources_per_run`: one data set per DL3 run, each with
  its own window and exposure-corrected template (the real-data path).
"""

from bayeslag.irf.dl3 import HESS_SITE, IRFFileError, RunIRF, read_run_irf, read_run_irfs
from bayeslag.irf.exposure import (
    ExposureModel,
    GaussianLogDispersion,
    band_exposure,
    exposure_from_functions,
    exposure_from_runs,
    log_gauss_legendre,
    segment_edges,
    source_zenith_deg,
)
from bayeslag.irf.likelihood import (
    IRFData,
    IRFSource,
    IRFSourceModel,
    clip_exposure,
    irf_event_data,
    irf_log_density_mu,
    irf_neg2_log_likelihood_mu,
    irf_profile_function,
    irf_signal_normalisation,
    irf_signal_normalisation_segments,
    irf_source,
    irf_source_from_exposure,
    segment_edge_weights,
)
from bayeslag.irf.runs import RunDataSet, irf_sources_per_run, run_exposure

__all__ = [
    "HESS_SITE",
    "ExposureModel",
    "GaussianLogDispersion",
    "IRFData",
    "IRFFileError",
    "IRFSource",
    "IRFSourceModel",
    "RunDataSet",
    "RunIRF",
    "band_exposure",
    "clip_exposure",
    "exposure_from_functions",
    "exposure_from_runs",
    "irf_event_data",
    "irf_log_density_mu",
    "irf_neg2_log_likelihood_mu",
    "irf_profile_function",
    "irf_signal_normalisation",
    "irf_signal_normalisation_segments",
    "irf_source",
    "irf_source_from_exposure",
    "irf_sources_per_run",
    "log_gauss_legendre",
    "read_run_irf",
    "read_run_irfs",
    "run_exposure",
    "segment_edge_weights",
    "segment_edges",
    "source_zenith_deg",
]
