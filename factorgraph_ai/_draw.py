"""Drawing a factor graph: data first (networkx, DOT), pixels last (matplotlib).

The picture follows the paper's figure: circles for variables (observed ones filled
grey), a diamond for given inputs, small black squares for factors, labelled with their
names. Columns run left to right: given inputs, the factors they feed, the latents, the
sensor factors, the observed inputs.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import networkx as nx
import numpy as np

from ._errors import ModelError
from ._labels import math_label
from .files import save_figure, write_bytes

_FACTOR = "factor:"  # prefix keeps factor ids apart from node names (identifiers have no ':')


def _label(node) -> str:
    return node.name if node.orders == 1 else f"{node.name} ({node.orders} orders)"


def _plate(count) -> str:
    """The plate's caption: a family of N members is drawn once, inside a box t = 0..N-1."""
    return "" if count is None else f"t = 0..{count - 1}"


def to_networkx(graph: Any) -> nx.Graph:
    """Bipartite graph: variables (kind, dim, label) and factors (name, noise)."""
    g = nx.Graph(name=graph.name)
    for node in graph.nodes.values():
        count = node.count if node.is_family else None
        g.add_node(
            node.name,
            bipartite=0,
            kind=node.kind,
            dim=node.dim,
            orders=node.orders,
            label=_label(node),
            **({"count": count, "plate": _plate(count)} if count else {}),
        )
    for factor in graph.factors:
        fid = _FACTOR + factor.name
        g.add_node(
            fid,
            bipartite=1,
            kind="factor",
            name=factor.name,
            noise=factor.noise.describe(),
            label=factor.name,
            **({"count": factor.count, "plate": _plate(factor.count)} if factor.count else {}),
        )
        for name in factor.node_names():
            g.add_edge(fid, name)
    return g


def _quote(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def to_dot(graph) -> str:
    """DOT text of the graph (graphviz's undirected 'graph'), stable for a given declaration."""
    lines = [f"graph {_quote(graph.name)} {{", "  rankdir=LR;", '  node [fontname="Helvetica"];']
    style = {
        "latent": "shape=circle, style=solid",
        "observed": 'shape=circle, style=filled, fillcolor="gray75"',
        "given": "shape=diamond, style=solid",
    }
    for node in graph.nodes.values():
        line = f"  {_quote(node.name)} [{style[node.kind]}, label={_quote(_label(node))}];"
        if node.is_family:  # a plate: graphviz draws a cluster as a box with its caption
            line = (
                f"  subgraph {_quote('cluster_' + node.name)} {{ label={_quote(_plate(node.count))}; "
                f"style=rounded; {line.strip()} }}"
            )
        lines.append(line)
    for factor in graph.factors:
        lines.append(
            f"  {_quote(_FACTOR + factor.name)} [shape=square, style=filled, fillcolor=black, "
            f'width=0.15, label="", xlabel={_quote(factor.name)}, tooltip={_quote(factor.noise.describe())}];'
        )
    for factor in graph.factors:
        for name in factor.node_names():
            lines.append(f"  {_quote(_FACTOR + factor.name)} -- {_quote(name)};")
    lines.append("}")
    return "\n".join(lines) + "\n"


def layout(graph) -> dict:
    """Positions (x, y) for every node and factor id, columns left to right."""
    g = to_networkx(graph)
    kinds = nx.get_node_attributes(g, "kind")
    pos = {}
    latents = [n.name for n in graph.latents]
    for i, name in enumerate(latents):
        pos[name] = (2.0, -1.5 * i)

    def column_of_factor(fid):
        neigh = {kinds[n] for n in g[fid]}
        return 3.0 if "observed" in neigh else 1.0

    factors = [_FACTOR + f.name for f in graph.factors]
    for col in (1.0, 3.0):
        members = [f for f in factors if column_of_factor(f) == col]
        wanted = {f: _mean_y([pos[n] for n in g[f] if n in pos], default=0.0) for f in members}
        pos.update({f: (col, y) for f, y in _spread(wanted).items()})
    for kind, col in (("given", 0.0), ("observed", 4.0)):
        members = [n.name for n in graph.nodes.values() if n.kind == kind]
        wanted = {n: _mean_y([pos[f] for f in g[n] if f in pos], default=0.0) for n in members}
        pos.update({n: (col, y) for n, y in _spread(wanted).items()})
    return pos


def _mean_y(points, default):
    return float(np.mean([p[1] for p in points])) if points else default


def _spread(wanted: dict, gap: float = 1.2) -> dict:
    """Keep the wanted heights' order, push items at least ``gap`` apart, keep their centre."""
    if not wanted:
        return {}
    items = sorted(wanted, key=lambda k: -wanted[k])
    ys = [wanted[items[0]]]
    for k in items[1:]:
        ys.append(min(wanted[k], ys[-1] - gap))
    shift = np.mean([wanted[k] for k in items]) - np.mean(ys)
    return {k: y + shift for k, y in zip(items, ys)}


def _render(graph, ax, title=None):
    from matplotlib.patches import Circle, Polygon, Rectangle

    g = to_networkx(graph)
    pos = layout(graph)
    kinds = nx.get_node_attributes(g, "kind")
    radius = 0.32
    centre = _mean_y(list(pos.values()), default=0.0)
    for a, b in g.edges():
        (xa, ya), (xb, yb) = pos[a], pos[b]
        ax.plot([xa, xb], [ya, yb], color="black", lw=1.0, zorder=1)
    for name, (x, y) in pos.items():
        kind = kinds[name]
        if kind == "factor":
            s = 0.16
            ax.add_patch(Rectangle((x - s / 2, y - s / 2), s, s, color="black", zorder=3))
            # label on the outer side, away from the edges that converge on the latents
            above = y >= centre
            ax.text(
                x,
                y + (0.16 if above else -0.16),
                math_label(g.nodes[name]["name"]),
                ha="center",
                va="bottom" if above else "top",
                fontsize=LABEL_POINTS,
                zorder=4,
            )
            continue
        if kind == "given":
            r = radius * 1.25
            ax.add_patch(
                Polygon(
                    [(x - r, y), (x, y + r), (x + r, y), (x, y - r)],
                    closed=True,
                    facecolor="white",
                    edgecolor="black",
                    lw=1.2,
                    zorder=2,
                )
            )
        else:
            face = "0.75" if kind == "observed" else "white"
            ax.add_patch(Circle((x, y), radius, facecolor=face, edgecolor="black", lw=1.2, zorder=2))
        node = graph.nodes[name]
        detail = f"{node.dim}" + (f"x{node.orders}" if node.orders > 1 else "")
        if _fits_inside(name):
            ax.text(x, y, math_label(name), ha="center", va="center", fontsize=NAME_POINTS, zorder=4)
        else:  # never shrink a long name below a legible size: write it under the glyph instead
            detail = f"{math_label(name)}  {detail}"
        ax.text(
            x,
            y - radius - 0.08,
            detail,
            ha="center",
            va="top",
            fontsize=LABEL_POINTS - 1,
            color="0.2",
            zorder=4,
        )
    xs = [p[0] for p in pos.values()] or [0.0]
    ys = [p[1] for p in pos.values()] or [0.0]
    _draw_plates(graph, ax, pos, radius)
    _draw_key(ax)
    ax.set_xlim(min(xs) - 0.7, max(xs) + 0.7)
    ax.set_ylim(min(ys) - 0.8, max(ys) + 0.7)
    ax.set_aspect("equal")
    ax.axis("off")
    ax.set_title(title if title is not None else graph.name, fontsize=10)


#: Font sizes of the drawings, in points: never smaller, however many joints.
NAME_POINTS, LABEL_POINTS = 9, 8


def _fits_inside(name: str) -> bool:
    """Whether a node's name fits inside its glyph at NAME_POINTS (accents take no width)."""
    visible = name.replace("_hat", "").replace("_dot", "").replace("_", "")
    return len(visible) <= 4


def _draw_key(ax) -> None:
    """A key for the glyphs: latent, observed, given input, factor."""
    from matplotlib.lines import Line2D

    def glyph(marker: str, face: str, label: str) -> Line2D:
        return Line2D(
            [], [], ls="", marker=marker, markersize=9, markerfacecolor=face, markeredgecolor="k", label=label
        )

    handles = [
        glyph("o", "white", "latent (belief)"),
        glyph("o", "0.75", "observed (sensors)"),
        glyph("D", "white", "given input"),
        glyph("s", "black", "factor"),
    ]
    ax.legend(
        handles=handles,
        loc="upper center",
        bbox_to_anchor=(0.5, 0.0),
        ncol=4,
        fontsize=LABEL_POINTS - 1,
        frameon=False,
        handletextpad=0.3,
        columnspacing=1.0,
    )


def _draw_plates(graph, ax, pos, radius) -> None:
    """A rounded box with its caption t = 0..N-1 around each family, drawn once, not N times."""
    from matplotlib.patches import FancyBboxPatch

    for node in graph.nodes.values():
        if not node.is_family:
            continue
        x, y = pos[node.name]
        pad = radius + 0.12
        ax.add_patch(
            FancyBboxPatch(
                (x - pad, y - pad - 0.12),
                2 * pad,
                2 * pad + 0.12,
                boxstyle="round,pad=0.02",
                facecolor="none",
                edgecolor="0.3",
                lw=0.9,
                zorder=1,
            )
        )
        ax.text(x, y - pad - 0.2, _plate(node.count), ha="center", va="top", fontsize=6, zorder=4)


def _figure(n_panels: int, graphs):
    from matplotlib.figure import Figure

    heights = [max(1, len(g.latents), len(g.inputs) // 2 + 1) for g in graphs]
    return Figure(figsize=(4.2 * n_panels, 1.6 + 1.1 * max(heights)), dpi=120)


def save_drawing(fig: Any, path: str | os.PathLike) -> Path:
    """Save a drawing's figure to a .png or .svg file, atomically (the toolkit's one writer)."""
    path = Path(path)
    if path.suffix.lower() not in (".png", ".svg"):
        raise ModelError(f"cannot draw to '{path}': use a .png or .svg file name")
    return save_figure(fig, path, bbox_inches="tight")


ENGINES = ("matplotlib", "graphviz")


def draw(
    graph: Any,
    path: str | os.PathLike | None = None,
    ax: Any = None,
    title: str | None = None,
    engine: str = "matplotlib",
) -> Any:
    """Render the graph into ``ax`` or a new figure and save it to ``path`` (.png/.svg).

    ``engine="graphviz"`` renders the DOT text with graphviz's ``dot`` program instead (it must
    be installed) and returns the path written."""
    if engine not in ENGINES:
        raise ModelError(f"unknown drawing engine {engine!r}; use one of {', '.join(ENGINES)}")
    if engine == "graphviz":
        return _draw_with_graphviz(graph, path)
    if ax is not None:
        _render(graph, ax, title)
        if path is not None:
            save_drawing(ax.figure, path)
        return ax
    fig = _figure(1, [graph])
    _render(graph, fig.add_subplot(1, 1, 1), title)
    if path is not None:
        save_drawing(fig, path)
    return fig


def _draw_with_graphviz(graph: Any, path: str | os.PathLike | None) -> Path:
    import shutil
    import subprocess

    if path is None:
        raise ModelError("draw(engine='graphviz') writes a file: give a path ending in .png or .svg")
    path = Path(path)
    if path.suffix.lower() not in (".png", ".svg"):
        raise ModelError(f"cannot draw to '{path}': use a .png or .svg file name")
    dot = shutil.which("dot")
    if dot is None:
        raise ModelError(
            "draw(engine='graphviz') needs graphviz's 'dot' program on PATH (e.g. apt install "
            "graphviz); the default engine='matplotlib' needs nothing more"
        )
    done = subprocess.run(
        [dot, f"-T{path.suffix[1:].lower()}"], input=to_dot(graph).encode(), capture_output=True, timeout=60
    )
    if done.returncode != 0:
        raise ModelError(
            f"graphviz could not draw '{graph.name}': {done.stderr.decode(errors='replace').strip()}"
        )
    return write_bytes(path, done.stdout)


def draw_side_by_side(
    graphs: Sequence[Any], path: str | os.PathLike | None = None, titles: Sequence[str] | None = None
) -> Any:
    graphs = list(graphs)
    if titles is not None and len(titles) != len(graphs):
        raise ModelError(f"draw_side_by_side got {len(graphs)} graphs but {len(titles)} titles")
    fig = _figure(len(graphs), graphs)
    for i, g in enumerate(graphs):
        _render(g, fig.add_subplot(1, len(graphs), i + 1), None if titles is None else titles[i])
    if path is not None:
        save_drawing(fig, path)
    return fig
