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

import networkx as nx

import factorgraph_ai as fgai
from factorgraph_ai import ModelError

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


def _graph_of(obj) -> fgai.FactorGraph:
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


def block_diagram(obj, action: str = "u", group_sensors: bool = True) -> nx.DiGraph:
    """The estimation / control block diagram of a controller or a graph, as a DiGraph.

    Nodes: the two blocks (kind "block", with their ``factors``, ``latents`` and a ``rule``
    saying how they were found), the inputs (kind "observed" or "given"; the observed ones
    grouped into one node "y" with ``members`` unless ``group_sensors=False``) and the action
    (kind "action"). Edges carry ``via`` (the factors that make the connection) and
    ``label`` (what flows: an input's name, or the beliefs estimation hands to control).
    """
    graph = _graph_of(obj)
    latents = {n.name for n in graph.latents}
    explicit = action in latents
    est_factors = [f for f in graph.factors if action not in f.node_names()]
    ctl_factors = [f for f in graph.factors if action in f.node_names()]
    observed = {n.name for n in graph.inputs if n.kind == "observed"}
    if explicit:
        ctl_reads = ctl_factors
        rule = f"factors with the action latent '{action}'"
        law = None
    else:
        # the chain-rule action: dF/dy is nonzero only through the factors that touch y
        ctl_reads = [f for f in graph.factors if set(f.node_names()) & observed]
        rule = "the chain-rule law u' = -kappa_a sum_y dF/dy (no action latent in the graph)"
        law = "u' = -kappa_a sum_y dF/dy"

    def group(name):
        return SENSORS if (group_sensors and name in observed) else name

    d = nx.DiGraph(name=graph.name, explicit_action=explicit)
    est_latents = sorted(
        {n for f in est_factors for n in f.node_names() if n in latents and n != action},
        key=list(graph.nodes).index,
    )
    d.add_node(
        ESTIMATION,
        kind="block",
        factors=[f.name for f in est_factors],
        latents=est_latents,
        rule=f"factors without the action latent '{action}'",
    )
    d.add_node(
        CONTROL,
        kind="block",
        factors=[f.name for f in ctl_factors],
        latents=[action] if explicit else [],
        rule=rule,
        law=law,
        reads=[f.name for f in ctl_reads],
    )
    # inputs, in declaration order
    for node in graph.inputs:
        key = group(node.name)
        if key not in d:
            d.add_node(key, kind=node.kind, label=key, members=[])
        d.nodes[key]["members"].append(node.name)
    for block, factors in ((ESTIMATION, est_factors), (CONTROL, ctl_reads)):
        for f in factors:
            for name in f.node_names():
                if name in latents:
                    continue
                key = group(name)
                if d.has_edge(key, block):
                    if f.name not in d.edges[key, block]["via"]:
                        d.edges[key, block]["via"].append(f.name)
                else:
                    d.add_edge(key, block, via=[f.name], label=key)
    # beliefs handed from estimation to control: the estimation latents' entries read by control
    slots = sorted(
        {s for f in ctl_reads for s in f.residual.slots() if s[0] in est_latents},
        key=lambda s: (est_latents.index(s[0]), s[1]),
    )
    if slots:
        d.add_edge(
            ESTIMATION,
            CONTROL,
            via=[f.name for f in ctl_reads if set(f.node_names()) & set(est_latents)],
            label=", ".join(_slot_label(*s) for s in slots),
            beliefs=slots,
        )
    d.add_node(action, kind="action", label=action)
    d.add_edge(CONTROL, action, via=[f.name for f in ctl_factors] if explicit else [law], label=action)
    if explicit and getattr(obj, "couple_action_to_state", False):
        # UAIC(couple_action_to_state=True): the state descends the full dF/dmu_x, action terms included
        d.add_edge(
            CONTROL,
            ESTIMATION,
            via=[f.name for f in ctl_factors if set(f.node_names()) & set(est_latents)],
            label=action,
        )
    return d


def blocks_to_dot(diagram: nx.DiGraph) -> str:
    """DOT text of a block diagram (a graphviz digraph, left to right)."""

    def q(*lines):  # one quoted DOT string; several lines are joined with DOT's \n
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


def _render(diagram: nx.DiGraph, ax, title=None):
    from matplotlib.patches import FancyArrowPatch, FancyBboxPatch

    def inside_text(name):
        attrs = diagram.nodes[name]
        if attrs.get("law"):
            return r"$\dot u = -\kappa_a \sum_y \partial F / \partial y$", 1
        return "\n".join(attrs["factors"]), len(attrs["factors"])

    lines = max(inside_text(b)[1] for b in (ESTIMATION, CONTROL))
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
    ex, ey = boxes[ESTIMATION]
    cx, cy = boxes[CONTROL]

    def arrow(a, b):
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

    for name, (x, y) in boxes.items():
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
        text, n = inside_text(name)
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
    for n in left + top:
        members = diagram.nodes[n]["members"]
        ax.text(*pos[n], _tex(n), ha="center", va="center", fontsize=11, zorder=4)
        if members != [n]:
            ax.text(
                pos[n][0],
                pos[n][1] + 0.3,
                "(" + ", ".join(members) + ")",
                ha="center",
                va="center",
                fontsize=7,
                color="0.3",
                zorder=4,
            )
    route = -h / 2 - 0.6  # the height of arrows that pass below the estimation block
    for n in left:
        x, y = pos[n]
        target = max(min(y * 0.6, h / 2 - 0.2), -h / 2 + 0.2)
        arrow((x + 0.3, y), (ex - w / 2 - 0.08, target))
        if diagram.has_edge(n, CONTROL):  # down, along below the estimation block, up into control
            ax.plot([x, x, cx - 0.7], [y - 0.25, route, route], color="black", lw=1.2, zorder=2)
            arrow((cx - 0.7, route), (cx - 0.7, cy - h / 2 - 0.08))
    for n in top:
        x, y = pos[n]
        arrow((x, y - 0.22), (x, cy + h / 2 + 0.08))
    if diagram.has_edge(ESTIMATION, CONTROL):
        arrow((ex + w / 2 + 0.08, ey), (cx - w / 2 - 0.08, cy))
        ax.text(
            (ex + cx) / 2,
            ey + 0.15,
            _tex(diagram.edges[ESTIMATION, CONTROL]["label"]),
            ha="center",
            va="bottom",
            fontsize=10,
        )
    feedback = diagram.has_edge(CONTROL, ESTIMATION)
    if feedback:  # only when the state descends the action's terms too: back along below the blocks
        back = -h / 2 - 0.35
        ax.plot([cx, cx, ex], [cy - h / 2 - 0.08, back, back], color="black", lw=1.2, zorder=2)
        arrow((ex, back), (ex, ey - h / 2 - 0.08))
        ax.text(
            (ex + cx) / 2,
            back - 0.05,
            _tex(diagram.edges[CONTROL, ESTIMATION]["label"]),
            ha="center",
            va="top",
            fontsize=10,
        )
    arrow((cx + w / 2 + 0.08, cy), (pos[action][0] - 0.25, 0.0))
    ax.text(*pos[action], _tex(action), ha="center", va="center", fontsize=11)
    below = any(diagram.has_edge(n, CONTROL) for n in left)
    low = min(
        ([route - 0.3] if below else [])
        + ([-h / 2 - 0.8] if feedback else [])
        + [-h / 2 - 0.3]
        + [p[1] - 0.4 for p in pos.values()]
    )
    high = max([h / 2 + (1.5 if top else 0.3)] + [p[1] + 0.4 for p in pos.values()])
    ax.set_xlim(-0.8, pos[action][0] + 0.5)
    ax.set_ylim(low, high)
    ax.set_aspect("equal")
    ax.axis("off")
    ax.set_title(title if title is not None else diagram.graph.get("name", ""), fontsize=11)


def draw_blocks(obj, path=None, ax=None, title=None):
    """Draw the block diagram of a controller (or graph, or a diagram from ``block_diagram``)
    with matplotlib, left to right; save to ``path`` (.png or .svg). Returns the Figure."""
    from matplotlib.figure import Figure

    diagram = obj if isinstance(obj, nx.DiGraph) else block_diagram(obj)
    if ax is None:
        fig = Figure(figsize=(8.0, 3.2), dpi=120)
        ax = fig.add_subplot(1, 1, 1)
    else:
        fig = ax.figure
    _render(diagram, ax, title)
    if path is not None:
        fgai.save_drawing(fig, path)
    return fig
