"""Diagnostic dashboard of a NUTS fit: ArviZ plots as PNGs and one HTML page with the summary.

Plots (arviz-plots, matplotlib backend, :meth:`arviz_plots.PlotCollection.savefig`), on the
sampled variables, each axis labelled with its symbol and units (``λ [s TeV⁻¹]``, from the
variables' ``units`` attributes, PHYSICS.md), chains told apart by colour:

``trace.png``      trace and marginal of each sampled value, one row each, one colour per
                   chain (``plot_trace_dist(compact=False)``)
``rank.png``       fractional-rank Δ-ECDF per chain with the multi-chain uniformity test's
                   p-value (``plot_rank``): flat when the chains mix
``posterior.png``  posterior of λ with the one-sided 95 % limits and the 95 % interval
                   marked (``plot_dist`` + ``add_lines``); of the sampled variables when λ is
                   fixed
``prior_posterior.png``  prior against posterior (``plot_prior_posterior``), when the tree has
                   a ``prior`` group (the ``posterior.nc`` of ``bayeslag fit`` does)
``pair.png``       pair plot of all sampled values when there are two to
                   :data:`MAX_PAIR` of them (``plot_pair``); beyond that λ against each other
                   value (``plot_pair_focus``)
``energy.png``     marginal and transition energy, whose mismatch E-BFMI measures
                   (``plot_energy``)
``ess.png``        local ESS (``plot_ess``)

Many nuisance parameters: the values are grouped (λ, card and population parameters first,
then one group per source) and each group is cut into pages of at most :data:`PER_PAGE`
values; every page after the first of trace, rank, pair and ESS plots is its own PNG
(``trace_grb090510_lat.png``, ``trace_grb090510_lat_2.png``, ...). The standardised log
heights of a flexible profile are left out of the plots (they are in the table).

``dashboard.html`` shows the verdict, the summary (model, priors, λ results, Λ limits), an
``az.summary``-style table of every sampled value (:func:`summary_table`: mean, sd, 95 % HDI,
MCSE, bulk and tail ESS, R̂, rank-test p, units; digits set by the Monte Carlo error,
:func:`round_to_mcse`) and the figures with captions that say what they show. The page
references the PNGs by relative path, so the folder can be moved as a whole.
"""

from __future__ import annotations

import html
import json
import math
import re
import warnings
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bayeslag._internal.jsonio import atomic_path, atomic_write_text
from bayeslag._internal.numbers import decimals as digit_place

__all__ = ["GRID_PAGE", "MAX_PAIR", "PER_PAGE", "plot_dashboard", "round_to_mcse", "summary_table",
           "write_dashboard"]

#: Values per page of the trace plots (one row each).
PER_PAGE = 8
#: Values per page of the rank, prior-posterior, pair-focus and ESS plots (panels in rows of
#: GRID_COLUMNS).
GRID_PAGE = 12
GRID_COLUMNS = 4
#: Up to this many sampled values a full pair plot (a PER_PAGE × PER_PAGE grid at most);
#: beyond it λ against each of the others.
MAX_PAIR = 6
#: Probability of the HDI in the table.
HDI_PROB = 0.95

_SAMPLE_DIMS = ("chain", "draw")
_SYMBOLS = {"lam": "λ", "lam_abs": "|λ|", "log10_Lambda_GeV": "log₁₀(Λ / GeV)",
            "kappa_star": "κ_*", "sign_log_odds": "ln L(+|λ|) − ln L(−|λ|)"}
_PREFIXES = (("tau.", "τ_S "), ("lag_mu.", "μ_S "), ("tau_mean.", "τ mean "),
             ("tau_scale.", "τ scale "), ("tau_raw.", "τ raw "))
_SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


# ----------------------------------------------------------------------------------------------
# names, units, labels


def _sites(tree: Any) -> list[str]:
    model = json.loads(tree.attrs["model"])
    return list(model["sites"])


def _variables(tree: Any) -> list[str]:
    """The posterior variables of the sampled sites, λ and the derived τ_S, in either naming.

    The site-named tree of :func:`bayeslag.inference.sample` holds ``grb090510_lat.spectrum.
    index``, the ArviZ-native one of ``posterior.nc`` ``grb090510_lat_spectrum_index``.
    """
    from bayeslag.inference.datatree import variable_name

    post = tree["posterior"]
    derived = [_site_of(str(n), post[n].attrs) for n in post.data_vars]
    derived = [d for d in derived if d.startswith("tau.")]  # τ_S of the aligned coordinates
    names = []
    for site in [*_sites(tree), "lam", *derived]:
        for name in (site, variable_name(site)):
            if name in post.data_vars and name not in names:
                names.append(name)
                break
    # λ first; for the loguniform-scale prior log10 Λ is what NUTS moved, λ what is reported
    return sorted(names, key=lambda n: (n != "lam", n != "log10_Lambda_GeV"))


def pretty_units(units: str | None) -> str:
    """``s TeV^-1`` → ``s TeV⁻¹``; ``1`` (dimensionless) and None → ``""``."""
    if not units or units == "1":
        return ""
    return re.sub(r"\^(-?\d+)", lambda m: m.group(1).translate(_SUPERSCRIPT), units)


def _site_of(name: str, attrs: Mapping[str, Any]) -> str:
    return str(attrs.get("site", name))


def _label(name: str, attrs: Mapping[str, Any], short: bool = False,
           units: bool = True) -> str:
    """Symbol and units of a variable (``λ [s TeV⁻¹]``).

    ``short``: without the source name (pages of one source carry it in their title);
    ``units``: False for the symbol alone.
    """
    site = _site_of(name, attrs)
    src = str(attrs.get("source") or "")
    base = _SYMBOLS.get(site)
    if base is None:
        for prefix, sym in _PREFIXES:
            if site.startswith(prefix):
                rest = site[len(prefix):]
                base = sym.strip() if short and rest == src else sym + rest
                break
        else:
            base = site[len(src) + 1:] if short and src and site.startswith(src + ".") else site
    unit = pretty_units(attrs.get("units")) if units else ""
    return f"{base} [{unit}]" if unit else base


def _labeller(tree: Any, names: Sequence[str], short: bool = False) -> Any:
    from arviz_base.labels import MapLabeller

    post = tree["posterior"]
    return MapLabeller(var_name_map={n: _label(n, post[n].attrs, short) for n in names})


def _group_of(name: str, attrs: Mapping[str, Any], sources: Sequence[str]) -> str:
    if attrs.get("source"):
        return str(attrs["source"])
    site = _site_of(name, attrs)
    for src in sources:  # site-named trees without attributes
        if site.startswith(src + ".") or site.endswith("." + src):
            return src
    return ""


def _elements(da: Any) -> list[dict[str, Any]]:
    """The coordinate selections of a variable's values (one empty dict for a scalar)."""
    dims = [d for d in da.dims if d not in _SAMPLE_DIMS]
    if not dims:
        return [{}]
    grids = np.meshgrid(*[da[d].values for d in dims], indexing="ij")
    return [{d: g.reshape(-1)[i] for d, g in zip(dims, grids, strict=True)}
            for i in range(grids[0].size)]


@dataclass(frozen=True)
class _Page:
    """One figure's share of the values.

    ``variables`` (``coords`` selects a slice of a vector variable too long for one page),
    ``group`` (a source name, or "" for λ and the other shared parameters) and the file-name
    suffix ``key``.
    """

    key: str
    group: str
    variables: tuple[str, ...]
    coords: dict[str, list[Any]] | None
    num_values: int


def _pages(tree: Any, names: Sequence[str], per_page: int, by_group: bool
           ) -> list[_Page]:
    """Plot pages of at most ``per_page`` values each.

    The values are ordered shared ones first (λ, card and population parameters), then one
    group per source. ``by_group``: a page holds one group only (and is titled with it);
    else pages are filled in that order across groups. A vector variable with more values
    than a page gets pages of its own.
    """
    post = tree["posterior"]
    sources = json.loads(tree.attrs["model"])["sources"]
    groups: dict[str, list[str]] = {}
    for n in names:
        if _site_of(n, post[n].attrs).endswith("log_heights_raw"):
            continue  # standardised coordinates of a flexible profile: in the table only
        groups.setdefault(_group_of(n, post[n].attrs, sources), []).append(n)
    order = sorted(groups, key=lambda g: g != "")
    runs = [(g, groups[g]) for g in order] if by_group else [
        ("", [n for g in order for n in groups[g]])]
    pages: list[_Page] = []
    for group, members in runs:
        chunks: list[tuple[list[str], dict[str, list[Any]] | None, int]] = []
        current: list[str] = []
        size = 0
        for n in members:
            count = len(_elements(post[n]))
            if count > per_page:
                if current:
                    chunks.append((current, None, size))
                    current, size = [], 0
                dims = [d for d in post[n].dims if d not in _SAMPLE_DIMS]
                values = list(post[n][dims[0]].values)
                inner = int(np.prod([post[n].sizes[d] for d in dims[1:]])) if dims[1:] else 1
                step = max(1, per_page // inner)
                for i in range(0, len(values), step):
                    part = values[i:i + step]
                    chunks.append(([n], {dims[0]: part}, len(part) * inner))
                continue
            if size + count > per_page and current:
                chunks.append((current, None, size))
                current, size = [], 0
            current.append(n)
            size += count
        if current:
            chunks.append((current, None, size))
        for i, (vars_, coords, count) in enumerate(chunks):
            key = "_".join(p for p in (group, str(i + 1) if i else "") if p)
            pages.append(_Page(key, group, tuple(vars_), coords, count))
    return pages


def _key(base: str, page: _Page, first: bool) -> str:
    return base if first or not page.key else f"{base}_{page.key}"


# ----------------------------------------------------------------------------------------------
# the table


def round_to_mcse(value: float | None, mcse: float | None) -> str:
    """``value`` rounded at the decimal of the leading digit of its Monte Carlo error.

    ``round_to_mcse(5.23456, 0.0312)`` → ``"5.23"``, ``round_to_mcse(1234.5, 35.0)`` →
    ``"1230"``, ``round_to_mcse(5.55e19, 4e17)`` → ``"5.55e+19"`` (scientific below 1e-3 and
    from 1e5 on); the digits beyond are noise of the sampler. Without a finite positive MCSE
    the value is shown to 4 significant digits; None and NaN → ``"—"``.
    """
    if value is None or not math.isfinite(float(value)):
        return "—"
    value = float(value)
    if mcse is None or not math.isfinite(float(mcse)) or float(mcse) <= 0:
        return f"{value:.4g}"
    decimals = -math.floor(math.log10(float(mcse)))  # the leading digit as it is (0.0099: 3)
    if value != 0 and not 1e-3 <= abs(value) < 1e5:  # scientific, as many digits as known
        digits = max(math.floor(math.log10(abs(value))) + decimals, 0)
        return f"{value:.{digits}e}"
    rounded = round(value, decimals)
    if rounded == 0:
        rounded = 0.0  # no "-0.0"
    return f"{rounded:.{max(decimals, 0)}f}"


def _two_digits(x: float | None) -> str:
    """Two significant digits (an MCSE); scientific below 1e-3 and from 1e5 on."""
    if x is None or not math.isfinite(float(x)):
        return "—"
    x = float(x)
    if x == 0:
        return "0"
    if not 1e-3 <= abs(x) < 1e5:
        return f"{x:.1e}"
    decimals = digit_place(abs(x), 2)
    return f"{round(x, decimals):.{max(decimals, 0)}f}"


def summary_table(tree: Any, var_names: Sequence[str] | None = None,
                  hdi_prob: float = HDI_PROB) -> list[dict[str, Any]]:
    """An ``az.summary``-style row per sampled value, with units and rank-test p-values.

    Each row: ``variable`` (name with coordinates), ``label`` (symbol and units), ``units``,
    ``mean``, ``sd``, ``hdi_low``, ``hdi_high``, ``mcse_mean``, ``mcse_sd``, ``mcse_hdi``
    (the larger MCSE of the (1 ∓ prob)/2 quantiles, the MCSE used for the HDI bounds' digits),
    ``ess_bulk``, ``ess_tail``, ``r_hat`` (``arviz_stats.summary``, raw numbers), ``rank_p``
    (p-value of the multi-chain rank uniformity test that ``arviz_plots.plot_rank`` shows) and
    the same as rounded text in ``text`` (:func:`round_to_mcse`).
    """
    import arviz_stats as azs

    names = list(var_names) if var_names is not None else _variables(tree)
    ds = tree["posterior"].to_dataset()[names]
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=FutureWarning,
                                message=r"(Dataset\.to_array|DataTree\.ds) is deprecated")
        stats = azs.summary(ds, kind="all", ci_kind="hdi", ci_prob=hdi_prob, round_to="none",
                            fmt="xarray")
        tail = (1.0 - hdi_prob) / 2.0
        q_lo = azs.mcse(ds, method="quantile", prob=tail)
        q_hi = azs.mcse(ds, method="quantile", prob=1.0 - tail)
        ranks = ds.azstats.compute_ranks(dim=_SAMPLE_DIMS, relative=True)
        if ds.sizes["chain"] > 1:
            p_values = ranks.azstats.mchain_uniformity_test(dim=_SAMPLE_DIMS)[0]
        else:
            p_values = None
    pct = f"{100 * hdi_prob:g}"
    rows = []
    for n in names:
        attrs = tree["posterior"][n].attrs
        for sel in _elements(ds[n]):
            col = stats[n].sel(sel) if sel else stats[n]

            def get(key: str, col: Any = col) -> float:
                return float(col.sel(summary=key).values)

            suffix = "[" + ", ".join(str(v) for v in sel.values()) + "]" if sel else ""
            row = {"variable": n + suffix, "label": _label(n, attrs, units=False) + suffix,
                   "units": str(attrs.get("units", "")),
                   "mean": get("mean"), "sd": get("sd"),
                   "hdi_low": get(f"hdi{pct}_lb"), "hdi_high": get(f"hdi{pct}_ub"),
                   "mcse_mean": get("mcse_mean"), "mcse_sd": get("mcse_sd"),
                   "mcse_hdi": max(float(q_lo[n].sel(sel).values),
                                   float(q_hi[n].sel(sel).values)),
                   "ess_bulk": get("ess_bulk"), "ess_tail": get("ess_tail"),
                   "r_hat": get("r_hat"),
                   "rank_p": None if p_values is None else float(p_values[n].sel(sel).values)}
            row["text"] = {
                "mean": round_to_mcse(row["mean"], row["mcse_mean"]),
                "sd": round_to_mcse(row["sd"], row["mcse_sd"]),
                "hdi": f"[{round_to_mcse(row['hdi_low'], row['mcse_hdi'])}, "
                       f"{round_to_mcse(row['hdi_high'], row['mcse_hdi'])}]",
                "mcse_mean": _two_digits(row["mcse_mean"]),
                "mcse_sd": _two_digits(row["mcse_sd"]),
                "ess_bulk": "—" if not math.isfinite(row["ess_bulk"]) else
                f"{math.floor(row['ess_bulk'])}",
                "ess_tail": "—" if not math.isfinite(row["ess_tail"]) else
                f"{math.floor(row['ess_tail'])}",
                "r_hat": "—" if not math.isfinite(row["r_hat"]) else f"{row['r_hat']:.3f}",
                "rank_p": "—" if row["rank_p"] is None else f"{row['rank_p']:.2f}",
                "units": pretty_units(row["units"]) or "1"}
            rows.append(row)
    return rows


# ----------------------------------------------------------------------------------------------
# the plots


def _envelope_alpha() -> float:
    from arviz_base import rcParams

    return 1.0 - float(rcParams["stats.envelope_prob"])


_LAYOUT = {"figure_kwargs": {"layout": "constrained"}}  # titles and labels do not overlap


def _figsize(rows: int, width: float = 12.0, per_row: float = 2.2) -> dict[str, Any]:
    return {"figure_kwargs": {"figsize": (width, 0.9 + per_row * max(rows, 1)),
                              "layout": "constrained"}}


def _titled(pc: Any, title: str) -> Any:
    if title:
        fig = pc.get_viz("figure")
        fig = getattr(fig, "item", lambda: fig)() if not hasattr(fig, "savefig") else fig
        fig.suptitle(title)
    return pc


def _plots(tree: Any, summary: Mapping[str, Any] | None) -> Iterator[tuple[str, Any]]:
    """The dashboard's PlotCollections, one at a time.

    So that each is saved and closed before the next is drawn.
    """
    import arviz_plots as azp

    names = _variables(tree)
    post = tree["posterior"]
    chains = post.sizes["chain"] > 1
    full, short = _labeller(tree, names), _labeller(tree, names, short=True)
    rows = _pages(tree, names, PER_PAGE, by_group=True)  # trace: one row per value
    grid = _pages(tree, names, GRID_PAGE, by_group=True)  # panels, GRID_COLUMNS a row
    plotted = list(dict.fromkeys(n for page in rows for n in page.variables))

    def grid_size(count: int) -> dict[str, Any]:
        return _figsize(math.ceil(count / GRID_COLUMNS), per_row=2.8)

    mpl = {"backend": "matplotlib"}
    for i, page in enumerate(rows):
        pc = azp.plot_trace_dist(tree, var_names=list(page.variables), coords=page.coords,
                                 compact=False, labeller=short if page.group else full,
                                 **mpl, **_figsize(page.num_values, per_row=1.8))
        if chains:
            pc.add_legend("chain")
        yield _key("trace", page, i == 0), _titled(pc, page.group)
    for i, page in enumerate(grid):
        pc = azp.plot_rank(tree, var_names=list(page.variables), coords=page.coords,
                           labeller=short if page.group else full, col_wrap=GRID_COLUMNS,
                           **mpl, **grid_size(page.num_values))
        if chains:
            pc.add_legend("chain")
        yield _key("rank", page, i == 0), _titled(pc, page.group)
    focus = ["lam"] if "lam" in names else names[:1]
    # the 95 % equal-tailed interval of the summary (arviz' default is 89 %)
    pc = azp.plot_dist(tree, var_names=focus, labeller=full, ci_kind="eti", ci_prob=0.95,
                       **mpl, **_LAYOUT)
    if summary is not None and summary.get("lambda_upper95_subluminal") is not None \
            and "lam" in focus:
        marks = [summary["lambda_lower95_superluminal"], summary["lambda_upper95_subluminal"]]
        azp.add_lines(pc, values=marks, visuals={"ref_line": {"linestyle": "--",
                                                               "color": "C3"}})
    yield "posterior", pc
    if "prior" in tree.children:
        shown = [n for n in plotted if n in tree["prior"].data_vars]
        for i, page in enumerate(_pages(tree, shown, GRID_PAGE, by_group=True)
                                 if shown else []):
            pc = azp.plot_prior_posterior(
                tree, var_names=list(page.variables), coords=page.coords,
                labeller=short if page.group else full, col_wrap=GRID_COLUMNS, **mpl,
                **grid_size(page.num_values))
            yield _key("prior_posterior", page, i == 0), _titled(pc, page.group)
    num_values = sum(len(_elements(post[n])) for n in plotted)
    if 1 < num_values <= MAX_PAIR:
        yield "pair", azp.plot_pair(tree, var_names=plotted, labeller=full, **mpl, **_LAYOUT)
    elif num_values > MAX_PAIR and "lam" in plotted:
        others = [n for n in plotted if n != "lam"]
        for i, page in enumerate(_pages(tree, others, GRID_PAGE, by_group=True)):
            pc = azp.plot_pair_focus(
                tree, "lam", var_names=list(page.variables), coords=page.coords,
                labeller=short if page.group else full, col_wrap=GRID_COLUMNS, **mpl,
                **grid_size(page.num_values))
            yield _key("pair", page, i == 0), _titled(pc, page.group)
    yield "energy", azp.plot_energy(tree, **mpl, **_LAYOUT)
    # local ESS of the first page (λ first); every value's ESS is in the table
    page = grid[0]
    yield "ess", azp.plot_ess(tree, var_names=list(page.variables), coords=page.coords,
                              labeller=full, col_wrap=GRID_COLUMNS, **mpl,
                              **grid_size(page.num_values))


class _Quiet(warnings.catch_warnings):
    """The warnings that drawing the dashboard may raise and that say nothing about it."""

    def __enter__(self) -> Any:
        out = super().__enter__()
        # matplotlib's tight/constrained layout may warn for crowded small panels; cosmetic
        warnings.filterwarnings("ignore", category=UserWarning, module="matplotlib")
        # arviz-plots 1.3.2 calls xarray APIs deprecated in xarray 2026.12 (same results)
        warnings.filterwarnings("ignore", category=FutureWarning,
                                message=r"(Dataset\.to_array|DataTree\.ds) is deprecated")
        return out


def plot_dashboard(tree: Any, summary: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The dashboard's PlotCollections, keyed by plot name (nothing written)."""
    with _Quiet():
        return dict(_plots(tree, summary))


def _save(pc: Any, path: Path) -> None:
    import matplotlib.pyplot as plt

    with atomic_path(path) as tmp:
        pc.savefig(tmp, dpi=90, format="png")
    fig = pc.get_viz("figure")
    fig = getattr(fig, "item", lambda: fig)() if not hasattr(fig, "savefig") else fig
    plt.close(fig)


# ----------------------------------------------------------------------------------------------
# the page


def _fmt(x: Any) -> str:
    if x is None:
        return "—"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        return f"{x:.6g}"
    if isinstance(x, list | tuple):
        return "[" + ", ".join(_fmt(v) for v in x) + "]"
    if isinstance(x, dict):
        return ", ".join(f"{k}: {_fmt(v)}" for k, v in x.items())
    return str(x)


_ROWS = (
    ("model", "model"), ("sources", "sources"), ("num_events", "events"),
    ("kappa_star", "κ_* (card values)"), ("lambda_prior", "λ prior"),
    ("lambda_mean", "λ mean"), ("lambda_ci68", "λ 68 % interval"),
    ("lambda_ci95", "λ 95 % interval"),
    ("lambda_upper95_subluminal", "λ 95 % upper limit (subluminal)"),
    ("lambda_lower95_superluminal", "λ 95 % lower limit (superluminal)"),
    ("Lambda_limit_subluminal_GeV", "Λ > [GeV], subluminal"),
    ("Lambda_limit_superluminal_GeV", "Λ > [GeV], superluminal"),
    ("Lambda_limit_subluminal_EP", "Λ > [E_P], subluminal"),
    ("Lambda_limit_superluminal_EP", "Λ > [E_P], superluminal"),
    ("r_hat", "R̂ (max)"), ("ess_bulk", "bulk ESS (min)"), ("ess_tail", "tail ESS (min)"),
    ("divergences", "divergences"), ("tree_depth_saturated", "at max tree depth"),
    ("bfmi", "E-BFMI per chain"), ("diagnostics_ok", "diagnostics ok"),
    ("problems", "problems"), ("num_chains", "chains"), ("num_warmup", "warm-up / chain"),
    ("num_samples", "draws / chain"), ("sampling_wall_time_s", "sampling time [s]"),
)
_LAMBDA_KEYS = {"lambda_mean", "lambda_ci68", "lambda_ci95", "lambda_upper95_subluminal",
                "lambda_lower95_superluminal"}


def _lambda_mcse(tree: Any) -> dict[str, float]:
    """MCSEs of λ's mean and of the ends of its 68 % and 95 % equal-tailed intervals."""
    import arviz_stats as azs

    if "lam" not in tree["posterior"].data_vars:
        return {}
    da = tree["posterior"]["lam"]
    out = {"lambda_mean": float(azs.mcse(da, method="mean").values)}
    for key, tail in (("lambda_ci68", 0.16), ("lambda_ci95", 0.025)):
        out[key] = max(float(azs.mcse(da, method="quantile", prob=p).values)
                       for p in (tail, 1.0 - tail))
    return out


def _summary_cell(key: str, summary: Mapping[str, Any], lam_mcse: Mapping[str, float]) -> str:
    """A summary value; λ's and Λ's at the decimals their Monte Carlo errors allow.

    Λ = (H0 |λ|)^(-1/I) has the relative error (1/I) × that of the λ limit it comes from.
    """
    value = summary.get(key)
    limits = {"subluminal": ("lambda_upper95_subluminal", "lambda_upper95_mcse"),
              "superluminal": ("lambda_lower95_superluminal", "lambda_lower95_mcse")}
    if key in ("lambda_upper95_subluminal", "lambda_lower95_superluminal"):
        side = "subluminal" if "upper" in key else "superluminal"
        return round_to_mcse(value, summary.get(limits[side][1]))
    if key == "lambda_mean" and key in lam_mcse:
        return round_to_mcse(value, lam_mcse[key])
    if key in ("lambda_ci68", "lambda_ci95") and key in lam_mcse and value is not None:
        return "[" + ", ".join(round_to_mcse(v, lam_mcse[key]) for v in value) + "]"
    if key.startswith("Lambda_limit_") and value is not None:
        lam, mcse = (summary.get(k) for k in limits[key.split("_")[2]])
        if lam and mcse is not None:
            rel = float(mcse) / (int(summary.get("order", 1)) * abs(float(lam)))
            return round_to_mcse(value, abs(float(value)) * rel)
    return _fmt(value)


def _captions(alpha: float) -> dict[str, str]:
    return {
        "trace": "Trace (right) and marginal posterior (left) of each sampled value; one colour "
                 "per chain (legend). Chains that sample the same distribution overlap.",
        "rank": "Rank plots: for each chain (one colour each), the difference between the "
                "empirical CDF of its draws' fractional ranks (ranks among all chains' draws) "
                "and the uniform CDF. Flat curves near 0: the chains mix. The number p on each "
                "panel is the p-value of arviz-stats' multi-chain rank uniformity test "
                "(plot_rank method 'mtc_c', Tesso et al., arXiv:2603.02928): the probability, "
                "if every chain sampled the same distribution, of differences between the "
                "chains' rank distributions at least as large as those seen. A p below "
                f"α = {alpha:g} (1 − envelope_prob) flags the variable, and the draws that "
                "contribute most to the difference are marked. With k values tested, about "
                "k·α of them are flagged by chance alone. The test is not part of the "
                "diagnostics verdict at the top of this page.",
        "posterior": "Posterior with the one-sided 95 % limits (dashed), the 95 % equal-tailed "
                     "interval (bar) and the mean",
        "prior_posterior": "Prior (drawn from the model without its likelihood) against the "
                           "posterior",
        "pair": "Pair plot of the sampled values (λ against each of the others when there are "
                "many)",
        "energy": "Energy: marginal energy against the energy transitions; their mismatch is "
                  "what E-BFMI measures (E-BFMI < 0.3 is a problem)",
        "ess": "Local effective sample size of each sampled value",
    }


def _caption(name: str, captions: Mapping[str, str]) -> str:
    base = re.match(r"(prior_posterior|trace|rank|posterior|pair|energy|ess)", name)
    text = captions.get(base.group(1) if base else name, name)
    part = name[len(base.group(1)):].lstrip("_") if base else ""
    return f"{text} ({part})" if part else text


def _table_html(rows: Sequence[Mapping[str, Any]], hdi_prob: float) -> str:
    head = ("<tr><th>variable</th><th>units</th><th>mean</th><th>sd</th>"
            f"<th>{100 * hdi_prob:g} % HDI</th><th>MCSE mean</th><th>MCSE sd</th>"
            "<th>ESS bulk</th><th>ESS tail</th><th>R̂</th><th>rank p</th></tr>")
    body = "\n".join(
        "<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in (
            r["label"], r["text"]["units"], r["text"]["mean"], r["text"]["sd"],
            r["text"]["hdi"], r["text"]["mcse_mean"], r["text"]["mcse_sd"],
            r["text"]["ess_bulk"], r["text"]["ess_tail"], r["text"]["r_hat"],
            r["text"]["rank_p"])) + "</tr>" for r in rows)
    return f"<table class='params'>\n{head}\n{body}\n</table>"


def _html(summary: Mapping[str, Any], images: Mapping[str, str],
          rows: Sequence[Mapping[str, Any]], alpha: float,
          lam_mcse: Mapping[str, float] | None = None) -> str:
    unit = pretty_units(summary.get("lambda_unit"))

    def label(key: str, text: str) -> str:
        return f"{text} [{unit}]" if key in _LAMBDA_KEYS and unit else text

    table = "\n".join(
        f"<tr><th>{html.escape(label(key, text))}</th>"
        f"<td>{html.escape(_summary_cell(key, summary, lam_mcse or {}))}</td></tr>"
        for key, text in _ROWS if key in summary)
    ok = summary.get("diagnostics_ok")
    verdict = ("<p class='ok'>Diagnostics passed.</p>" if ok else
               "<p class='bad'>Diagnostics FAILED: "
               + html.escape("; ".join(summary.get("problems", []))) + "</p>")
    verdict += ("<p class='note'>The verdict is that of <code>arviz_stats.diagnose</code>: no "
                "divergent transition, none at the maximum tree depth, E-BFMI ≥ 0.3 in every "
                "chain, bulk ESS ≥ 100 per chain and rank-normalised split R̂ ≤ 1.01 for every "
                "sampled value. The rank plots' p-values (below) are not part of it.</p>")
    captions = _captions(alpha)
    figs = "\n".join(
        f"<figure><img src='{html.escape(src)}' alt='{html.escape(name)}'>"
        f"<figcaption>{html.escape(_caption(name, captions))}</figcaption></figure>"
        for name, src in images.items())
    notes = "".join(f"<li>{html.escape(n)}</li>" for n in summary.get("lambda_notes", []))
    raw = html.escape(json.dumps(summary, indent=2, default=str))
    title = f"bayeslag fit: {summary.get('model', '')} — {', '.join(summary.get('sources', []))}"
    digits = ("Digits: mean and sd are rounded at the decimal of the leading digit of their "
              "Monte Carlo standard error (MCSE mean, MCSE sd), the HDI bounds at that of the "
              "larger MCSE of the 2.5 % and 97.5 % quantiles; the digits beyond are noise of "
              "the sampler. MCSEs to two significant digits. rank p: the p-value of the "
              "multi-chain rank uniformity test of the rank plots (see their caption); a small "
              "p means the chains disagree. Units as in PHYSICS.md (λ in s TeV^-I for a card "
              "of order I).")
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>
body {{ font-family: sans-serif; margin: 2em; max-width: 75em; }}
table {{ border-collapse: collapse; margin-bottom: 1.5em; }}
th, td {{ border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: left; }}
table.params td {{ text-align: right; font-variant-numeric: tabular-nums; }}
table.params td:first-child {{ text-align: left; }}
th {{ background: #f4f4f4; }}
.ok {{ color: #176117; font-weight: bold; }} .bad {{ color: #a11; font-weight: bold; }}
.note {{ color: #444; }}
figure {{ margin: 1em 0; }} img {{ max-width: 100%; border: 1px solid #eee; }}
figcaption {{ max-width: 60em; }}
</style></head><body>
<h1>{html.escape(title)}</h1>
{verdict}
<h2>Summary</h2>
<table>
{table}
</table>
<h2>Sampled variables</h2>
{_table_html(rows, HDI_PROB)}
<p class='note'>{html.escape(digits)}</p>
{"<ul>" + notes + "</ul>" if notes else ""}
<h2>Diagnostics</h2>
{figs}
<details><summary>summary.json</summary><pre>{raw}</pre></details>
</body></html>
"""


def write_dashboard(tree: Any, summary: Mapping[str, Any], out_dir: str | Path) -> dict[str, Path]:
    """Write the dashboard PNGs and ``dashboard.html`` into ``out_dir``.

    ``tree`` is the ArviZ-native tree of ``posterior.nc``
    (:func:`bayeslag.inference.datatree.arviz_datatree`) or the site-named one of
    :func:`bayeslag.inference.sample` (then without the prior–posterior plot).

    Returns
    -------
    dict of name → path
        ``trace``, ``rank``, ``posterior``, ``energy``, ``ess`` PNGs; ``prior_posterior``
        with a ``prior`` group; ``pair`` when more than one value is sampled; further pages
        (``trace_SOURCE``, ...) when there are many; and ``html``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files: dict[str, Path] = {}
    with _Quiet():
        for name, pc in _plots(tree, summary):
            path = out / f"{name}.png"
            _save(pc, path)
            files[name] = path
    rows = summary_table(tree)
    page = out / "dashboard.html"
    atomic_write_text(page, _html(summary, {k: v.name for k, v in files.items()}, rows,
                                  _envelope_alpha(), _lambda_mcse(tree)))
    files["html"] = page
    return files
