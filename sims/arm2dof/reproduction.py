"""The 2-DOF arm's part of ``fgai reproduce``: each function runs one result (the collision
figure, Table I with its claims and both settling bands, the models' drawings, the GTSAM
cross-check on the closed loop), writes its files into the output folder and returns the
report's :class:`~factorgraph_ai.sims.report.Section` (rendered by
:mod:`factorgraph_ai.sims.reproduce`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

import factorgraph_ai as fgai
from factorgraph_ai.files import write_json
from factorgraph_ai.models import AIC, UAIC, aic_graph, draw_blocks, uaic_graph
from factorgraph_ai.provenance import stamp

from ..report import Figure, Notes, Section
from ..table import Column, Table
from .figure import COLLISION, GOAL, PAPER_BELIEF_AT_4S, belief_at, draw_collision_figure, run_figure_case
from .simulate import simulate
from .table1 import claims, format_table, gap_notes, run_table1, settling_bands, table1_table, write_csv

__all__ = ["collision_section", "table1_section", "drawings_section", "gtsam_section"]


def collision_section(out: Path) -> Section:
    """The paper's collision figure (AIC and u-AIC, 10 s at 1 kHz) and the AIC's biased belief."""
    runs = run_figure_case()
    draw_collision_figure(runs, out / "collision.png")
    b4 = belief_at(runs["AIC"], 4.0)
    return Section("The collision figure").add(
        Figure(
            "collision.png",
            "Joint 1 of the 2-DOF arm, blocked from t = 2 s to 5 s (orange). Look for the AIC's belief "
            "mu_1 settling between the blocked position and the goal (biased towards the goal) while the "
            "u-AIC's belief stays on the true position, and for the AIC's torque ramping while blocked.",
            alt="collision figure",
        ),
        f"AIC belief mu_1 at t = 4 s: **{b4:.4f} rad** (paper: {PAPER_BELIEF_AT_4S}); "
        f"u-AIC belief {belief_at(runs['u-AIC'], 4.0):.4f} rad against the true "
        f"q_1 = {runs['u-AIC'].q[4000, 0]:.4f} rad.",
    )


def _gap_table(table: dict) -> Notes:
    """Table I with a mark beside every difference over 10 % and its cause under the table."""
    notes = gap_notes(table)
    marks = {(row, m): f"[{k + 1}]" for k, (row, m, _, _) in enumerate(notes)}
    return Notes(
        table1_table(table, marks),
        [(marks[(row, m)], f"{row}, {m} ({diff:+.1f} %): {cause}.") for row, m, diff, cause in notes],
    )


def table1_section(out: Path, trials: int, progress: bool = True) -> Section:
    """Table I with its gaps explained and its claims; the table also goes to table1.json,
    table1.csv and the console; then t_s under both settling bands."""
    table = run_table1(trials, progress=progress)
    write_json(out / "table1.json", stamp(table, seed=0))
    write_csv(table, out / "table1.csv")
    print(format_table(table))
    section = Section(
        f"Table I ({table['trials']} trials per row, u-AIC variant {table['variant']}, "
        f"{table['seconds']:.1f} s)"
    )
    section.add(
        _gap_table(table),
        "Files: [table1.csv](table1.csv), [table1.json](table1.json).",
        "The paper's claims, measured:",
        claims(table),
    )
    bands, finding = settling_bands(table, run_table1(trials, settling_band="peak"))
    return section.add(
        "Settling time under both bands: 0.5 % of the step size (`step`, the reference settings) and 0.5 % "
        "of the peak error (`peak`, older MATLAB stepinfo); a trial that never settles counts as T - t_c "
        "(in the authors' script its NaN would make the mean NaN):",
        bands,
        finding,
    )


def _draw_graphs(out: Path) -> None:
    aic, uaic = aic_graph(1), uaic_graph(1, variant="paper", Kp=2.0, Kd=1.0, Ki=0.1)
    ext = uaic_graph(
        1,
        variant="paper",
        Kp=2.0,
        Kd=1.0,
        Ki=0.1,
        feedforward=(lambda *a: 0.0, 1.0),
        control_cost=1.0,
        smoothing=1.0,
        name="u-AIC with its three extension priors",
    )
    fgai.draw_side_by_side([uaic, aic], out / "factor_graphs_paper.png", titles=["u-AIC", "AIC"])
    ext.draw(out / "factor_graph_uaic_extensions.png")
    draw_blocks(AIC(1), out / "blocks_aic.png")
    draw_blocks(UAIC(1), out / "blocks_uaic.png")


def drawings_section(out: Path) -> Section:
    """The paper's factor-graph figure, the u-AIC's extension priors and both block diagrams."""
    _draw_graphs(out)
    return Section("The models as factor graphs").add(
        Figure(
            "factor_graphs_paper.png",
            "The paper's factor-graph figure, one joint: u-AIC (left) and AIC (right). Look for the u-AIC's "
            "action u as a latent node with its own factor p(u|x) (the control law on the belief), where the "
            "AIC's graph has no action node (its action descends dF/dy outside the graph).",
        ),
        Figure(
            "factor_graph_uaic_extensions.png",
            "The u-AIC with the feed-forward, control-cost and smoothing priors: each extension is one more "
            "factor on the action node.",
        ),
        Figure(
            "blocks_aic.png",
            "Control diagram of the AIC, derived from its graph: the action integrates -kappa_a dF/dy.",
        ),
        Figure(
            "blocks_uaic.png",
            "Control diagram of the u-AIC, derived from its graph: estimation feeds control through p(u|x).",
        ),
    )


def _gtsam_checks(ticks: tuple[int, ...] = (500, 2500, 4000)) -> list[tuple[str, int, float, float]]:
    """gtsam_check on each model's graph at a few ticks of the figure's closed-loop run."""
    found = []
    for name, ctrl in (
        ("AIC", AIC(preset="paper-2dof")),
        ("u-AIC (MATLAB variant)", UAIC(preset="paper-2dof")),
        (
            "u-AIC (paper, three extension priors)",
            UAIC(
                2,
                Kp=250.0,
                Kd=100.0,
                Ki=0.05,
                feedforward=(lambda *a: np.zeros(2), 10.0),
                control_cost=100.0,
                smoothing=10.0,
            ),
        ),
    ):

        def grab(
            i: int, t: float, q: np.ndarray, dq: np.ndarray, u: np.ndarray, controller: Any, name: str = name
        ) -> None:
            if i in ticks:
                check = fgai.gtsam_check(controller.graph, controller.tick_data())
                found.append((name, i, check.max_mode_difference, check.max_covariance_difference))

        simulate(
            ctrl, goal=GOAL, T=max(ticks) * 1e-3 + 0.002, collision=COLLISION, record=False, callback=grab
        )
    return found


def gtsam_section(out: Path) -> Section:
    """The GTSAM cross-check as a table; the numbers also go to gtsam_check.json."""
    rows = [dict(model=m, tick=i, mode=dm, covariance=dc) for m, i, dm, dc in _gtsam_checks()]
    write_json(out / "gtsam_check.json", stamp({"checks": rows}, seed=0))
    table = Table(
        [
            Column("model"),
            Column("tick"),
            Column("mode", "max abs mode difference", format=lambda v: f"{v:.2e}"),
            Column("covariance", "max abs covariance difference", format=lambda v: f"{v:.2e}"),
        ],
        rows,
    )
    return Section("GTSAM cross-check").add(
        "Each model's graph, with the inputs of a tick of the collision run, "
        "solved by GTSAM beside our exact mode:",
        table,
    )
