"""GIF and MP4 timing: frames at the stated fps, the clip as long as frames / fps (issue 24)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

from factorgraph_ai.sims.panda.video import gif_frame_durations


def _frames(n: int) -> list[np.ndarray]:
    rng = np.random.default_rng(0)
    return [rng.integers(0, 255, (24, 32, 3), dtype=np.uint8) for _ in range(n)]


def _gif_durations(path) -> list[int]:
    out = []
    with Image.open(path) as im:
        for i in range(im.n_frames):
            im.seek(i)
            out.append(im.info["duration"])
    return out


@given(n=st.integers(1, 400), fps=st.sampled_from([10, 12, 15, 24, 25, 30, 50, 60]))
@settings(max_examples=60, deadline=None)
def test_the_cumulative_delays_stay_within_one_centisecond_of_due(n, fps):
    d = np.array(gif_frame_durations(n, fps))
    assert len(d) == n and np.all(d % 10 == 0) and np.all(d >= 10)
    due = np.arange(1, n + 1) * 1000.0 / fps
    assert np.max(np.abs(np.cumsum(d) - due)) <= 5.0 + 1e-9


def test_a_three_second_gif_at_30_fps_plays_three_seconds(tmp_path):
    from factorgraph_ai.sims.panda import video

    path = video._write(_frames(90), tmp_path / "clip.gif", 30)
    durations = _gif_durations(path)
    assert len(durations) == 90
    assert sum(durations) == 3000  # was 90 x 30 ms = 2.7 s


def test_an_mp4_has_the_stated_frame_rate(tmp_path):
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")
    from factorgraph_ai.sims.panda import video

    path = video._write(_frames(45), tmp_path / "clip.mp4", 30)
    frames, seconds = imageio_ffmpeg.count_frames_and_secs(str(path))
    assert frames == 45
    assert seconds == pytest.approx(1.5, abs=1 / 30)


def test_a_bad_fps_is_named():
    with pytest.raises(ValueError, match="fps must be a positive"):
        gif_frame_durations(3, 0)
