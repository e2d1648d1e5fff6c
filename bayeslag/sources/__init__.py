"""Source cards (TOML data under ``models/sources``) and the jnp math of templates and spectra.

A source card describes one flare or burst the way the paper simulates it (arXiv:2412.16048,
sec. III.A, following Bolmont et al., ApJ 930 (2022) 75): redshift, observation window in time
and energy, the number of events observed, the emission-time template C(t) and the spectrum
Γ_s(E) of the signal, and background components (baseline photons, hadrons) that are flat in
time with their own spectra and a fixed fraction of the observed events. A card is parsed and
validated, never evaluated.

The physics objects are ``NamedTuple`` pytrees with pure ``jax.numpy`` methods, so every field
can become a (nuisance) parameter and be differentiated:

templates (unnormalised emission-time profiles C(t) [arbitrary units])
    :class:`GaussianPulses`, :class:`AsymmetricGaussianPulses`, :class:`PowerLawDecay`,
    :class:`Tabulated`, :class:`SmoothedBlocks` (blocks convolved with a Gaussian, the
    template :mod:`bayeslag.building.templates` builds from photon times); each has
    ``density(t)``, ``antiderivative(t)`` = ∫_{-∞}^t C (closed form), ``integral(a, b)``
    (tail-stable), ``total()`` and ``sample(key, shape, lo, hi)`` (exact draws from C
    restricted to [lo, hi]).
spectra (normalised on [e_min, e_max])
    :class:`PowerLaw`, :class:`PowerLawCutoff`; each has ``pdf``, ``log_pdf``, ``cdf`` and
    ``sample(key, shape)`` (exact).

:class:`SourceModel` (built by :meth:`SourceCard.model`) bundles them with the window for the
likelihood of PHYSICS.md (paper eq. realistic_pdf)::

    p(t, E | λ) = w_s Γ_s(E) C(t − Δt(E)) / N_s(λ) + Σ_k w_k Γ_k(E) / (t_max − t_min)
    N_s(λ) = ∫ Γ_s(E) [C_int(t_max − Δt(E)) − C_int(t_min − Δt(E))] dE

The card itself holds the same NamedTuples with plain Python floats and tuples (hashable);
:meth:`SourceCard.model` turns them into float64 arrays.

The package is laid out as

* :mod:`bayeslag.sources.numerics` — small jnp helpers (series-stable expm1/log1p forms, the
  power-law integral, tail-stable normal CDF differences, truncated-normal tables,
  Gauss–Legendre nodes) and :func:`choose`;
* :mod:`bayeslag.sources.templates` — the emission-time templates;
* :mod:`bayeslag.sources.spectra` — the spectra;
* :mod:`bayeslag.sources.model` — :class:`SourceModel` and :class:`SourceCard`;
* :mod:`bayeslag.sources.card` — TOML parsing and validation, :func:`load`,
  :func:`load_file`, :func:`available` and :func:`source_model` (``load_source``,
  ``load_source_file`` and ``available_sources`` are the same functions under their older
  names, matching :func:`bayeslag.cards.load` and friends for the dispersion cards).
"""

from bayeslag.sources.card import (
    REPLACEABLE_TABLES,
    CardError,
    available,
    available_sources,
    load,
    load_file,
    load_source,
    load_source_file,
    load_with_tables,
    source_model,
)
from bayeslag.sources.model import SourceCard, SourceModel
from bayeslag.sources.numerics import choose
from bayeslag.sources.spectra import PowerLaw, PowerLawCutoff, Spectrum
from bayeslag.sources.templates import (
    AsymmetricGaussianPulses,
    GaussianPulses,
    PowerLawDecay,
    SmoothedBlocks,
    Tabulated,
    Template,
)

__all__ = [
    "REPLACEABLE_TABLES",
    "AsymmetricGaussianPulses",
    "CardError",
    "GaussianPulses",
    "PowerLaw",
    "PowerLawCutoff",
    "PowerLawDecay",
    "SmoothedBlocks",
    "SourceCard",
    "SourceModel",
    "Spectrum",
    "Tabulated",
    "Template",
    "available",
    "available_sources",
    "choose",
    "load",
    "load_file",
    "load_source",
    "load_source_file",
    "load_with_tables",
    "source_model",
]
