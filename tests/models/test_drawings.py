"""The models' drawings: pinned DOT text of both graphs, the block diagrams' arrows, and
the ``fgai draw`` command."""

import networkx as nx
import numpy as np
import pytest

from factorgraph_ai.cli import main
from factorgraph_ai.models import AIC, UAIC, aic_graph, block_diagram, blocks_to_dot, draw_blocks, uaic_graph

AIC_DOT = """graph "AIC" {
  rankdir=LR;
  node [fontname="Helvetica"];
  "mu" [shape=circle, style=solid, label="mu (3 orders)"];
  "y_q" [shape=circle, style=filled, fillcolor="gray75", label="y_q"];
  "y_dq" [shape=circle, style=filled, fillcolor="gray75", label="y_dq"];
  "mu_g" [shape=diamond, style=solid, label="mu_g"];
  "factor:p(y_q|mu)" [shape=square, style=filled, fillcolor=black, width=0.15, label="", xlabel="p(y_q|mu)", tooltip="variance=1"];
  "factor:p(y_dq|mu')" [shape=square, style=filled, fillcolor=black, width=0.15, label="", xlabel="p(y_dq|mu')", tooltip="variance=1"];
  "factor:p(mu'|mu)" [shape=square, style=filled, fillcolor=black, width=0.15, label="", xlabel="p(mu'|mu)", tooltip="variance=1"];
  "factor:p(mu''|mu')" [shape=square, style=filled, fillcolor=black, width=0.15, label="", xlabel="p(mu''|mu')", tooltip="variance=1"];
  "factor:p(y_q|mu)" -- "mu";
  "factor:p(y_q|mu)" -- "y_q";
  "factor:p(y_dq|mu')" -- "mu";
  "factor:p(y_dq|mu')" -- "y_dq";
  "factor:p(mu'|mu)" -- "mu";
  "factor:p(mu'|mu)" -- "mu_g";
  "factor:p(mu''|mu')" -- "mu";
}
"""

UAIC_DOT = """graph "u-AIC" {
  rankdir=LR;
  node [fontname="Helvetica"];
  "x" [shape=circle, style=solid, label="x"];
  "u" [shape=circle, style=solid, label="u"];
  "y_q" [shape=circle, style=filled, fillcolor="gray75", label="y_q"];
  "y_dq" [shape=circle, style=filled, fillcolor="gray75", label="y_dq"];
  "x_hat" [shape=diamond, style=solid, label="x_hat"];
  "mu_g" [shape=diamond, style=solid, label="mu_g"];
  "mu_g_dot" [shape=diamond, style=solid, label="mu_g_dot"];
  "I" [shape=diamond, style=solid, label="I"];
  "factor:p(y_q|x)" [shape=square, style=filled, fillcolor=black, width=0.15, label="", xlabel="p(y_q|x)", tooltip="variance=1"];
  "factor:p(y_dq|x)" [shape=square, style=filled, fillcolor=black, width=0.15, label="", xlabel="p(y_dq|x)", tooltip="variance=1"];
  "factor:p(x)" [shape=square, style=filled, fillcolor=black, width=0.15, label="", xlabel="p(x)", tooltip="variance=diag(1, 1)"];
  "factor:p(u|x)" [shape=square, style=filled, fillcolor=black, width=0.15, label="", xlabel="p(u|x)", tooltip="variance=1"];
  "factor:p(y_q|x)" -- "x";
  "factor:p(y_q|x)" -- "y_q";
  "factor:p(y_dq|x)" -- "x";
  "factor:p(y_dq|x)" -- "y_dq";
  "factor:p(x)" -- "x";
  "factor:p(x)" -- "x_hat";
  "factor:p(u|x)" -- "I";
  "factor:p(u|x)" -- "mu_g";
  "factor:p(u|x)" -- "mu_g_dot";
  "factor:p(u|x)" -- "u";
  "factor:p(u|x)" -- "x";
}
"""


def test_dot_text_of_the_two_models_is_pinned():
    assert aic_graph(1).to_dot() == AIC_DOT
    assert uaic_graph(1).to_dot() == UAIC_DOT
    # the controllers' own graphs (per-joint variances as 1-entry arrays) print the same
    assert AIC(1).graph.to_dot() == AIC_DOT
    assert UAIC(1).graph.to_dot() == UAIC_DOT


def test_extension_priors_appear_as_their_own_factors():
    g = uaic_graph(1, feedforward=(lambda *a: None, 2.0), control_cost=3.0, smoothing=0.5)
    dot = g.to_dot()
    for line in (
        '"u_ol" [shape=diamond',
        '"u_p" [shape=diamond',
        '"factor:p(u)" -- "u_ol";',
        '"factor:p_cc(u)" -- "u";',
        '"factor:p(u|u_p)" -- "u_p";',
        'xlabel="p(u)", tooltip="variance=2"',
    ):
        assert line in dot
    nxg = g.to_networkx()
    assert sorted(nxg.neighbors("factor:p(u)")) == ["u", "u_ol"]
    assert sorted(nxg.neighbors("factor:p_cc(u)")) == ["u"]


def edges(d):
    return set(d.edges())


def test_aic_block_diagram_goal_feeds_estimation_and_y_feeds_both():
    d = block_diagram(AIC(1))
    assert edges(d) == {
        ("y", "estimation"),
        ("mu_g", "estimation"),
        ("y", "control"),
        ("estimation", "control"),
        ("control", "u"),
    }
    assert d.nodes["estimation"]["factors"] == ["p(y_q|mu)", "p(y_dq|mu')", "p(mu'|mu)", "p(mu''|mu')"]
    assert d.nodes["control"]["factors"] == []  # the action is not in the graph: the chain-rule law
    assert "dF/dy" in d.nodes["control"]["law"]
    assert d.edges["estimation", "control"]["label"] == "mu, mu'"  # what dF/dy reads of the belief
    assert d.edges["y", "control"]["via"] == ["p(y_q|mu)", "p(y_dq|mu')"]
    assert d.edges["mu_g", "estimation"]["via"] == ["p(mu'|mu)"]
    assert d.nodes["y"]["members"] == ["y_q", "y_dq"]
    assert not d.graph["explicit_action"]


def test_uaic_block_diagram_goal_feeds_control_only():
    d = block_diagram(UAIC(1))
    assert edges(d) == {
        ("y", "estimation"),
        ("x_hat", "estimation"),
        ("estimation", "control"),
        ("mu_g", "control"),
        ("mu_g_dot", "control"),
        ("I", "control"),
        ("control", "u"),
    }
    assert not d.has_edge("mu_g", "estimation") and not d.has_edge("y", "control")
    assert d.nodes["estimation"]["factors"] == UAIC(1)._state_terms()
    assert d.nodes["control"]["factors"] == ["p(u|x)"]
    assert d.edges["estimation", "control"]["label"] == "x"
    assert nx.is_directed_acyclic_graph(d)  # estimation feeds control, not back


def test_block_diagram_variants():
    matlab = block_diagram(UAIC(preset="paper-2dof"))
    assert matlab.edges["estimation", "control"]["label"] == "mu, mu'"
    assert matlab.nodes["estimation"]["factors"] == ["p(y_q|x)", "p(y_dq|x)", "p(mu)", "p(mu')"]
    ext = block_diagram(uaic_graph(1, feedforward=(lambda *a: None, 1.0), control_cost=1.0, smoothing=1.0))
    assert {("u_ol", "control"), ("u_p", "control")} <= edges(ext)
    assert ext.nodes["control"]["factors"] == ["p(u|x)", "p(u)", "p_cc(u)", "p(u|u_p)"]
    coupled = block_diagram(UAIC(1, couple_action_to_state=True))  # the state descends the action terms too
    assert coupled.has_edge("control", "estimation") and not nx.is_directed_acyclic_graph(coupled)
    ungrouped = block_diagram(aic_graph(1), group_sensors=False)
    assert {("y_q", "estimation"), ("y_dq", "estimation"), ("y_q", "control"), ("y_dq", "control")} <= edges(
        ungrouped
    )
    assert block_diagram(aic_graph(2)).edges == block_diagram(aic_graph(1)).edges  # structure, not size


def test_blocks_dot_and_drawing(tmp_path):
    dot = blocks_to_dot(block_diagram(UAIC(1)))
    assert dot.startswith('digraph "u-AIC blocks" {')
    assert '"mu_g" -> "control"' in dot and '"estimation" -> "control" [tooltip="p(u|x)", label="x"];' in dot
    assert '"estimation" [shape=box, label="estimation\\np(y_q|x), p(y_dq|x), p(x)"];' in dot
    from matplotlib.figure import Figure

    fig = draw_blocks(AIC(1), tmp_path / "aic_blocks.png")
    assert isinstance(fig, Figure)
    assert (tmp_path / "aic_blocks.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_fgai_draw_writes_png_and_dot(tmp_path, capsys):
    assert main(["draw", "aic", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "aic.dot").read_text() == AIC_DOT
    assert (tmp_path / "aic.png").read_bytes()[:4] == b"\x89PNG"
    printed = capsys.readouterr().out.split()
    assert printed == [str(tmp_path / "aic.png"), str(tmp_path / "aic.dot")]

    assert (
        main(["draw", "uaic", "--feedforward", "--control-cost", "--smoothing", "--out", str(tmp_path)]) == 0
    )
    dot = (tmp_path / "uaic_feedforward_control_cost_smoothing.dot").read_text()
    assert '"factor:p(u)" -- "u_ol";' in dot and '"factor:p_cc(u)" -- "u";' in dot and '"u_p"' in dot

    assert main(["draw", "paper", "--out", str(tmp_path)]) == 0
    paper = (tmp_path / "paper.dot").read_text()
    assert paper == UAIC_DOT + "\n" + AIC_DOT  # u-AIC on the left, AIC on the right
    assert (tmp_path / "paper.png").stat().st_size > 10_000

    assert main(["draw", "paper", "--blocks", "--joints", "2", "--out", str(tmp_path)]) == 0
    blocks = (tmp_path / "paper_blocks.dot").read_text()
    assert (
        blocks.count("digraph") == 2
        and '"mu_g" -> "estimation"' in blocks
        and '"mu_g" -> "control"' in blocks
    )
    assert (tmp_path / "paper_blocks.png").exists()


def test_fgai_draw_refuses_action_priors_on_the_aic(tmp_path, capsys):
    assert main(["draw", "aic", "--smoothing", "--out", str(tmp_path)]) == 2
    assert "no action latent" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())
    assert main(["draw", "uaic", "--joints", "0", "--out", str(tmp_path)]) == 2


@pytest.mark.parametrize("joints", [1, 2])
def test_fgai_draw_joints(tmp_path, joints):
    assert main(["draw", "uaic", "--joints", str(joints), "--out", str(tmp_path)]) == 0
    dot = (tmp_path / "uaic.dot").read_text()
    assert f'tooltip="variance=diag({", ".join(["1"] * 2 * joints)})"' in dot
    assert np.all([(tmp_path / f).exists() for f in ("uaic.png", "uaic.dot")])
