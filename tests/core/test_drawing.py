"""Drawing returns data before pixels: a pinned DOT text, a bipartite networkx graph."""

import factorgraph_ai as fgai
from factorgraph_ai.models.cli import scalar_uaic_graph

PINNED_DOT = """graph "scalar u-AIC" {
  rankdir=LR;
  node [fontname="Helvetica"];
  "x" [shape=circle, style=solid, label="x"];
  "u" [shape=circle, style=solid, label="u"];
  "y" [shape=circle, style=filled, fillcolor="gray75", label="y"];
  "x_hat" [shape=diamond, style=solid, label="x_hat"];
  "goal" [shape=diamond, style=solid, label="goal"];
  "factor:p(y|x)" [shape=square, style=filled, fillcolor=black, width=0.15, label="", xlabel="p(y|x)", tooltip="variance=1"];
  "factor:p(x)" [shape=square, style=filled, fillcolor=black, width=0.15, label="", xlabel="p(x)", tooltip="variance=0.5"];
  "factor:p(u|x)" [shape=square, style=filled, fillcolor=black, width=0.15, label="", xlabel="p(u|x)", tooltip="variance=0.1"];
  "factor:p(y|x)" -- "x";
  "factor:p(y|x)" -- "y";
  "factor:p(x)" -- "x";
  "factor:p(x)" -- "x_hat";
  "factor:p(u|x)" -- "goal";
  "factor:p(u|x)" -- "u";
  "factor:p(u|x)" -- "x";
}
"""


def test_dot_text_is_pinned():
    assert scalar_uaic_graph().to_dot() == PINNED_DOT


def test_networkx_is_bipartite_with_attributes():
    import networkx as nx

    g = scalar_uaic_graph().to_networkx()
    assert nx.is_bipartite(g)
    assert g.nodes["y"]["kind"] == "observed" and g.nodes["x_hat"]["kind"] == "given"
    assert g.nodes["x"] == {"bipartite": 0, "kind": "latent", "dim": 1, "orders": 1, "label": "x"}
    assert g.nodes["factor:p(u|x)"]["noise"] == "variance=0.1"
    assert set(g["factor:p(u|x)"]) == {"goal", "u", "x"}


def test_draw_png_svg_and_side_by_side(tmp_path):
    g = scalar_uaic_graph()
    g.draw(tmp_path / "g.png")
    g.draw(tmp_path / "g.svg")
    assert (tmp_path / "g.svg").read_text().lstrip().startswith("<?xml")
    fgai.draw_side_by_side([g, g], tmp_path / "two.png", titles=["left", "right"])
    assert (tmp_path / "two.png").stat().st_size > (tmp_path / "g.png").stat().st_size
