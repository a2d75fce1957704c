"""The one figure style every figure of :mod:`factorgraph_ai.sims` uses, and its audit.

A figure a paper would print: fonts of 8 pt or more, a unit in every axis label (``[rad]``,
``[N m]``, ``[nats]`` for free energy, ``[-]`` for a dimensionless ratio), a title, a legend entry
for every mark and a mark for every legend entry, one colour per controller across figures,
bars on linear axes from zero with their values printed, and no axis whose tick labels repeat.

- :func:`styled` wraps a drawing function so that every text it creates follows the style.
- :func:`bars`, :func:`free_energy`, :func:`log_axis_if_wide` are the marks that went wrong
  before (log bars that did not start at zero, a log F axis over a 1e-5 relative range).
- :func:`audit` lists what breaks the style in a drawn figure; the tests run it on every figure
  the commands write.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np

if TYPE_CHECKING:  # matplotlib stays a lazy import at run time
    from matplotlib.typing import RcKeyType

__all__ = [
    "STYLE",
    "MIN_FONT_PT",
    "controller_color",
    "styled",
    "bars",
    "free_energy",
    "log_axis_if_wide",
    "mark_unsettled",
    "audit",
]

MIN_FONT_PT = 8.0
STYLE: dict[RcKeyType, float] = {
    "font.size": 9.0,
    "axes.titlesize": 10.0,
    "axes.labelsize": 9.0,
    "xtick.labelsize": 8.0,
    "ytick.labelsize": 8.0,
    "legend.fontsize": 8.0,
    "figure.titlesize": 11.0,
    "axes.formatter.useoffset": True,
    # plain tick labels: with mathtext every tick label went through matplotlib's mathtext
    # parser (its cache holds 50 strings), a fifth of a fault figure's drawing time; the offset
    # of free_energy() keeps its own mathtext formatter
    "axes.formatter.use_mathtext": False,
}

#: One colour per controller in every figure (matched on the name's start, most specific first).
_CONTROLLER_COLORS = (
    ("u-AIC", "tab:blue"),
    ("uAIC", "tab:blue"),
    ("AIC", "tab:orange"),
    ("PID", "tab:green"),
    ("horizon", "tab:purple"),
    ("zero", "0.4"),
)
_UNIT = re.compile(r"\[[^\]]+\]")
F = TypeVar("F", bound=Callable[..., Any])


def controller_color(name: str, fallback: str = "tab:gray") -> str:
    """The colour of the controller called ``name`` ("u-AIC + ff" is the u-AIC's blue)."""
    for prefix, color in _CONTROLLER_COLORS:
        if name.startswith(prefix):
            return color
    return fallback


def styled(draw: F) -> F:
    """Run ``draw`` under :data:`STYLE` (matplotlib reads font sizes when a text is created)."""

    @functools.wraps(draw)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        import matplotlib as mpl

        with mpl.rc_context(STYLE):  # STYLE's keys are typed as matplotlib's rc keys
            return draw(*args, **kwargs)

    return wrapper  # type: ignore[return-value]


def bars(
    ax: Any, labels: Sequence[str], values: Sequence[float], ylabel: str, title: str, fmt: str = "{:.3g}"
) -> None:
    """A bar chart on a linear axis from zero, each bar's value printed on it, coloured by
    controller where a label names one. A NaN bar (no value) is marked "n/a"."""
    v = np.asarray(values, float)
    shown = np.where(np.isfinite(v), v, 0.0)
    colors = [controller_color(label, "tab:blue") for label in labels]
    container = ax.bar(range(len(v)), shown, color=colors)
    ax.bar_label(container, labels=[fmt.format(x) if np.isfinite(x) else "n/a" for x in v], fontsize=8)
    ax.set_xticks(range(len(v)), list(labels), rotation=30, ha="right")
    top = float(np.nanmax(np.abs(shown))) if len(v) else 1.0
    ax.set_ylim(0.0, 1.15 * top if top > 0 else 1.0)
    ax.set_ylabel(ylabel)
    ax.set_title(title)


def free_energy(ax: Any, t: np.ndarray, values: np.ndarray, color: str, label: str = "free energy F") -> None:
    """F on a linear axis; matplotlib's offset (``+2.999e1``) keeps tick labels distinct when F
    moves by 1e-5 of its size, where a log axis printed the same label several times."""
    from matplotlib.ticker import ScalarFormatter

    ax.plot(t, values, color=color, lw=0.8, label=label)
    formatter = ScalarFormatter(useOffset=True, useMathText=True)
    formatter.set_powerlimits((-3, 4))
    ax.yaxis.set_major_formatter(formatter)
    ax.set_ylabel(f"{label} [nats]")


def log_axis_if_wide(ax: Any, values: np.ndarray, decades: float = 2.0) -> None:
    """A log y-axis only when the positive ``values`` span more than ``decades`` decades."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v) & (v > 0)]
    if v.size and np.log10(v.max() / v.min()) > decades:
        ax.set_yscale("log", nonpositive="mask")


def mark_unsettled(ax: Any, x: Sequence[float], settled: Sequence[float], ceiling: float) -> None:
    """Points that settled as markers, and an annotation (not a curve at a placeholder value) for
    each x whose run never settled; ``ceiling`` is the axis top the annotations sit under."""
    x_arr, s = np.asarray(x, float), np.asarray(settled, float)
    ok = np.isfinite(s)
    if ok.any():
        ax.plot(x_arr[ok], s[ok], "o-", color="tab:blue", label="settled")
    for xi in x_arr[~ok]:
        ax.annotate("did not\nsettle", (xi, ceiling), ha="center", va="top", fontsize=8, color="tab:red")
    ax.set_ylim(0.0, ceiling * 1.05)


def _visible_tick_labels(axis: Any) -> list[Any]:
    """The tick labels (major and minor) that are drawn inside the axis' view."""
    lo, hi = sorted(axis.get_view_interval())
    out = []
    for minor in (False, True):
        locs = axis.get_minorticklocs() if minor else axis.get_majorticklocs()
        labels = axis.get_ticklabels(minor=minor)
        out += [
            lab for loc, lab in zip(locs, labels) if lo <= loc <= hi and lab.get_visible() and lab.get_text()
        ]
    return out


def _tick_problems(ax: Any, where: str) -> list[str]:
    out = []
    for axis_name, axis in (("x", ax.xaxis), ("y", ax.yaxis)):
        if not axis.get_visible():
            continue
        labels = _visible_tick_labels(axis)
        texts = [t.get_text() for t in labels]
        if len(set(texts)) < len(texts):
            out.append(f"{where}: repeated {axis_name} tick labels {texts}")
        small = [t.get_fontsize() for t in labels if t.get_fontsize() < MIN_FONT_PT]
        if small:
            out.append(f"{where}: {axis_name} tick labels of {min(small):g} pt")
    return out


def _label_problems(ax: Any, where: str) -> list[str]:
    out = []
    for axis_name, axis, label in (("x", ax.xaxis, ax.get_xlabel()), ("y", ax.yaxis, ax.get_ylabel())):
        has_ticks = axis.get_visible() and any(t.get_text() for t in axis.get_ticklabels())
        categorical = axis_name == "x" and not _numeric(axis)
        if label and not _UNIT.search(label) and not categorical:
            out.append(f"{where}: {axis_name} label {label!r} has no unit in [...]")
        if has_ticks and not label and not categorical and not _shared_label(ax, axis_name):
            out.append(f"{where}: {axis_name} axis has tick labels but no label")
    return out


def _numeric(axis: Any) -> bool:
    texts = [t.get_text().replace("\u2212", "-") for t in axis.get_ticklabels() if t.get_text()]
    return all(re.fullmatch(r"[-+$\\0-9.{}^a-z×\s]*", t) for t in texts)


def _shared_label(ax: Any, axis_name: str) -> bool:
    """A shared axis may leave its label to its siblings (one x label under a column)."""
    group = ax.get_shared_x_axes() if axis_name == "x" else ax.get_shared_y_axes()
    siblings = group.get_siblings(ax)
    return any((s.get_xlabel() if axis_name == "x" else s.get_ylabel()) for s in siblings if s is not ax)


def _legend_problems(ax: Any, where: str) -> list[str]:
    legend = ax.get_legend()
    if legend is None:
        return []
    out = []
    for handle, text in zip(legend.legend_handles, legend.get_texts()):
        if handle is None or not _draws_something(handle):
            out.append(f"{where}: legend entry {text.get_text()!r} has no visible mark")
    return out


def _draws_something(handle: Any) -> bool:
    from matplotlib.lines import Line2D

    if isinstance(handle, Line2D):
        return handle.get_linestyle() not in ("None", "", " ") or handle.get_marker() not in (
            "None",
            "",
            None,
        )
    return True


def audit(fig: Any) -> list[str]:
    """What in a drawn ``fig`` breaks the style: repeated tick labels, small fonts, axis labels
    without a unit, tick labels without an axis label, legend entries with no mark, no title."""
    fig.canvas.draw()
    problems = []
    titled = bool(fig._suptitle and fig._suptitle.get_text())
    for k, ax in enumerate(fig.axes):
        if not ax.get_visible() or not ax.axison:
            continue
        where = f"axes {k} ({ax.get_title() or ax.get_ylabel() or 'untitled'})"
        problems += _tick_problems(ax, where) + _label_problems(ax, where) + _legend_problems(ax, where)
        titled = titled or bool(ax.get_title())
    if not titled:
        problems.append("the figure has no title")
    return problems
