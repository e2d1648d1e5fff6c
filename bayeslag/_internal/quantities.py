"""astropy Quantities at the edge: one helper that turns a value into a number in a unit.

The physics inside bayeslag works with plain float64 numbers in documented units (PHYSICS.md:
energies in TeV, times in s, H0 in km s^-1 Mpc^-1, redshift dimensionless, λ in s TeV^-I, the
scale Λ in GeV). Public functions that take physical values pass each argument through
:func:`as_value`:

* a plain number, numpy/JAX array or JAX tracer is returned *unchanged* (it is already in the
  documented unit), so ``jax.jit``/``vmap``/``grad`` see exactly what they saw before;
* an ``astropy.units.Quantity`` (or a list/tuple of them) is converted to the documented unit
  and returned as a float64 number or numpy array;
* a Quantity of the wrong dimension is refused with :class:`astropy.units.UnitConversionError`
  (a ``ValueError``) naming the argument, its unit and the unit expected; a bare unit (``u.TeV``
  without a number) or a list mixing plain numbers and Quantities is refused likewise.

astropy is never imported here: a value can only be a Quantity if ``astropy.units`` has been
imported already, so the check is a dictionary look-up in ``sys.modules`` and plain-number
calls (and traced calls) never pay for astropy.
"""

from __future__ import annotations

import sys
from typing import Any

__all__ = ["KM_S_MPC", "as_value", "has_quantity", "lag_unit"]

#: The unit of H0 inside bayeslag (astropy syntax).
KM_S_MPC = "km / (s Mpc)"


def lag_unit(order: int) -> str:
    """The unit of λ (and of an intrinsic lag τ) for an MDR of order I: s TeV^-I."""
    return f"s TeV^-{order}"


def has_quantity(x: Any) -> bool:
    """True if ``x`` is an astropy Quantity or unit, or a list/tuple holding one.

    Never imports astropy: without ``astropy.units`` in ``sys.modules`` nothing can be one.
    """
    units = sys.modules.get("astropy.units")
    if units is None:
        return False
    if isinstance(x, units.Quantity | units.UnitBase):
        return True
    if isinstance(x, list | tuple):
        return any(has_quantity(v) for v in x)
    return False


def as_value(x: Any, unit: str, name: str, what: str = "") -> Any:
    """``x`` as a number (or array) in ``unit``; plain numbers pass through unchanged.

    Parameters
    ----------
    x : number, array, JAX tracer, astropy Quantity, or list/tuple of Quantities
    unit : str
        The documented unit of the argument, in astropy syntax (``"TeV"``, ``"GeV"``,
        ``"s TeV^-1"``, ``"km / (s Mpc)"``; ``""`` for a dimensionless value).
    name : str
        The argument's name, for the message (``"energy"``, ``"scale_gev"``, ...).
    what : str, optional
        What the argument is (``"the scale Λ"``), for the message.

    Returns
    -------
    ``x`` itself when it holds no Quantity; else a float64 numpy scalar or array in ``unit``.

    Raises
    ------
    astropy.units.UnitConversionError
        (a ``ValueError``) for a Quantity whose unit does not convert to ``unit``; the message
        names the argument, its unit and the expected one.
    TypeError
        For a bare unit, or a list/tuple mixing Quantities and plain numbers.
    """
    if not has_quantity(x):
        return x
    return _convert(x, unit, name, what)


def _convert(x: Any, unit: str, name: str, what: str) -> Any:
    import astropy.units as u
    import numpy as np

    target = u.Unit(unit)
    label = f"{name} ({what})" if what else name
    expected = _describe(target)
    if isinstance(x, u.UnitBase):
        raise TypeError(f"{label} is the unit '{x}' without a number: give a value such as "
                        f"1 * u.{x} (expected a number in {expected} or a Quantity "
                        "convertible to it)")
    if isinstance(x, list | tuple):
        if not all(has_quantity(v) for v in x):
            raise TypeError(f"{label} mixes astropy Quantities and plain numbers; give one "
                            f"Quantity (e.g. [1, 2] * u.{target}) or plain numbers in "
                            f"{expected}")
        try:
            x = u.Quantity(x)
        except (u.UnitsError, TypeError, ValueError) as exc:
            raise u.UnitConversionError(
                f"{label}: the Quantities of the list do not share one unit ({exc}); "
                f"expected {expected}") from None
    equivalencies: list[Any] = []
    if target.physical_type == "dimensionless" and str(x.unit.physical_type) == "redshift":
        import astropy.cosmology.units as cu  # the redshift "unit" of astropy.cosmology

        equivalencies = cu.dimensionless_redshift()
    try:
        value = x.to_value(target, equivalencies=equivalencies)
    except u.UnitConversionError:
        shown = f" = {x}" if x.isscalar else ""
        raise u.UnitConversionError(
            f"{label}{shown} has unit '{x.unit}'{_kind(x.unit)}, which does not "
            f"convert to the expected {expected}") from None
    if np.iscomplexobj(value):
        raise TypeError(f"{label} must be real, got a complex Quantity")
    value = np.asarray(value, dtype=np.float64)
    return value[()] if value.ndim == 0 else value


def _describe(target: Any) -> str:
    if target.physical_type == "dimensionless" and target.scale == 1:
        return "unit '' (dimensionless)"
    return f"unit '{target}'{_kind(target)}"


def _kind(unit: Any) -> str:
    kind = str(unit.physical_type)
    return "" if kind == "unknown" else f" ({kind})"
