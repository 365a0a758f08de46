"""Rendering: frames, a robot palette apart from the belief colours, animation export."""

from __future__ import annotations

import time

import numpy as np
import pytest
from matplotlib import colormaps
from matplotlib.colors import to_rgb

import baselines
import patrol_env
from patrol_env.render import (
    BELIEF_CMAP,
    ROBOT_COLOURS,
    UNDECIDED,
    Renderer,
    animation_writer,
    belief_scores,
    record_episode,
)


def test_robot_colours_are_apart_from_the_belief_colours():
    """Every robot colour is >= 0.3 (RGB distance) from every colour of the belief map and
    from the undecided grey, and the robot colours differ from each other."""
    ref = np.vstack([colormaps[BELIEF_CMAP](np.linspace(0, 1, 256))[:, :3], [UNDECIDED[:3]]])
    for c in ROBOT_COLOURS:
        assert np.linalg.norm(ref - np.array(to_rgb(c)), axis=1).min() >= 0.3, c
    assert len(set(ROBOT_COLOURS)) == len(ROBOT_COLOURS)


def test_belief_scores_by_hand():
    """Beliefs of 4 robots on 3 vertices: all 1 -> 1; two 1 and two -1 -> 0.5; three 0 ->
    undecided."""
    b = np.array([[1, 1, 0], [1, 1, 0], [1, -1, 0], [1, -1, -1]])
    score, unsure = belief_scores(b)
    np.testing.assert_allclose(score, [1.0, 0.5, 0.375])
    assert unsure.tolist() == [False, False, True]


def test_frame_with_ids_and_radio_range_fits_the_map():
    """A frame is an HxWx3 uint8 image as wide as asked, its height following the map's
    aspect (no wide empty margins); options draw without error."""
    env = patrol_env.make("office", n_robots=3, duration=50.0)
    patrol_env.rollout(env, baselines.make("CR"), seed=0)
    u = env.unwrapped
    img = Renderer(u.graph, u.config, (800, 600), vertex_ids=True, radio_range=True).draw(u.sim)
    assert img.dtype == np.uint8 and img.shape[1] == 800 and img.shape[2] == 3
    assert img.shape[0] <= 600
    assert (img < 250).any(axis=2).mean() > 0.05  # something is drawn


@pytest.mark.slow
def test_record_episode_writes_a_gif_of_the_same_episode(tmp_path):
    """A 5-frame GIF of a short episode; drawing does not change the summary."""
    from PIL import Image

    def episode():
        return patrol_env.make("office", n_robots=3, duration=60.0, noise=0.1)

    plain = patrol_env.rollout(episode(), baselines.make("CR"), seed=2)
    out = tmp_path / "a" / "ep.gif"
    t0 = time.perf_counter()
    drawn = record_episode(episode(), baselines.make("CR"), 2, out, frames=5, fps=5)
    elapsed = time.perf_counter() - t0
    assert drawn["animation"]["frames"] == 5
    # wall_time is the episode alone; drawing and writing the frames are render_time
    assert 0 < drawn["wall_time"] and 0 < drawn["render_time"]
    assert drawn["wall_time"] + drawn["render_time"] <= elapsed
    with Image.open(out) as im:
        assert im.n_frames == 5
    for k in ("avg_idleness", "f_score", "exchanges", "decisions", "time_avg_idleness"):
        assert drawn[k] == plain[k], k


def test_animation_file_names_are_checked(tmp_path):
    """Only .gif and .mp4; .mp4 names ffmpeg when it is missing; fps must be >= 1."""
    from matplotlib import animation

    with pytest.raises(ValueError, match=".gif or .mp4"):
        animation_writer(tmp_path / "x.avi", 10)
    with pytest.raises(ValueError, match="fps"):
        animation_writer(tmp_path / "x.gif", 0)
    if not animation.writers.is_available("ffmpeg"):
        with pytest.raises(ValueError, match="ffmpeg"):
            animation_writer(tmp_path / "x.mp4", 10)


def test_frame_title_names_the_run_and_the_legend_every_symbol():
    """The title carries algorithm, map, seed and fidelity; the legend names each mark drawn
    (the colour bar explains the belief colours)."""
    env = patrol_env.make("office", n_robots=3, fidelity="ros", duration=60.0)
    env.reset(seed=4)
    u = env.unwrapped
    r = Renderer(u.graph, u.config, algorithm="CR", seed=4, radio_range=True)
    r.draw(u.sim)
    title = r.fig._suptitle.get_text()
    assert title.splitlines()[0] == "CR, map office, seed 4, fidelity ros"
    assert "F-score" in title and "system error" in title and "full consensus not yet" in title
    labels = [t.get_text() for t in r.fig.legends[0].get_texts()]
    for word in (
        "undecided",
        "true anomaly",
        "idleness",
        "robot",
        "radio range",
        "patrol graph edge",
    ):
        assert any(word in lab for lab in labels), word
    plain = Renderer(u.graph, u.config)
    plain.draw(u.sim)
    assert plain.fig._suptitle.get_text().splitlines()[0] == "map office, fidelity ros"
