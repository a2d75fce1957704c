"""The Panda part of ``fgai reproduce`` (sims/panda/reproduction.py), its claims (sims/panda/claims.py)
and its figures (sims/panda/figures.py)."""

import json
import re

import numpy as np
import pytest

from factorgraph_ai.sims.claims import FAILS, HOLDS, NOT_COMPARABLE, Claim
from factorgraph_ai.sims.panda.claims import CLAIM_RATIO, extension_claims, interaction_claim, tracking_claim
from factorgraph_ai.sims.panda.figures import interaction_windows
from factorgraph_ai.sims.panda.reproduction import panda_sections
from factorgraph_ai.sims.panda.studies import STUDIES
from factorgraph_ai.sims.report import Section, render

# one `fgai reproduce --quick` (tests/sims/conftest.py) for this module and test_reproduce.py: one
# xdist worker
pytestmark = pytest.mark.xdist_group("reproduce")

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def quick_report(quick_reproduction):
    """The Panda part of ``fgai reproduce --quick``'s report (tests/sims/conftest.py runs it once
    for this module and test_reproduce.py): the folder, the part's headings (level, title) and
    its markdown, from its level-2 heading to the next."""
    out, report = quick_reproduction
    start = report.index("\n## Panda (7-DOF) in MuJoCo\n") + 1
    end = report.find("\n## ", start)
    md = report[start : None if end < 0 else end + 1]
    headings = [(len(h), title) for h, title in re.findall(r"^(#+) (.+)$", md, re.M)]
    return out, headings, md


def _links(markdown: str) -> list[str]:
    """Targets of every markdown link and image, without external URLs and in-page anchors."""
    return [t for t in re.findall(r"\]\(([^)\s#]+)\)", markdown) if not re.match(r"[a-z]+://", t)]


def test_returns_sections_under_one_heading(quick_report):
    _, headings, md = quick_report
    assert headings[0] == (2, "Panda (7-DOF) in MuJoCo") and len(headings) > 5
    assert all(level > 2 for level, _ in headings[1:])
    assert "Quick mode" in md


def test_panda_sections_returns_sections(tmp_path, monkeypatch):
    """panda_sections' own return value (the report above renders it): Section objects, one at
    level 2 first, the rest below it; its experiments here replaced by a small fake run (the real ones are
    read above)."""
    import factorgraph_ai.sims.panda.reproduction as reproduction

    calls = []
    monkeypatch.setattr(reproduction, "_tracking_section", lambda r: calls.append(r) or Section("t", 3))
    monkeypatch.setattr(reproduction, "_interaction_section", lambda r: Section("i", 3))
    monkeypatch.setattr(reproduction, "_collision_section", lambda r: Section("c", 3))
    monkeypatch.setattr(reproduction, "_compare_section", lambda r: Section("m", 3))
    monkeypatch.setattr(reproduction, "_studies_sections", lambda r: [Section("s", 3), Section("x", 4)])
    sections = panda_sections(tmp_path, quick=True)
    assert all(isinstance(s, Section) for s in sections) and calls[0].quick is True
    assert sections[0].level == 2 and all(s.level > 2 for s in sections[1:])
    assert "Quick mode" in render("Panda", sections)


def test_every_linked_file_exists(quick_report):
    out, _, md = quick_report
    links = _links(md)
    expected = {
        "panda_tracking.png",
        "panda_interaction.png",
        "panda_collision.png",
        "panda_interaction_aic.gif",
        "panda_tracking.json",
        "panda_interaction.json",
        "panda_collision.json",
        "panda_compare.csv",
        "panda_compare.json",
    }
    expected |= {f"panda_{name}.{ext}" for name in STUDIES for ext in ("png", "json")}
    assert expected <= set(links)
    for link in links:
        path = out / link
        assert path.is_file() and path.stat().st_size > 0, f"the report links {link}, which was not written"


def test_figures_are_png_and_the_video_is_a_gif(quick_report):
    out, _, md = quick_report
    images = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)
    assert {
        "panda_tracking.png",
        "panda_interaction.png",
        "panda_collision.png",
        "panda_interaction_aic.gif",
    } <= set(images)
    for name in ("panda_tracking.png", "panda_interaction.png", "panda_collision.png"):
        assert (out / name).read_bytes()[:8] == PNG_MAGIC
    gif = (out / "panda_interaction_aic.gif").read_bytes()
    assert gif[:6] == b"GIF89a"
    from PIL import Image

    with Image.open(out / "panda_interaction_aic.gif") as im:
        assert im.size == (320, 240)
        assert im.n_frames == 30  # quick: 1 s at 30 fps


def test_json_files_are_strict_and_hold_the_claims(quick_report):
    out, _, _ = quick_report

    def strict(text):
        return json.loads(text, parse_constant=lambda c: pytest.fail(f"non-strict JSON constant {c}"))

    track = strict((out / "panda_tracking.json").read_text())
    inter = strict((out / "panda_interaction.json").read_text())
    coll = strict((out / "panda_collision.json").read_text())
    comp = strict((out / "panda_compare.json").read_text())
    assert set(track["metrics_per_joint"]) == {"AIC", "u-AIC"}
    assert len(track["metrics_per_joint"]["AIC"]["rmse_after_4s"]) == 7
    assert track["claim"]["ratio"] == pytest.approx(
        track["metrics_per_joint"]["AIC"]["rmse_after_4s"][0]
        / track["metrics_per_joint"]["u-AIC"]["rmse_after_4s"][0]
    )
    assert inter["claim"]["ratio"] == pytest.approx(
        inter["metrics_per_joint"]["AIC"]["overshoot_rad"][2]
        / inter["metrics_per_joint"]["u-AIC"]["overshoot_rad"][2]
    )
    assert [w[0] for w in inter["experiment"]["windows"]] == ["push", "pull", "hold"]
    assert set(coll["metrics"]) == {"AIC", "u-AIC"}
    assert comp["quick"] is True and comp["controllers"] == ["uaic", "uaic-smooth", "uaic-cc"]
    assert [c["verdict"] != NOT_COMPARABLE for c in comp["claims"]] == [False, True, True]
    for record in (track["claim"], inter["claim"], *comp["claims"]):
        assert record["verdict"] in (HOLDS, FAILS, NOT_COMPARABLE)
        assert record["holds"] == {HOLDS: True, FAILS: False, NOT_COMPARABLE: None}[record["verdict"]]


def test_csv_matches_the_json(quick_report):
    out, _, _ = quick_report
    rows = json.loads((out / "panda_compare.json").read_text())["rows"]
    lines = (out / "panda_compare.csv").read_text().strip().splitlines()
    header = lines[0].split(",")
    assert header[0] == "controller"
    assert len(lines) == 1 + len(rows)
    for line in lines[1:]:
        name, *values = line.split(",")
        assert [float(v) for v in values] == pytest.approx([rows[name][c] for c in header[1:]])


def test_every_claim_is_reported_with_a_verdict(quick_report):
    _, _, md = quick_report
    for text in (
        "AIC does not converge to the reference, u-AIC tracks it",
        "AIC overshoots much more than the u-AIC after the interaction",
        "at sigma_ol = sigma_u = 1 (the registry's uaic-ff), lowers the tracking RMSE",  # states its weight
        "smoothing lowers rms_jerk",
        "control cost lowers the effort",
    ):
        line = next((row for row in md.splitlines() if text in row), None)
        assert line is not None, f"no line for the claim {text!r}"
        assert re.search(r"\*\*(holds|FAILS|not comparable)\*\*", line), line
    assert re.search(
        r"\*\*not comparable\*\*: the inverse-dynamics feed-forward.*Cause: uaic-ff was not run", md
    )
    assert "not measured" not in md  # one vocabulary: holds / FAILS / not comparable


def test_the_paper_claims_hold_with_the_default_settings():
    """The experiments' defaults (not the quick script): AIC >= 5x the u-AIC on both claims."""
    from factorgraph_ai.models import AIC, UAIC
    from factorgraph_ai.sims.panda.experiments import interaction, tracking

    track, inter = {}, {}
    for name, cls in (("AIC", AIC), ("u-AIC", UAIC)):
        track[name] = tracking(cls(preset="paper-panda"))[1]
        inter[name] = interaction(cls(preset="paper-panda"))[1]
    t, i = tracking_claim(track), interaction_claim(inter)
    assert CLAIM_RATIO == 5.0
    assert t.values["ratio"] >= 5.0 and t.holds, t
    assert i.values["ratio"] >= 5.0 and i.holds, i


def test_extension_claims_read_the_rows():
    base = dict(tracking_rmse=1.0, rms_jerk=2.0, effort=4.0, overshoot_rad=0.1, peak_torque=10.0)
    rows = {"uaic": base, "uaic-ff": dict(base, tracking_rmse=2.0), "uaic-smooth": dict(base, rms_jerk=1.0)}
    ff, smooth, cc = extension_claims(rows)
    assert ff.values["ratio"] == 2.0 and ff.verdict == FAILS and "halves the tuned PID term" in ff.cause
    assert smooth.values["ratio"] == 0.5 and smooth.holds is True and smooth.cause == ""
    assert cc.verdict == NOT_COMPARABLE and cc.holds is None and "uaic-cc was not run" in cc.cause


def test_interaction_windows_from_a_trajectory():
    N, dt = 100, 0.01
    force = np.zeros((N, 6))
    body = np.full(N, -1)
    force[10:20, 1], body[10:20] = 5.0, 4
    force[30:40, 1], body[30:40] = -5.0, 4
    hold = np.zeros((N, 7), bool)
    hold[50:80] = True
    traj = dict(t=np.arange(N) * dt, dt=dt, force=force, force_body=body, hold_active=hold)
    labels = [(name, round(a, 6), round(b, 6)) for name, a, b in interaction_windows(traj)]
    assert labels == [("push", 0.1, 0.2), ("pull", 0.3, 0.4), ("hold", 0.5, 0.8)]


def test_every_study_has_its_claim_and_a_verdict(quick_report):
    _, _, md = quick_report
    for name, study in STUDIES.items():
        assert f"#### {name}" in md and study.words in md
        part = md.split(f"#### {name}\n", 1)[1].split("\n#", 1)[0]
        assert f"panda_{name}.json" in part and f"![{name}](panda_{name}.png)" in part
        verdicts = re.findall(r"^- \*\*(holds|FAILS|not comparable)\*\*: ", part, re.M)
        assert verdicts, f"study {name} reports no verdict"
        assert "Cause: " in part or set(verdicts) == {"holds"}, f"study {name}: a FAILS without its cause"


def test_a_claim_always_says_its_verdict_and_the_cause_of_a_fail():
    with pytest.raises(ValueError, match="verdict 'maybe'"):
        Claim("x", "1", "> 0", "maybe")
    with pytest.raises(ValueError, match="needs its cause"):
        Claim("x", "1", "> 2", FAILS)
    assert Claim("x", "3", "> 2", HOLDS).as_dict()["holds"] is True
