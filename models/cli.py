"""``fgai draw``: the models' factor graphs (PNG and DOT) and their block diagrams.

    fgai draw aic   [--blocks] [--joints N] [--out DIR]
    fgai draw uaic  [--feedforward] [--control-cost] [--smoothing] [--variant paper|matlab] [--blocks] ...
    fgai draw paper [--feedforward] [--control-cost] [--smoothing] [--blocks] ...

``paper`` is the paper's figure of the two generative models: the u-AIC on the left, the
AIC on the right, one joint by default; circles are random variables, black squares
distributions. ``--blocks`` writes the estimation / control block diagram instead.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

import factorgraph_ai as fgai
from factorgraph_ai import ModelError
from factorgraph_ai.files import write_text

from .aic import AIC
from .blocks import block_diagram, blocks_to_dot, draw_blocks
from .uaic import UAIC


def _no_feedforward(
    mu: np.ndarray, mu_p: np.ndarray, goal: np.ndarray, goal_velocity: np.ndarray | None
) -> np.ndarray:
    """A drawing shows structure, not numbers: any callable f_ol makes the graph carry the
    given input u_ol and the factor p(u), so the drawing uses zero torque."""
    return np.zeros_like(np.asarray(mu, dtype=float))


def _extensions(args: argparse.Namespace) -> dict:
    ext: dict[str, Any] = {}  # UAIC keyword -> value: (f_ol, precision) or a precision
    if args.feedforward:
        ext["feedforward"] = (_no_feedforward, 1.0)
    if args.control_cost:
        ext["control_cost"] = 1.0
    if args.smoothing:
        ext["smoothing"] = 1.0
    return ext


def _suffix(args: argparse.Namespace) -> str:
    return "".join(
        f"_{name}"
        for name, on in (
            ("feedforward", args.feedforward),
            ("control_cost", args.control_cost),
            ("smoothing", args.smoothing),
        )
        if on
    )


def _controllers(args: argparse.Namespace) -> dict[str, UAIC | AIC]:
    if args.joints < 1:
        raise ModelError(f"--joints must be at least 1, got {args.joints}")
    ext = _extensions(args)
    if args.model == "aic" and ext:
        raise ModelError(
            "the AIC has no action latent, so it takes no action priors "
            "(--feedforward, --control-cost, --smoothing); use them with 'uaic' or 'paper'"
        )
    if args.model == "aic" and args.variant != "paper":
        raise ModelError("--variant applies to the u-AIC only")
    made: dict[str, UAIC | AIC] = {}
    if args.model in ("uaic", "paper"):
        made["uaic"] = UAIC(args.joints, variant=args.variant, **ext)
    if args.model in ("aic", "paper"):
        made["aic"] = AIC(args.joints)
    return made


def draw_files(args: argparse.Namespace) -> list[Path]:
    """Write the requested drawing and its DOT text; return the paths written."""
    out = Path(args.out)
    ctrls = _controllers(args)
    titles = {"uaic": "u-AIC" if args.variant == "paper" else "u-AIC (MATLAB variant)", "aic": "AIC"}
    order = [k for k in ("uaic", "aic") if k in ctrls]  # the paper's figure: u-AIC left, AIC right
    stem = {"aic": "aic", "uaic": "uaic" + _suffix(args), "paper": "paper" + _suffix(args)}[args.model]
    if args.variant == "matlab":
        stem += "_matlab"
    written = []
    if args.blocks:
        diagrams = [block_diagram(ctrls[k]) for k in order]
        png = out / f"{stem}_blocks.png"
        if len(diagrams) == 1:
            draw_blocks(diagrams[0], png, title=titles[order[0]])
        else:
            from matplotlib.figure import Figure

            fig = Figure(figsize=(8.0 * len(diagrams), 3.4), dpi=120)
            for i, (k, d) in enumerate(zip(order, diagrams)):
                draw_blocks(d, ax=fig.add_subplot(1, len(diagrams), i + 1), title=titles[k])
            fgai.save_drawing(fig, png)
        written += [
            png,
            write_text(out / f"{stem}_blocks.dot", "\n".join(blocks_to_dot(d) for d in diagrams)),
        ]
    else:
        graphs = [ctrls[k].graph for k in order]
        png = out / f"{stem}.png"
        if len(graphs) == 1:
            graphs[0].draw(png, title=titles[order[0]])
        else:
            fgai.draw_side_by_side(graphs, png, titles=[titles[k] for k in order])
        written += [png, write_text(out / f"{stem}.dot", "\n".join(g.to_dot() for g in graphs))]
    return written


def _draw(args: argparse.Namespace) -> int:
    for path in draw_files(args):
        print(path)
    return 0


def scalar_uaic_graph() -> fgai.FactorGraph:
    """The scalar u-AIC of the README: p(y|x), p(x) and p(u|x)."""
    g = fgai.FactorGraph("scalar u-AIC")
    x = g.latent("x", 1)
    u = g.latent("u", 1)
    y = g.observed("y", 1)
    x_hat = g.given("x_hat", 1)
    goal = g.given("goal", 1)
    g.gaussian(y, mean=x, variance=1.0, name="p(y|x)")
    g.gaussian(x, mean=x_hat, variance=0.5, name="p(x)")
    g.gaussian(u, mean=2.0 * (goal - x), variance=0.1, name="p(u|x)")
    return g


def _demo(args: argparse.Namespace) -> int:
    g = scalar_uaic_graph()
    fe = g.compile()
    print(fe)
    data = {"y": [0.3], "x_hat": [0.1], "goal": [1.0]}
    print(f"\ndata: {data}")
    mode = fe.mode(data)
    print("mode:", {k: v.round(6).tolist() for k, v in mode.items()})
    b = fe.descend({"x": [0.0], "u": [0.0]}, data, rate=10.0, dt=1e-3, steps=5000)
    print("descend (rate 10, dt 1e-3, 5000 steps):", {k: v.round(6).tolist() for k, v in b.items()})
    print()
    print(fgai.gtsam_check(g, data))
    path = Path(args.out) / "scalar_uaic.png"
    g.draw(path)
    print(f"\ndrawing written to {path}")
    return 0


def register_cli(sub: argparse._SubParsersAction) -> None:
    """Add ``fgai demo`` and ``fgai draw`` to the ``fgai`` parser's subcommands."""
    p = sub.add_parser("demo", help="declare, compile, solve, cross-check and draw the scalar u-AIC")
    p.add_argument("--out", default="results", help="folder for the drawing (default: results/)")
    p.set_defaults(func=_demo)

    p = sub.add_parser(
        "draw", help="draw the AIC, the u-AIC or the paper's figure of both (factor graph or blocks)"
    )
    p.add_argument(
        "model",
        choices=["aic", "uaic", "paper"],
        help="aic, uaic, or paper (u-AIC on the left, AIC on the right)",
    )
    p.add_argument(
        "--feedforward",
        action="store_true",
        help="u-AIC: add the feed-forward prior p(u) = N(u_ol, sigma_ol)",
    )
    p.add_argument(
        "--control-cost", action="store_true", help="u-AIC: add the control cost p_cc(u) = N(0, sigma_cc)"
    )
    p.add_argument(
        "--smoothing", action="store_true", help="u-AIC: add the smoothing prior p(u|u_p) = N(u_p, sigma_p)"
    )
    p.add_argument(
        "--variant", choices=["paper", "matlab"], default="paper", help="u-AIC variant (default: paper)"
    )
    p.add_argument(
        "--blocks", action="store_true", help="write the estimation / control block diagram instead"
    )
    p.add_argument(
        "--joints", type=int, default=1, help="number of joints (default: 1, as in the paper's figure)"
    )
    p.add_argument("--out", default="results", help="folder for the PNG and DOT files (default: results/)")
    p.set_defaults(func=_draw)
