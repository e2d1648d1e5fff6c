"""The study's configuration, the constants of its grids and the errors of a study directory.

:class:`StudyConfig` (everything that determines its numbers, frozen and hashed into its
directory), the constants of its grids and batches, the paper's sources and combinations, and
the two errors of a study directory (:class:`StudyConfigMismatch`, :class:`StudyIncomplete`).
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

from bayeslag.cards import PAPER_MODELS, load
from bayeslag.physics import Cosmology, lambda_planck
from bayeslag.sources import load_source

__all__ = [
    "INNER_BATCH",
    "LAMBDA_GRID",
    "LAMBDA_SPAN",
    "MU_SPAN",
    "PAPER_COMBINATIONS",
    "PAPER_SOURCES",
    "STUDY_FORMAT",
    "TAIL_LOG",
    "StudyConfig",
    "StudyConfigMismatch",
    "StudyIncomplete",
]


#: The paper's four simulated sources, by redshift.
PAPER_SOURCES = ("mkn501_magic2005", "pks2155_hess2006", "grb190114c_magic", "grb090510_lat")
#: The paper's combinations (sec. IV.C); kept where all their sources are in the study.
PAPER_COMBINATIONS = (("AGN", ("mkn501_magic2005", "pks2155_hess2006")),
                      ("GRB", ("grb190114c_magic", "grb090510_lat")))

#: Bump when the chunk contents or their meaning change (part of the configuration hash).
STUDY_FORMAT = 1
_STATISTICS = ("standard", "boosted")
_INJECTIONS = ("none", "injected")
# μ grids: half-width factor × mu_range (4 is the scan range; 4.05 holds the rounded prior)
MU_SPAN = 4.05
LAMBDA_SPAN = 4.0
_FEW_EVENTS = 1000  # sources with at most this many observed events get the finer μ grid
_GRID_COARSE = (65, 8.0)
_GRID_FINE = (513, 6.0)
LAMBDA_GRID = (129, 8.0)  # λ scan grid of combinations (study_limits' default)
INNER_BATCH = 25  # realisations per compiled call in stage 1 (memory ~ batch × events)
TAIL_LOG = 30.0  # pass-2 region: posterior > e^-30 × its maximum


class StudyConfigMismatch(ValueError):
    """A study directory (or chunk) made by another configuration."""


class StudyIncomplete(RuntimeError):
    """Aggregating a study whose chunks are not all written."""


def _as_tuple(x: Any) -> tuple:
    return (x,) if isinstance(x, str) else tuple(x)


@dataclass(frozen=True)
class StudyConfig:
    """Everything that determines a study's numbers (frozen; hashed into its directory).

    Parameters
    ----------
    realizations : int
        Realisations per source, statistics and injection (the paper: 1000).
    statistics : tuple of {"standard", "boosted"}
        Statistics of the limit study (λ = 0).
    models : tuple of str
        Dispersion cards analysed (all of one order).
    sources : tuple of str
        Source cards simulated.
    seed : int
    chunk_size : int
        Realisations per chunk (part of the result: the chunk seeds depend on it).
    boost : float
        Factor on the cards' numbers of events for "boosted" (the paper: 10).
    injected_model : str
        Card of the injected lag.
    injected_lambda : float or None [s TeV^-I]
        Injected λ; None: Λ = E_P under ``injected_model`` at ``H0`` (34.62 s/TeV for JP, H0 = 73).
    injected_statistics : tuple of str
        Statistics simulated with the injected lag (the paper: boosted only); () for none.
    prior : "default" or float
        λ prior: "default" (module docstring) or one uniform half-width [s TeV^-I] for all cards.
    reference_model : str
        Card against which ln B and the likelihood ratio are computed (the paper: JP).
    H0 : float [km s^-1 Mpc^-1]
    Om0 : float
    grid_points : int or None
        Points of every source's μ grid; None: 129 or 513 by the number of events (module doc).
    quadrature_points : int
        Nodes of each of the two quadrature passes.
    combinations : tuple of (name, tuple of sources) or None
        None: the paper's AGN and GRB combinations where present, and "all" of the sources.
    mode : {"fixed", "poisson"}
        Event counts of the simulations (:func:`bayeslag.simulate.simulate`).
    """

    realizations: int = 1000
    statistics: tuple[str, ...] = _STATISTICS
    models: tuple[str, ...] = PAPER_MODELS
    sources: tuple[str, ...] = PAPER_SOURCES
    seed: int = 20260701
    chunk_size: int = 50
    boost: float = 10.0
    injected_model: str = "JP"
    injected_lambda: float | None = None
    injected_statistics: tuple[str, ...] = ("boosted",)
    prior: str | float = "default"
    reference_model: str = "JP"
    H0: float = 73.0
    Om0: float = 0.315
    grid_points: int | None = None
    quadrature_points: int = 2049
    combinations: tuple[tuple[str, tuple[str, ...]], ...] | None = None
    mode: str = "fixed"

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        for name in ("statistics", "models", "sources", "injected_statistics"):
            set_(self, name, _as_tuple(getattr(self, name)))
        if isinstance(self.realizations, bool) or int(self.realizations) != self.realizations \
                or self.realizations < 1:
            raise ValueError(f"realizations must be a positive integer, got "
                             f"{self.realizations!r}")
        if isinstance(self.chunk_size, bool) or int(self.chunk_size) != self.chunk_size \
                or self.chunk_size < 1:
            raise ValueError(f"chunk_size must be a positive integer, got {self.chunk_size!r}")
        set_(self, "realizations", int(self.realizations))
        set_(self, "chunk_size", int(self.chunk_size))
        set_(self, "seed", int(self.seed))
        for name in ("statistics", "injected_statistics"):
            bad = [s for s in getattr(self, name) if s not in _STATISTICS]
            if bad:
                raise ValueError(f"{name}: unknown statistics {bad}; expected "
                                 f"{list(_STATISTICS)}")
        if not self.statistics and not self.injected_statistics:
            raise ValueError("nothing to do: statistics and injected_statistics are both empty")
        if not self.sources or not self.models:
            raise ValueError("a study needs at least one source and one model")
        for name in ("statistics", "models", "sources", "injected_statistics"):
            values = getattr(self, name)
            if len(set(values)) != len(values):
                raise ValueError(f"{name} contains duplicates: {list(values)}")
        cards = [load(m) for m in (*self.models, self.injected_model)]  # KeyError if unknown
        set_(self, "models", tuple(c.name for c in cards[:-1]))
        set_(self, "injected_model", cards[-1].name)
        if len({c.order for c in cards[:-1]}) != 1:
            raise ValueError("all models of a study must share one order")
        set_(self, "sources", tuple(load_source(s).name for s in self.sources))
        if self.reference_model not in self.models:
            raise ValueError(f"reference_model {self.reference_model!r} is not among the "
                             f"models {list(self.models)}")
        if not (isinstance(self.boost, int | float) and math.isfinite(self.boost)
                and self.boost > 0):
            raise ValueError(f"boost must be a positive number, got {self.boost!r}")
        set_(self, "boost", float(self.boost))
        if self.prior != "default":
            if isinstance(self.prior, str) or not (math.isfinite(float(self.prior))
                                                   and float(self.prior) > 0):
                raise ValueError(f"prior must be 'default' or a positive half-width in "
                                 f"s TeV^-I, got {self.prior!r}")
            set_(self, "prior", float(self.prior))
        if self.injected_lambda is not None:
            set_(self, "injected_lambda", float(self.injected_lambda))
        if self.grid_points is not None and (int(self.grid_points) < 8):
            raise ValueError(f"grid_points must be ≥ 8, got {self.grid_points!r}")
        if int(self.quadrature_points) < 65:
            raise ValueError(f"quadrature_points must be ≥ 65, got {self.quadrature_points!r}")
        if self.mode not in ("fixed", "poisson"):
            raise ValueError(f"mode must be 'fixed' or 'poisson', got {self.mode!r}")
        set_(self, "H0", float(self.H0))
        set_(self, "Om0", float(self.Om0))
        Cosmology.flat(self.H0, self.Om0)  # validates
        combos: list[tuple[str, tuple[str, ...]]]
        if self.combinations is None:
            combos = [(n, s) for n, s in PAPER_COMBINATIONS if set(s) <= set(self.sources)]
            if len(self.sources) > 1:
                combos.append(("all", self.sources))
        else:
            combos = [(str(n), tuple(load_source(x).name for x in _as_tuple(s)))
                      for n, s in self.combinations]
            for n, s in combos:
                if not set(s) <= set(self.sources) or len(s) < 2:
                    raise ValueError(f"combination {n!r}: needs ≥ 2 of the study's sources, "
                                     f"got {list(s)}")
        names = [n for n, _ in combos]
        if len(set(names)) != len(names) or set(names) & set(self.sources):
            raise ValueError(f"combination names must be unique and differ from source names, "
                             f"got {names}")
        set_(self, "combinations", tuple((n, tuple(s)) for n, s in combos))

    # -- derived ---------------------------------------------------------------------------

    @property
    def order(self) -> int:
        """Order I of the analysed cards."""
        return load(self.models[0]).order

    @property
    def cosmology(self) -> Cosmology:
        """The flat ΛCDM cosmology of ``H0`` [km s^-1 Mpc^-1] and ``Om0``."""
        return Cosmology.flat(self.H0, self.Om0)

    @property
    def lambda_injected(self) -> float:
        """The injected λ [s TeV^-I] (Λ = E_P under ``injected_model`` unless given)."""
        if self.injected_lambda is not None:
            return self.injected_lambda
        return lambda_planck(load(self.injected_model).order, self.H0)

    @property
    def num_blocks(self) -> int:
        """Number of blocks of ``chunk_size`` realisations (the last one may be partial)."""
        return -(-self.realizations // self.chunk_size)

    @property
    def datasets(self) -> tuple[tuple[str, str], ...]:
        """(statistics, injection) pairs of the study."""
        return tuple([(s, "none") for s in self.statistics]
                     + [(s, "injected") for s in self.injected_statistics])

    @property
    def groups(self) -> tuple[tuple[str, tuple[str, ...]], ...]:
        """Every analysed data group: each source alone, then the combinations."""
        return tuple((s, (s,)) for s in self.sources) + tuple(self.combinations or ())

    def grid_spec(self, source: str) -> tuple[int, float]:
        """(points, concentration) of a source's μ grid."""
        if self.grid_points is not None:
            return int(self.grid_points), _GRID_FINE[1]
        card = load_source(source)
        return _GRID_FINE if card.num_events <= _FEW_EVENTS else _GRID_COARSE

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able dictionary (with the derived injected λ and the format version)."""
        out = asdict(self)
        for k, v in out.items():
            if isinstance(v, tuple):
                out[k] = list(v)
        out["combinations"] = [[n, list(s)] for n, s in self.combinations or ()]
        out["lambda_injected"] = self.lambda_injected
        out["format"] = STUDY_FORMAT
        out["inner_batch"] = INNER_BATCH
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> StudyConfig:
        """The configuration of a dictionary written by :meth:`to_dict` (e.g. ``config.json``).

        Parameters
        ----------
        data : mapping
            The fields; the derived entries ``lambda_injected``, ``format``, ``inner_batch`` and
            ``hash`` are ignored, ``combinations`` may be lists.

        Returns
        -------
        StudyConfig
            The configuration, validated as when built in code.
        """
        fields_ = {k: v for k, v in data.items()
                   if k not in ("lambda_injected", "format", "inner_batch", "hash")}
        if "combinations" in fields_:
            fields_["combinations"] = tuple((n, tuple(s)) for n, s in fields_["combinations"])
        return cls(**fields_)

    @property
    def hash(self) -> str:
        """SHA-256 (16 hex digits) of :meth:`to_dict` as canonical JSON."""
        text = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]
