import numpy as np
import pytest
import torch

from copycat_lite.analysis.action_change import action_change_fractions, action_change_table, repeat_baseline
from copycat_lite.data import (
    DemonstrationFileError,
    DemonstrationWriter,
    HistoryBatches,
    load_demonstrations,
    save_demonstrations,
)
from copycat_lite.data.collect import collect_demonstrations
from copycat_lite.worlds import CopycatDrivingEnv, ToyExpert


@pytest.fixture(scope="module")
def demos():
    return collect_demonstrations(CopycatDrivingEnv, ToyExpert, n_episodes=3, seed=0, state_keys=("speed",),
                                  meta={"world": "toy"}, progress=False)


def test_collected_fields(demos):
    assert demos.frames.dtype == np.uint8 and demos.frames.shape[1:] == (32, 32, 3)
    assert demos.num_episodes == 3
    starts = np.flatnonzero(demos.episode_starts)
    assert np.all(demos.prev_actions[starts] == 0)
    inside = np.setdiff1d(np.arange(1, len(demos)), starts)
    assert np.array_equal(demos.prev_actions[inside], demos.actions[inside - 1])
    assert demos.state["speed"][starts].max() == 0.0  # every episode starts at rest


def test_history_indices_repeat_the_first_frame(demos):
    idx = demos.history_indices(3)
    first = np.flatnonzero(demos.episode_starts)[1]
    assert list(idx[first]) == [first] * 3
    assert list(idx[first + 1]) == [first + 1, first, first]
    assert list(idx[first + 5]) == [first + 5, first + 4, first + 3]


def test_roundtrip(tmp_path, demos):
    path = save_demonstrations(demos, tmp_path / "d.npz")
    loaded = load_demonstrations(path, expect={"world": "toy"})
    assert np.array_equal(loaded.frames, demos.frames) and np.array_equal(loaded.actions, demos.actions)
    assert np.array_equal(loaded.state["speed"], demos.state["speed"])
    assert not list(tmp_path.glob("*.partial"))


def test_mismatched_file_is_refused(tmp_path, demos):
    path = save_demonstrations(demos, tmp_path / "d.npz")
    with pytest.raises(DemonstrationFileError, match="world='toy'.*'Hopper' was asked"):
        load_demonstrations(path, expect={"world": "Hopper"})


def test_truncated_file_is_refused_and_kept(tmp_path, demos):
    path = save_demonstrations(demos, tmp_path / "d.npz")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(DemonstrationFileError, match="corrupt or truncated.*Delete"):
        load_demonstrations(path)
    assert path.exists()  # nothing is deleted behind the user's back


def test_inconsistent_arrays_are_refused(tmp_path, demos):
    broken = demos.subset(slice(0, len(demos)))
    broken.prev_actions = broken.prev_actions.copy()
    broken.prev_actions[5] += 0.3
    with pytest.raises(DemonstrationFileError, match="previous row"):
        broken.validate()
    with pytest.raises(DemonstrationFileError, match="frames must be"):
        type(demos)(frames=demos.frames.astype(np.float32), actions=demos.actions, prev_actions=demos.prev_actions,
                    episode_starts=demos.episode_starts, timesteps=demos.timesteps, episode_index=demos.episode_index)


def test_batches_shapes_and_split(demos):
    train, val = demos.split_episodes(1)
    assert train.num_episodes == 2 and val.num_episodes == 1 and len(train) + len(val) == len(demos)
    batches = HistoryBatches(train, history_frames=3)
    batch = batches.sample(8, torch.Generator().manual_seed(0))
    assert batch.history.shape == (8, 3, 3, 32, 32)
    assert 0.0 <= batch.history.min() and batch.history.max() <= 1.0
    rows = batch.rows
    expected = torch.from_numpy(train.frames[rows.numpy()]).permute(0, 3, 1, 2).float() / 255
    assert torch.equal(batch.history[:, 0], expected)


def test_split_by_transitions_cuts_an_episode_into_a_validation_episode_of_its_own(demos):
    train, val = demos.split_transitions(0.25)
    assert len(train) + len(val) == len(demos) and len(val) == round(0.25 * len(demos))
    cut = len(train)
    assert demos.timesteps[cut] > 0  # the cut falls inside an episode here
    assert val.timesteps[0] == 0 and val.episode_starts[0] and np.all(val.prev_actions[0] == 0)
    assert np.array_equal(val.frames, demos.frames[cut:]) and np.array_equal(val.actions, demos.actions[cut:])
    # no validation history reaches back across the cut
    assert val.history_indices(3).min() >= 0
    assert np.all(val.history_indices(3)[0] == 0)
    with pytest.raises(ValueError, match="between 0 and 1"):
        demos.split_transitions(1.0)


# -- the memory-mapped folder form and the Table 1 bins ----------------------------------------


def test_folder_form_roundtrips_toy_demos_memory_mapped(tmp_path, demos):
    path = save_demonstrations(demos, tmp_path / "toy.demos")
    loaded = load_demonstrations(path, expect={"world": "toy"})
    assert isinstance(loaded.frames, np.memmap) and np.array_equal(loaded.frames, demos.frames)
    assert np.array_equal(loaded.prev_actions, demos.prev_actions) and loaded.num_episodes == demos.num_episodes
    assert not list(tmp_path.glob("*.partial"))


def test_writer_refuses_to_publish_an_unfinished_set(tmp_path):
    writer = DemonstrationWriter(tmp_path / "w.demos", 3, (4, 4, 3), 2)
    writer.append(np.zeros((4, 4, 3), np.uint8), np.zeros(2), 0, 0)
    with pytest.raises(ValueError, match="only 1 of 3 rows"):
        writer.finish()
    assert not (tmp_path / "w.demos").exists()
    for t in (1, 2):
        writer.append(np.zeros((4, 4, 3), np.uint8), np.full(2, t), t, 0)
    with pytest.raises(IndexError, match="full"):
        writer.append(np.zeros((4, 4, 3), np.uint8), np.zeros(2), 3, 0)
    loaded = load_demonstrations(writer.finish())
    assert loaded.prev_actions.tolist() == [[0, 0], [0, 0], [1, 1]]
    with pytest.raises(ValueError, match="must end in"):
        DemonstrationWriter(tmp_path / "w.npz", 3, (4, 4, 3), 2)


def test_action_change_fractions_use_the_papers_bins(demos):
    d = demos.subset(slice(0, 5))
    d.actions = np.array([[0.0], [0.01], [0.1], [0.3], [1.0]], np.float32)  # squared steps: 1e-4, 8.1e-3, 0.04, 0.49
    d.prev_actions = np.array([[0.0], [0.0], [0.01], [0.1], [0.3]], np.float32)
    d.episode_starts = np.array([True, False, False, False, False])
    assert action_change_fractions(d) == {"[0, 1e-3)": 0.25, "[1e-3, 1e-2)": 0.25, "[1e-2, 1e-1)": 0.25, ">= 1e-1": 0.25}


def test_the_repeat_baseline_compares_copying_a_t_minus_1_with_the_mean_action(demos):
    d = demos.subset(slice(0, 5))
    d.actions = np.array([[9.0], [1.0], [2.0], [3.0], [4.0]], np.float32)
    d.prev_actions = np.array([[0.0], [0.0], [1.0], [2.0], [3.0]], np.float32)
    d.episode_starts = np.array([True, False, False, False, False])  # the first row (and its 9) is left out
    baseline = repeat_baseline(d)
    assert baseline["repeat_mse"] == pytest.approx(1.0)  # every step inside is off by one
    assert baseline["mean_mse"] == pytest.approx(1.25)  # the variance of 1, 2, 3, 4
    assert baseline["ratio"] == pytest.approx(0.8)
    d.episode_starts = np.array([True, False, True, True, True])
    with pytest.raises(ValueError, match="at least two steps"):
        repeat_baseline(d)
    table = action_change_table({"task": action_change_fractions(demos), "other": action_change_fractions(demos)})
    assert table.splitlines()[0].split()[-1] == "1e-1" and len(table.splitlines()) == 3


def test_a_second_writer_of_the_same_folder_is_refused_while_the_first_lives(tmp_path):
    import subprocess
    import sys

    from copycat_lite.data import DemonstrationWriter
    from copycat_lite.locks import hold

    path = tmp_path / "set.demos"
    lock = tmp_path / "set.demos.lock"
    writer_process = subprocess.Popen(  # a live writer holds the folder's lock
        [sys.executable, "-c", "import sys, time; from copycat_lite.locks import hold; lock = hold(sys.argv[1]); "
         "print('held', flush=True); time.sleep(60)", str(lock)], stdout=subprocess.PIPE, text=True)
    try:
        assert writer_process.stdout.readline() == "held\n"
        with pytest.raises(DemonstrationFileError, match=f"process {writer_process.pid} .*Wait for it"):
            DemonstrationWriter(path, 2, (4, 4, 3), 1)
        assert not (tmp_path / "set.demos.partial").exists()
    finally:
        writer_process.kill()
        writer_process.wait()
    # its process is gone, so its lock is too (the kernel released it): the next writer takes it, and frees it
    with DemonstrationWriter(path, 1, (4, 4, 3), 1) as writer:
        writer.append(np.zeros((4, 4, 3), np.uint8), np.zeros(1, np.float32), 0, 0)
        writer.finish()
    assert path.exists()
    hold(lock).release()


def test_the_actions_digest_tells_two_collections_apart(synthetic_demos):
    one, same = synthetic_demos(seed=0), synthetic_demos(seed=0)
    assert one.actions_digest() == same.actions_digest() and len(one.actions_digest()) == 16
    drifted = synthetic_demos(seed=0)
    drifted.actions[3, 1] = np.nextafter(drifted.actions[3, 1], np.float32(2))  # one bit of one action
    assert drifted.actions_digest() != one.actions_digest()
    assert synthetic_demos(seed=0, episode_lengths=(6, 6)).actions_digest() != one.actions_digest()


def test_the_frames_digest_sees_one_pixel_and_reads_in_chunks():
    from copycat_lite.data.demonstrations import Demonstrations

    rng = np.random.default_rng(0)
    frames = rng.integers(0, 255, size=(10, 4, 4, 3), dtype=np.uint8)
    actions = rng.normal(size=(10, 2)).astype(np.float32)
    starts = np.zeros(10, bool); starts[0] = True

    def demos(f):
        prev = np.vstack([np.zeros((1, 2), np.float32), actions[:-1]])
        return Demonstrations(frames=f, actions=actions, prev_actions=prev, episode_starts=starts,
                              timesteps=np.arange(10, dtype=np.int32), episode_index=np.zeros(10, np.int32), state={}, meta={})

    one = demos(frames)
    assert one.frames_digest() == one.frames_digest(chunk_rows=3) == demos(frames.copy()).frames_digest()
    changed = frames.copy(); changed[7, 2, 1, 0] ^= 1
    assert demos(changed).frames_digest() != one.frames_digest()
    assert demos(changed).actions_digest() == one.actions_digest()  # the actions cannot tell these sets apart
