"""The control block diagrams of the paper's "General architecture" section, derived from a
model's factor graph rather than drawn by hand.

Two blocks, found from the factors:

- **estimation**: the factors that do not involve the action latent, and the latents they
  infer. For the u-AIC these are the state terms (sensors and prediction); for the AIC,
  whose graph has no action latent, every factor, goal prior included.
- **control**: the factors that involve the action latent (the u-AIC's p(u|x) and its
  priors). The AIC has no such factor: its action follows the chain rule
  u' = -kappa_a sum_y dF/dy, so its control block is that law, and it reads what dF/dy
  depends on: the factors that touch an observed input, and their nodes.

Arrows: an input feeds the blocks whose factors touch it; estimation feeds control with
the beliefs the control factors (or the sensor factors, for the AIC) read; control emits
the action. So the AIC comes out with mu_g -> estimation and y -> estimation and control,
the u-AIC with y -> estimation and mu_g -> control, as in the paper's two figures.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import networkx as nx

import factorgraph_ai as fgai
from factorgraph_ai import Factor, ModelError

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure, SubFigure

ESTIMATION, CONTROL = "estimation", "control"
SENSORS = "y"  # the observed inputs, grouped into one arrow as in the paper

# how the drawing writes the usual node names (mathtext); other names are shown as they are
_TEX = {
    "y": "y",
    "mu_g": r"\mu_g",
    "mu_g_dot": r"\dot{\mu}_g",
    "x_hat": r"\hat{x}",
    "I": "I",
    "u_ol": "u_{ol}",
    "u_p": "u_p",
    "u": "u",
    "x": r"\mu_x",
    "mu": r"\mu",
    "y_q": "y_q",
    "y_dq": r"y_{\dot q}",
}


def _graph_of(obj: Any) -> fgai.FactorGraph:
    if isinstance(obj, fgai.FactorGraph):
        return obj
    graph = getattr(obj, "graph", None)
    if isinstance(graph, fgai.FactorGraph):
        return graph
    raise ModelError(
        f"block_diagram takes a FactorGraph or a controller with a .graph, not {type(obj).__name__}"
    )


def _slot_label(name: str, order: int) -> str:
    return name + "'" * order


@dataclass(frozen=True)
class _Partition:
    """A graph's factors shared out between the two blocks (see the module docstring)."""

    action: str
    explicit: bool  # the action is a latent of the graph (u-AIC), not the chain-rule law (AIC)
    estimation: list[Factor]  # the factors without the action latent
    control: list[Factor]  # the factors with it
    reads: list[Factor]  # what control reads: its own factors, or those dF/dy flows through
    latents: set[str]  # every latent of the graph
    estimated: list[str]  # the latents estimation infers, in declaration order
    rule: str
    law: str | None


def _partition(graph: fgai.FactorGraph, action: str) -> _Partition:
    latents = {n.name for n in graph.latents}
    explicit = action in latents
    est_factors = [f for f in graph.factors if action not in f.node_names()]
    ctl_factors = [f for f in graph.factors if action in f.node_names()]
    if explicit:
        reads, law = ctl_factors, None
        rule = f"factors with the action latent '{action}'"
    else:
        # the chain-rule action: dF/dy is nonzero only through the factors that touch y
        observed = {n.name for n in graph.inputs if n.kind == "observed"}
        reads = [f for f in graph.factors if set(f.node_names()) & observed]
        rule = "the chain-rule law u' = -kappa_a sum_y dF/dy (no action latent in the graph)"
        law = "u' = -kappa_a sum_y dF/dy"
    estimated = sorted(
        {n for f in est_factors for n in f.node_names() if n in latents and n != action},
        key=list(graph.nodes).index,
    )
    return _Partition(action, explicit, est_factors, ctl_factors, reads, latents, estimated, rule, law)


def _sensor_grouping(graph: fgai.FactorGraph, group_sensors: bool) -> Callable[[str], str]:
    """The diagram node of an input: the observed inputs share one node "y" when grouped."""
    observed = {n.name for n in graph.inputs if n.kind == "observed"}

    def group(name: str) -> str:
        return SENSORS if (group_sensors and name in observed) else name

    return group


def _add_blocks(d: nx.DiGraph, part: _Partition) -> None:
    d.add_node(
        ESTIMATION,
        kind="block",
        factors=[f.name for f in part.estimation],
        latents=part.estimated,
        rule=f"factors without the action latent '{part.action}'",
    )
    d.add_node(
        CONTROL,
        kind="block",
        factors=[f.name for f in part.control],
        latents=[part.action] if part.explicit else [],
        rule=part.rule,
        law=part.law,
        reads=[f.name for f in part.reads],
    )


def _add_inputs(
    d: nx.DiGraph, graph: fgai.FactorGraph, part: _Partition, group: Callable[[str], str]
) -> None:
    """The input nodes, in declaration order, and an edge to each block whose factors touch them."""
    for node in graph.inputs:
        key = group(node.name)
        if key not in d:
            d.add_node(key, kind=node.kind, label=key, members=[])
        d.nodes[key]["members"].append(node.name)
    for block, factors in ((ESTIMATION, part.estimation), (CONTROL, part.reads)):
        for f in factors:
            for name in f.node_names():
                if name in part.latents:
                    continue
                key = group(name)
                if d.has_edge(key, block):
                    if f.name not in d.edges[key, block]["via"]:
                        d.edges[key, block]["via"].append(f.name)
                else:
                    d.add_edge(key, block, via=[f.name], label=key)


def _add_belief_edge(d: nx.DiGraph, part: _Partition) -> None:
    """Estimation -> control, labelled with the estimated entries that control's factors read."""
    estimated = part.estimated
    slots = sorted(
        {s for f in part.reads for s in f.residual.slots() if s[0] in estimated},
        key=lambda s: (estimated.index(s[0]), s[1]),
    )
    if slots:
        d.add_edge(
            ESTIMATION,
            CONTROL,
            via=[f.name for f in part.reads if set(f.node_names()) & set(estimated)],
            label=", ".join(_slot_label(*s) for s in slots),
            beliefs=slots,
        )


def _add_action(d: nx.DiGraph, part: _Partition, coupled: bool) -> None:
    """The action node fed by control; with ``coupled`` also control -> estimation."""
    action, explicit = part.action, part.explicit
    d.add_node(action, kind="action", label=action)
    d.add_edge(CONTROL, action, via=[f.name for f in part.control] if explicit else [part.law], label=action)
    if explicit and coupled:
        # UAIC(couple_action_to_state=True): the state descends the full dF/dmu_x, action terms included
        d.add_edge(
            CONTROL,
            ESTIMATION,
            via=[f.name for f in part.control if set(f.node_names()) & set(part.estimated)],
            label=action,
        )


def block_diagram(obj: Any, action: str = "u", group_sensors: bool = True) -> nx.DiGraph:
    """The estimation / control block diagram of a controller or a graph, as a DiGraph.

    Nodes: the two blocks (kind "block", with their ``factors``, ``latents`` and a ``rule``
    saying how they were found), the inputs (kind "observed" or "given"; the observed ones
    grouped into one node "y" with ``members`` unless ``group_sensors=False``) and the action
    (kind "action"). Edges carry ``via`` (the factors that make the connection) and
    ``label`` (what flows: an input's name, or the beliefs estimation hands to control).
    """
    graph = _graph_of(obj)
    part = _partition(graph, action)
    d = nx.DiGraph(name=graph.name, explicit_action=part.explicit)
    _add_blocks(d, part)
    _add_inputs(d, graph, part, _sensor_grouping(graph, group_sensors))
    _add_belief_edge(d, part)
    _add_action(d, part, coupled=bool(getattr(obj, "couple_action_to_state", False)))
    return d


def blocks_to_dot(diagram: nx.DiGraph) -> str:
    """DOT text of a block diagram (a graphviz digraph, left to right)."""

    def q(*lines: object) -> str:  # one quoted DOT string; several lines are joined with DOT's \n
        return '"' + "\\n".join(str(t).replace("\\", "\\\\").replace('"', '\\"') for t in lines) + '"'

    lines = [
        f"digraph {q(diagram.graph.get('name', 'blocks') + ' blocks')} {{",
        "  rankdir=LR;",
        '  node [fontname="Helvetica"];',
    ]
    for name, attrs in diagram.nodes(data=True):
        if attrs["kind"] == "block":
            inside = attrs.get("law") or ", ".join(attrs["factors"])
            lines.append(f"  {q(name)} [shape=box, label={q(name, inside)}];")
        elif attrs["kind"] == "action":
            lines.append(f"  {q(name)} [shape=plaintext, label={q(name)}];")
        else:
            members = attrs.get("members", [name])
            label = name if members == [name] else f"{name} = [{', '.join(members)}]"
            lines.append(f"  {q(name)} [shape=plaintext, label={q(label)}];")
    for a, b, attrs in diagram.edges(data=True):
        label = f", label={q(attrs['label'])}" if CONTROL in (a, b) and ESTIMATION in (a, b) else ""
        lines.append(f"  {q(a)} -> {q(b)} [tooltip={q(', '.join(map(str, attrs['via'])))}{label}];")
    lines.append("}")
    return "\n".join(lines) + "\n"


def _tex(label: str) -> str:
    parts = [p.strip() for p in label.split(",")]
    out = []
    for p in parts:
        base, primes = p.rstrip("'"), len(p) - len(p.rstrip("'"))
        out.append(_TEX.get(base, base.replace("_", r"\_")) + "'" * primes)
    return "$" + ", ".join(out) + "$"


def _box_text(diagram: nx.DiGraph, name: str) -> tuple[str, int]:
    """What a block's box shows under its title, and how many lines that is."""
    attrs = diagram.nodes[name]
    if attrs.get("law"):
        return r"$\dot u = -\kappa_a \sum_y \partial F / \partial y$", 1
    # in the paper's notation, as every other label of the drawing (was ASCII p(mu''|mu'))
    return "\n".join(fgai.math_label(f) for f in attrs["factors"]), len(attrs["factors"])


@dataclass(frozen=True)
class _Layout:
    """Where the drawing puts things: the boxes' size (w, h) and centres, the inputs on the
    left (feeding estimation) and on top (feeding control only), and every label's position."""

    w: float
    h: float
    boxes: dict[str, tuple[float, float]]
    left: list[str]
    top: list[str]
    action: str
    pos: dict[str, tuple[float, float]]

    @property
    def route(self) -> float:
        """The height of the arrows that pass below the estimation block."""
        return -self.h / 2 - 0.6


def _layout(diagram: nx.DiGraph) -> _Layout:
    lines = max(_box_text(diagram, b)[1] for b in (ESTIMATION, CONTROL))
    w, h = 2.6, max(1.5, 0.8 + 0.2 * lines)
    boxes = {ESTIMATION: (3.0, 0.0), CONTROL: (7.0, 0.0)}  # centres
    inputs = [n for n in diagram.nodes if diagram.nodes[n]["kind"] in ("observed", "given")]
    # inputs of estimation on the left; those that also feed control last, so their line runs clear below
    left = sorted(
        [n for n in inputs if diagram.has_edge(n, ESTIMATION)], key=lambda n: diagram.has_edge(n, CONTROL)
    )
    top = [n for n in inputs if diagram.has_edge(n, CONTROL) and n not in left]
    pos = {n: (0.3, (len(left) - 1) / 2 * 0.9 - i * 0.9) for i, n in enumerate(left)}
    pos.update(
        {n: (boxes[CONTROL][0] + (i - (len(top) - 1) / 2) * 0.75, h / 2 + 1.2) for i, n in enumerate(top)}
    )
    action = next(n for n in diagram.nodes if diagram.nodes[n]["kind"] == "action")
    pos[action] = (boxes[CONTROL][0] + w / 2 + 1.5, 0.0)
    return _Layout(w, h, boxes, left, top, action, pos)


def _arrow(ax: Axes, a: tuple[float, float], b: tuple[float, float]) -> None:
    from matplotlib.patches import FancyArrowPatch

    ax.add_patch(
        FancyArrowPatch(
            a,
            b,
            arrowstyle="-|>",
            mutation_scale=12,
            lw=1.2,
            color="black",
            shrinkA=0,
            shrinkB=0,
            zorder=2,
        )
    )


def _draw_boxes(ax: Axes, diagram: nx.DiGraph, lay: _Layout) -> None:
    from matplotlib.patches import FancyBboxPatch

    w, h = lay.w, lay.h
    for name, (x, y) in lay.boxes.items():
        ax.add_patch(
            FancyBboxPatch(
                (x - w / 2, y - h / 2),
                w,
                h,
                boxstyle="round,pad=0.05",
                facecolor="white",
                edgecolor="black",
                lw=1.4,
                zorder=3,
            )
        )
        text, n = _box_text(diagram, name)
        ax.text(
            x,
            y + h / 2 - 0.3,
            name.capitalize(),
            ha="center",
            va="center",
            fontsize=11,
            weight="bold",
            zorder=4,
        )
        ax.text(x, y - 0.2, text, ha="center", va="center", fontsize=8 if n <= 3 else 7, zorder=4)


def _draw_input_labels(ax: Axes, diagram: nx.DiGraph, lay: _Layout) -> None:
    """Each input's name, and under a grouped one the inputs it stands for."""
    pos = lay.pos
    for n in lay.left + lay.top:
        members = diagram.nodes[n]["members"]
        ax.text(*pos[n], _tex(n), ha="center", va="center", fontsize=11, zorder=4)
        if members != [n]:
            ax.text(
                pos[n][0],
                pos[n][1] + 0.3,
                "(" + ", ".join(fgai.math_label(m) for m in members) + ")",
                ha="center",
                va="center",
                fontsize=7,
                color="0.3",
                zorder=4,
            )


def _draw_input_arrows(ax: Axes, diagram: nx.DiGraph, lay: _Layout) -> None:
    w, h, route = lay.w, lay.h, lay.route
    ex, _ = lay.boxes[ESTIMATION]
    cx, cy = lay.boxes[CONTROL]
    for n in lay.left:
        x, y = lay.pos[n]
        target = max(min(y * 0.6, h / 2 - 0.2), -h / 2 + 0.2)
        _arrow(ax, (x + 0.3, y), (ex - w / 2 - 0.08, target))
        if diagram.has_edge(n, CONTROL):  # down, along below the estimation block, up into control
            ax.plot([x, x, cx - 0.7], [y - 0.25, route, route], color="black", lw=1.2, zorder=2)
            _arrow(ax, (cx - 0.7, route), (cx - 0.7, cy - h / 2 - 0.08))
    for n in lay.top:
        x, y = lay.pos[n]
        _arrow(ax, (x, y - 0.22), (x, cy + h / 2 + 0.08))


def _draw_block_arrows(ax: Axes, diagram: nx.DiGraph, lay: _Layout) -> None:
    """Estimation -> control with the beliefs it hands over, and the feedback, if any."""
    w, h = lay.w, lay.h
    ex, ey = lay.boxes[ESTIMATION]
    cx, cy = lay.boxes[CONTROL]
    if diagram.has_edge(ESTIMATION, CONTROL):
        _arrow(ax, (ex + w / 2 + 0.08, ey), (cx - w / 2 - 0.08, cy))
        ax.text(
            (ex + cx) / 2,
            ey + 0.15,
            _tex(diagram.edges[ESTIMATION, CONTROL]["label"]),
            ha="center",
            va="bottom",
            fontsize=10,
        )
    if diagram.has_edge(CONTROL, ESTIMATION):  # only when the state descends the action's terms too
        back = -h / 2 - 0.35  # back along below the blocks
        ax.plot([cx, cx, ex], [cy - h / 2 - 0.08, back, back], color="black", lw=1.2, zorder=2)
        _arrow(ax, (ex, back), (ex, ey - h / 2 - 0.08))
        ax.text(
            (ex + cx) / 2,
            back - 0.05,
            _tex(diagram.edges[CONTROL, ESTIMATION]["label"]),
            ha="center",
            va="top",
            fontsize=10,
        )


def _draw_action(ax: Axes, lay: _Layout) -> None:
    cx, cy = lay.boxes[CONTROL]
    action = lay.action
    _arrow(ax, (cx + lay.w / 2 + 0.08, cy), (lay.pos[action][0] - 0.25, 0.0))
    ax.text(*lay.pos[action], _tex(action), ha="center", va="center", fontsize=11)


def _frame(ax: Axes, diagram: nx.DiGraph, lay: _Layout, title: str | None) -> None:
    """Limits that hold every label and arrow, equal aspect, no axes, and the title."""
    h, pos = lay.h, lay.pos
    below = any(diagram.has_edge(n, CONTROL) for n in lay.left)
    feedback = diagram.has_edge(CONTROL, ESTIMATION)
    low = min(
        ([lay.route - 0.3] if below else [])
        + ([-h / 2 - 0.8] if feedback else [])
        + [-h / 2 - 0.3]
        + [p[1] - 0.4 for p in pos.values()]
    )
    high = max([h / 2 + (1.5 if lay.top else 0.3)] + [p[1] + 0.4 for p in pos.values()])
    ax.set_xlim(-0.8, pos[lay.action][0] + 0.5)
    ax.set_ylim(low, high)
    ax.set_aspect("equal")
    ax.axis("off")
    ax.set_title(title if title is not None else diagram.graph.get("name", ""), fontsize=11)


def _render(diagram: nx.DiGraph, ax: Axes, title: str | None = None) -> None:
    lay = _layout(diagram)
    _draw_boxes(ax, diagram, lay)
    _draw_input_labels(ax, diagram, lay)
    _draw_input_arrows(ax, diagram, lay)
    _draw_block_arrows(ax, diagram, lay)
    _draw_action(ax, lay)
    _frame(ax, diagram, lay, title)


def draw_blocks(
    obj: Any, path: str | os.PathLike | None = None, ax: Axes | None = None, title: str | None = None
) -> Figure | SubFigure:
    """Draw the block diagram of a controller (or graph, or a diagram from ``block_diagram``)
    with matplotlib, left to right; save to ``path`` (.png or .svg). Returns the Figure (the
    one ``ax`` is drawn in when given, which may be a SubFigure)."""
    from matplotlib.figure import Figure

    diagram = obj if isinstance(obj, nx.DiGraph) else block_diagram(obj)
    fig: Figure | SubFigure
    if ax is None:
        fig = Figure(figsize=(8.0, 3.2), dpi=120)
        ax = fig.add_subplot(1, 1, 1)
    else:
        fig = ax.figure
    _render(diagram, ax, title)
    if path is not None:
        fgai.save_drawing(fig, path)
    return fig
