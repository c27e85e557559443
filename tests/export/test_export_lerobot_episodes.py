"""A LeRobot v3.0 dataset of several episodes (one data and one video file each) written and re-validated."""

from __future__ import annotations

import numpy as np
import pytest

from reisom_core.errors import InputError
from reisom_core.export import LeRobotEpisode, load_lerobot_dataset, write_lerobot_dataset


def _episode(T: int, task: str, seed: int, size=(32, 48)) -> LeRobotEpisode:
    rng = np.random.default_rng(seed)
    state = rng.normal(size=(T, 4)).astype(np.float32)
    frames = rng.integers(0, 255, size=(T, *size, 3), dtype=np.uint8)
    return LeRobotEpisode(state=state, action=np.roll(state, -1, 0), state_names=list("abcd"),
                          action_names=list("abcd"), frames=frames, fps=30, task=task, robot_type="human")


def test_three_episodes_two_tasks(tmp_path):
    eps = [_episode(5, "pour", 0), _episode(7, "lift", 1), _episode(4, "pour", 2)]
    root = write_lerobot_dataset(tmp_path / "ds", iter(eps))
    ds = load_lerobot_dataset(root)
    assert ds.info["total_episodes"] == 3 and ds.num_frames == 16 and ds.tasks == ["pour", "lift"]
    assert ds.episodes["length"] == [5, 7, 4] and ds.episodes["dataset_from_index"] == [0, 5, 12]
    assert ds.episodes["data/file_index"] == [0, 1, 2]
    assert np.array_equal(ds.data["episode_index"].ravel(), np.repeat([0, 1, 2], [5, 7, 4]))
    assert np.array_equal(ds.data["task_index"].ravel(), np.repeat([0, 1, 0], [5, 7, 4]))
    assert np.array_equal(ds.data["index"].ravel(), np.arange(16))
    np.testing.assert_allclose(ds.data["observation.state"][5:12], eps[1].state, rtol=0, atol=0)
    assert ds.video_frames["observation.images.camera"] == 16
    # dataset stats cover every frame; image stats combined from the episodes' agree with pooled pixels
    all_state = np.concatenate([e.state for e in eps])
    np.testing.assert_allclose(ds.stats["observation.state"]["mean"], all_state.mean(0), atol=1e-6)
    pixels = np.concatenate([e.frames for e in eps]).reshape(-1, 3) / 255.0
    img = ds.stats["observation.images.camera"]
    assert img["count"] == [16]
    np.testing.assert_allclose(np.ravel(img["mean"]), pixels.mean(0), atol=1e-6)
    np.testing.assert_allclose(np.ravel(img["std"]), pixels.std(0), atol=1e-6)
    np.testing.assert_allclose(np.ravel(img["min"]), pixels.min(0), atol=1e-9)


def test_episodes_with_another_schema_are_refused_and_nothing_is_left(tmp_path):
    with pytest.raises(InputError, match="episode 1 does not match episode 0"):
        write_lerobot_dataset(tmp_path / "ds", [_episode(5, "pour", 0), _episode(5, "pour", 1, size=(16, 16))])
    assert not any(tmp_path.iterdir())
    with pytest.raises(InputError, match="at least one episode"):
        write_lerobot_dataset(tmp_path / "ds", [])
    assert not any(tmp_path.iterdir())
