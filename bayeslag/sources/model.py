"""The source as data: :class:`SourceCard` (frozen, hashable) and :class:`SourceModel` (pytree).

A :class:`SourceCard` holds what a card file says, with the template and spectra as
NamedTuples of plain Python floats and tuples; :meth:`SourceCard.model` turns it into the
:class:`SourceModel` pytree of float64 arrays that the likelihood and the simulator consume.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from bayeslag.sources.numerics import as_arrays, f64
from bayeslag.sources.spectra import PowerLaw, PowerLawCutoff
from bayeslag.sources.templates import (
    AsymmetricGaussianPulses,
    GaussianPulses,
    PowerLawDecay,
    SmoothedBlocks,
    Tabulated,
)

__all__ = [
    "SourceCard",
    "SourceModel",
]

_TEMPLATE_KIND_OF = {GaussianPulses: "gaussians", AsymmetricGaussianPulses: "asymmetric_gaussians",
                     PowerLawDecay: "power_law_decay", Tabulated: "tabulated",
                     SmoothedBlocks: "smoothed_blocks"}
_SPECTRUM_KIND_OF = {PowerLaw: "power_law", PowerLawCutoff: "power_law_cutoff"}


# ----------------------------------------------------------------------------------------------
# the source model pytree (what the likelihood and the simulator consume)


class SourceModel(NamedTuple):
    """A source as a pytree of float64 arrays: template, spectra, fractions and window.

    Attributes
    ----------
    template : GaussianPulses | AsymmetricGaussianPulses | PowerLawDecay | Tabulated
               | SmoothedBlocks
        Emission-time profile C(t) of the signal.
    spectrum : PowerLaw | PowerLawCutoff
        Signal spectrum Γ_s(E), normalised on the energy window.
    background_spectra : tuple of spectra
        Γ_k(E) of each background component (flat in time).
    background_fractions : array (K,)
        w_k: fraction of the observed events in background k.
    t_min, t_max : array [s]
    e_min, e_max : array [TeV]
    e_ref : array [TeV]
        Reference energy of the delay.
    redshift : array
    """

    template: Any
    spectrum: Any
    background_spectra: tuple
    background_fractions: Any
    t_min: Any
    t_max: Any
    e_min: Any
    e_max: Any
    e_ref: Any
    redshift: Any

    @property
    def signal_fraction(self) -> jax.Array:
        """w_s = 1 − Σ_k w_k."""
        return 1.0 - jnp.sum(f64(self.background_fractions))

    @property
    def duration(self) -> jax.Array:
        """t_max − t_min [s] (the time normalisation N_b of a flat background)."""
        return f64(self.t_max) - f64(self.t_min)


# ----------------------------------------------------------------------------------------------
# the card


@dataclass(frozen=True)
class SourceCard:
    """A source as data (frozen, hashable): what the paper's simulation of it needs.

    Attributes
    ----------
    name, title, instrument : str
    redshift : float
    t_min, t_max : float [s]
        Observation window in time.
    e_min, e_max : float [TeV]
        Observation window in energy.
    num_events : int
        Events observed in the window (the "standard" statistics).
    e_ref : float [TeV]
        Reference energy of the delay (0 unless stated).
    template : GaussianPulses | AsymmetricGaussianPulses | PowerLawDecay | Tabulated
               | SmoothedBlocks
        With float/tuple fields.
    spectrum : PowerLaw | PowerLawCutoff
    backgrounds : tuple of (name, fraction, spectrum)
    references : tuple of str
    approximate : bool
        True when the values approximate, rather than follow, the published analysis.
    note : str
        What the values approximate or follow.
    path : str
        The card file.
    aliases : tuple of str
        Other names the card is found by.
    provenance : str
        The card's free-form ``[provenance]`` table (how it was built: command, selection,
        fitted values with uncertainties) as canonical JSON text (sorted keys, so equal tables
        give equal cards); ``""`` when the card has none. Never evaluated; read it with
        :attr:`provenance_table`.
    source_class : str
        The card's ``class`` (``agn_flare``, ``grb``, ``pulsar``; ``""`` when not given): the
        population of the hierarchical intrinsic-lag model.
    pulsar : bayeslag.sources.pulsar.PulsarSpec or None
        A pulsar card's distance, ephemeris, phase window and pulse in phase; its ``redshift``
        is then z_eff = H0 d/c at H0 = 73, its window and template are in pulse time φ/ν
        (:mod:`bayeslag.sources.pulsar`).
    """

    name: str
    title: str
    instrument: str
    redshift: float
    t_min: float
    t_max: float
    e_min: float
    e_max: float
    num_events: int
    e_ref: float
    template: Any
    spectrum: Any
    backgrounds: tuple[tuple[str, float, Any], ...] = ()
    references: tuple[str, ...] = ()
    approximate: bool = False
    note: str = ""
    path: str = ""
    aliases: tuple[str, ...] = ()
    provenance: str = ""
    source_class: str = ""
    pulsar: Any = None

    @property
    def distance_kpc(self) -> float | None:
        """A pulsar card's distance [kpc] (None for the other cards)."""
        return None if self.pulsar is None else float(self.pulsar.distance_kpc)

    @property
    def provenance_table(self) -> dict[str, Any]:
        """The ``[provenance]`` table as a dict ({} when the card has none)."""
        return json.loads(self.provenance) if self.provenance else {}

    @property
    def signal_fraction(self) -> float:
        """w_s = 1 − Σ_k w_k."""
        return 1.0 - sum(f for _, f, _ in self.backgrounds)

    @property
    def background_names(self) -> tuple[str, ...]:
        """Names of the background components, in card order."""
        return tuple(n for n, _, _ in self.backgrounds)

    @property
    def template_kind(self) -> str:
        """The card's ``kind`` of the signal template."""
        return _TEMPLATE_KIND_OF[type(self.template)]

    @property
    def spectrum_kind(self) -> str:
        """The card's ``kind`` of the signal spectrum."""
        return _SPECTRUM_KIND_OF[type(self.spectrum)]

    def model(self) -> SourceModel:
        """The card as a :class:`SourceModel` pytree of float64 arrays.

        Built once per card and kept (the card is frozen and the arrays immutable, so every
        caller may share it; building it costs ~2 ms of device transfers).
        """
        cached = self.__dict__.get("_model")
        if cached is None:
            cached = self._build_model()
            object.__setattr__(self, "_model", cached)
        return cached

    def _build_model(self) -> SourceModel:
        return SourceModel(
            template=as_arrays(self.template),
            spectrum=as_arrays(self.spectrum),
            background_spectra=tuple(as_arrays(s) for _, _, s in self.backgrounds),
            background_fractions=jnp.asarray([f for _, f, _ in self.backgrounds],
                                             dtype=jnp.float64).reshape(-1),
            t_min=f64(self.t_min), t_max=f64(self.t_max),
            e_min=f64(self.e_min), e_max=f64(self.e_max),
            e_ref=f64(self.e_ref), redshift=f64(self.redshift),
        )
