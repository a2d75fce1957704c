"""The one figure style (issue 24): the audit finds what a reviewer would reject, and every
figure the commands draw passes it (read back from matplotlib's own tick formatters)."""

import numpy as np
import pytest
from matplotlib.figure import Figure

from factorgraph_ai.models import make_controller
from factorgraph_ai.sims import figure_style as S
from factorgraph_ai.sims.panda import experiments as E
from factorgraph_ai.sims.panda import figures as PF


def test_the_audit_catches_a_log_axis_over_a_tiny_range_bars_without_units_and_empty_legends():
    fig = Figure()
    a, b = fig.subplots(1, 2)
    t = np.linspace(0, 1, 50)
    a.plot(t, 29.99 + 1e-4 * t, label="F")
    a.set_yscale("log")
    a.set_ylabel("free energy")
    a.plot([], [], " ", label="no mark")
    a.legend()
    b.bar([0, 1], [0.118, 0.085])
    b.set_ylabel("tracking_rmse")
    problems = " | ".join(S.audit(fig))
    assert "repeated y tick labels" in problems
    assert "'free energy' has no unit" in problems and "'tracking_rmse' has no unit" in problems
    assert "legend entry 'no mark'" in problems
    assert "no title" in problems


def test_the_styled_marks_pass_the_audit():
    @S.styled
    def draw():
        fig = Figure()
        a, b = fig.subplots(1, 2)
        t = np.linspace(0, 1, 50)
        S.free_energy(a, t, 29.99 + 1e-4 * t, "tab:purple")
        a.set_xlabel("time [s]")
        S.bars(b, ["AIC", "u-AIC"], [0.118, 0.085], "tracking RMSE [rad]", "RMSE")
        fig.suptitle("style")
        return fig, b

    fig, b = draw()
    assert S.audit(fig) == []
    assert b.get_ylim()[0] == 0.0 and b.get_yscale() == "linear"
    assert [t.get_text() for t in b.texts] == ["0.118", "0.085"]  # the values printed on the bars


def _captured(monkeypatch, module):
    figs = []
    monkeypatch.setattr(module, "save_figure", lambda fig, path, **kw: figs.append(fig) or path)
    return figs


@pytest.mark.parametrize(
    "experiment,draw,T",
    [
        (E.tracking, PF.draw_tracking_figure, 4.3),
        (E.interaction, PF.draw_interaction_figure, 1.0),
        (E.collision, PF.draw_collision_figure, 1.0),
    ],
)
def test_the_panda_figures_pass_the_audit(monkeypatch, tmp_path, experiment, draw, T):
    figs = _captured(monkeypatch, PF)
    runs = {name: experiment(make_controller(name, "panda"), T=T)[0] for name in ("aic", "uaic")}
    draw({"AIC": runs["aic"], "u-AIC": runs["uaic"]}, tmp_path / "f.png")
    assert S.audit(figs[0]) == []


def test_the_2dof_collision_figure_passes_the_audit(monkeypatch, tmp_path):
    from factorgraph_ai.sims.arm2dof import figure as AF

    figs = _captured(monkeypatch, AF)
    AF.draw_collision_figure(AF.run_figure_case(), tmp_path / "c.png")
    assert S.audit(figs[0]) == []


def _study_result(name):
    from factorgraph_ai.sims.panda.studies import STUDIES

    study = next(s for s in STUDIES if s.name == name)
    return study


def test_the_bar_studies_pass_the_audit_with_linear_axes_from_zero(monkeypatch, tmp_path):
    from factorgraph_ai.sims.panda.studies import figures as SF

    figs = _captured(monkeypatch, SF)
    rows = {
        "AIC, paper": {"tracking_rmse": 0.118, "overshoot_rad": 0.3},
        "u-AIC, paper": {"tracking_rmse": 0.085, "overshoot_rad": float("nan")},
    }
    SF.two_metric_bars({"rows": rows}, tmp_path / "b.png", "tracking_rmse", "overshoot_rad", "bars")
    fig = figs[0]
    assert S.audit(fig) == []
    for ax in fig.axes:
        assert ax.get_yscale() == "linear" and ax.get_ylim()[0] == 0.0
    assert [t.get_text() for t in fig.axes[1].texts] == ["0.3", "n/a"]


def test_the_integral_figure_annotates_runs_that_never_settled(monkeypatch, tmp_path):
    from factorgraph_ai.sims.panda.studies import integral

    figs = _captured(monkeypatch, integral)
    result = {
        "Ki": [0.01, 0.1, 1.0],
        "t_s": [2.0, 5.0, 5.0],
        "e_ss": [1e-3, 1e-4, 2e-2],
        "settled": [True, False, False],
    }
    integral.draw_integral(result, tmp_path / "i.png")
    left = figs[0].axes[0]
    assert S.audit(figs[0]) == []
    assert [t.get_text() for t in left.texts] == ["did not\nsettle"] * 2
    assert all(5.0 not in line.get_ydata() for line in left.get_lines())  # no placeholder curve
