"""The data of a lag model: padded events and the κ_* basis of each source (a pytree)."""

from __future__ import annotations

from typing import Any, NamedTuple

from bayeslag.likelihood import EventData

__all__ = ["ModelData"]


class ModelData(NamedTuple):
    """The arguments of a :class:`LagModel` (a pytree; shapes fixed per compiled sampler).

    Attributes
    ----------
    events : tuple of EventData
        One per source, in the model's source order (padded, masked).
    kappa_offset : array (S,)
        κ_* offset of each source: κ_*(z_S; θ) = offset_S + basis_S @ θ.
    kappa_basis : array (S, P)
        κ_* basis of each source for the card's P parameters.
    interpolants : tuple or None
        Per source a :class:`~bayeslag.numpyro_models.interpolant.MuInterpolant` of L_S(μ)
        (or None: exact), from :func:`~bayeslag.numpyro_models.interpolated_data`; None for
        the exact likelihood everywhere.
    """

    events: tuple[EventData, ...]
    kappa_offset: Any
    kappa_basis: Any
    interpolants: Any = None
