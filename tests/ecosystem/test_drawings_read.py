"""Drawings that read at 7 joints: the paper's notation, legible sizes, a key, and graphviz."""

import os
import stat

import pytest

import factorgraph_ai as fgai
from factorgraph_ai.models import AIC, UAIC


@pytest.mark.parametrize(
    ("name", "tex"),
    [
        ("mu", r"$\mu$"),
        ("mu_g_dot", r"$\dot{\mu}_{g}$"),
        ("x_hat", r"$\hat{x}$"),
        ("y_dq", "$y_{dq}$"),
        ("p(mu'|mu)", r"$p(\mu'\,|\,\mu)$"),
    ],
)
def test_names_are_written_in_the_papers_notation(name, tex):
    assert fgai.math_label(name) == tex


def _texts(fig):
    ax = fig.axes[0]
    return ax, [t for t in ax.texts] + [t for t in ax.get_legend().get_texts()]


def test_a_seven_joint_drawing_keeps_every_label_legible_and_has_a_key():
    for controller in (UAIC(7), AIC(7)):
        ax, texts = _texts(controller.graph.draw())
        assert min(t.get_fontsize() for t in texts) >= 7
        assert [t.get_text() for t in ax.get_legend().get_texts()] == [
            "latent (belief)",
            "observed (sensors)",
            "given input",
            "factor",
        ]
        assert any(r"\mu" in t.get_text() for t in texts)


def test_graphviz_engine_renders_the_dot_text(tmp_path, monkeypatch):
    fake = tmp_path / "bin" / "dot"  # stands in for graphviz: echoes a PNG header, records its input
    fake.parent.mkdir()
    fake.write_text(f"#!/bin/sh\ncat > {tmp_path / 'seen.dot'}\nprintf '\\211PNG\\r\\n\\032\\n'\n")
    fake.chmod(fake.stat().st_mode | stat.S_IEXEC)
    monkeypatch.setenv("PATH", f"{fake.parent}{os.pathsep}{os.environ['PATH']}")
    graph = UAIC(1).graph
    out = graph.draw(tmp_path / "g.png", engine="graphviz")
    assert out.read_bytes().startswith(b"\x89PNG")
    assert (tmp_path / "seen.dot").read_text() == graph.to_dot()


def test_graphviz_missing_or_an_unknown_engine_is_one_clear_error(tmp_path, monkeypatch):
    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(fgai.ModelError, match="needs graphviz's 'dot' program"):
        UAIC(1).graph.draw(tmp_path / "g.png", engine="graphviz")
    with pytest.raises(fgai.ModelError, match="unknown drawing engine 'tikz'"):
        UAIC(1).graph.draw(engine="tikz")
