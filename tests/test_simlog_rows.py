"""tracks_from_rows: long-form rows to dense (T, A) arrays."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from replay.errors import LogError
from replay.simlog.rows import require_increasing_ticks, tracks_from_rows


def test_dense_arrays_with_gaps_and_unsorted_rows():
    ticks = [2, 0, 0, 2, 5]
    ids = [7, 7, 3, 3, 7]
    xy = [[2.0, 2.5], [0.0, 0.5], [10.0, 10.5], [12.0, 12.5], [5.0, 5.5]]
    tr = tracks_from_rows(ticks, ids, xy, tick_seconds=0.5, source="a.txt", format="x")
    assert tr.agent_ids.tolist() == [3, 7]
    assert tr.times.tolist() == [0.0, 1.0, 2.5]  # distinct ticks present, k * step
    assert tr.dense().valid.tolist() == [[True, True], [True, True], [False, True]]
    assert tr.dense().positions[1, 0].tolist() == [12.0, 12.5]
    assert tr.dense().positions[2, 1].tolist() == [5.0, 5.5]
    assert np.isnan(tr.dense().positions[2, 0]).all()
    assert (tr.dense().actions == -1).all() and tr.vocabulary == ()
    assert tr.dense().levels is None and tr.format == "x" and tr.source == "a.txt"


def test_actions_and_levels_are_scattered_and_filled():
    tr = tracks_from_rows(
        [0, 0, 1],
        [1, 2, 2],
        np.zeros((3, 2)),
        tick_seconds=1.0,
        actions=[1, 0, 1],
        vocabulary=("walk", "run"),
        levels=[0, 2, 3],
    )
    assert tr.dense().actions.tolist() == [[1, 0], [-1, 1]]
    assert tr.dense().actions.dtype == np.int16
    assert tr.dense().levels.tolist() == [[0, 2], [-1, 3]]
    assert tr.vocabulary == ("walk", "run")


def test_per_row_times():
    tr = tracks_from_rows([0, 0, 3], [1, 2, 1], np.zeros((3, 2)), times=[0.0, 0.0, 0.9])
    assert tr.times.tolist() == [0.0, 0.9]


def test_duplicate_pair_names_both_lines():
    with pytest.raises(
        LogError,
        match=r"^run\.txt:12: agent 4 appears twice at tick 3 "
        r"\(also at line 10\)",
    ):
        tracks_from_rows(
            [3, 1, 3],
            [4, 4, 4],
            np.zeros((3, 2)),
            tick_seconds=1.0,
            source="/x/run.txt",
            rows=[10, 11, 12],
        )


def test_duplicate_without_line_numbers_names_rows():
    with pytest.raises(LogError, match=r"^run\.txt: row 2: agent 4 .*\(also at row 1\)"):
        tracks_from_rows([3, 3], [4, 4], np.zeros((2, 2)), tick_seconds=1.0, source="run.txt")


def test_missing_time_step():
    with pytest.raises(LogError, match="no time step: give tick_seconds"):
        tracks_from_rows([0], [1], [[0.0, 0.0]], source="a.txt")


@pytest.mark.parametrize("step", [0.0, -1.0, float("nan")])
def test_bad_time_step(step):
    with pytest.raises(LogError, match="tick duration must be a positive number"):
        tracks_from_rows([0], [1], [[0.0, 0.0]], tick_seconds=step)


def test_non_finite_position_names_line():
    with pytest.raises(LogError, match=r"^a\.txt:8: expected a finite position.*got \(1\.0, nan\)"):
        tracks_from_rows(
            [0, 1], [1, 1], [[0, 0], [1, np.nan]], tick_seconds=1.0, source="a.txt", rows=[7, 8]
        )


def test_fractional_tick_and_agent():
    with pytest.raises(LogError, match=r"a\.txt:2: expected an integer tick, got 1\.5"):
        tracks_from_rows(
            [0.0, 1.5], [1, 1], np.zeros((2, 2)), tick_seconds=1.0, source="a.txt", rows=[1, 2]
        )
    with pytest.raises(LogError, match=r"expected an integer agent id, got 2\.5"):
        tracks_from_rows([0, 1], [1.0, 2.5], np.zeros((2, 2)), tick_seconds=1.0)


def test_shape_mismatch_and_empty():
    with pytest.raises(LogError, match=r"positions have shape \(2, 3\), expected \(2, 2\)"):
        tracks_from_rows([0, 1], [1, 1], np.zeros((2, 3)), tick_seconds=1.0)
    with pytest.raises(LogError, match=r"agent ids has shape \(3,\), expected \(2,\)"):
        tracks_from_rows([0, 1], [1, 1, 1], np.zeros((2, 2)), tick_seconds=1.0)
    with pytest.raises(LogError, match="no trajectory rows"):
        tracks_from_rows([], [], np.zeros((0, 2)), tick_seconds=1.0)


def test_action_code_outside_vocabulary():
    with pytest.raises(LogError, match="action code 2 is outside the vocabulary of 2 words"):
        tracks_from_rows(
            [0], [1], [[0, 0]], tick_seconds=1.0, actions=[2], vocabulary=("walk", "run")
        )


def test_inconsistent_and_backward_times():
    with pytest.raises(LogError, match=r"time 0\.5 s differs from other rows of tick 0"):
        tracks_from_rows([0, 0], [1, 2], np.zeros((2, 2)), times=[0.0, 0.5])
    with pytest.raises(LogError, match=r"tick 1 has time 0\.5 s, expected later than tick 0"):
        tracks_from_rows([0, 1], [1, 1], np.zeros((2, 2)), times=[1.0, 0.5])


def test_require_increasing_ticks():
    require_increasing_ticks([0, 0, 1, 3])
    with pytest.raises(LogError, match=r"^t\.txt:9: frame 1 comes after frame 3"):
        require_increasing_ticks([0, 3, 1], source="t.txt", rows=[5, 7, 9], what="frame")


def test_require_increasing_ticks_per_agent():
    # Sorted by agent, then frame (PeTrack): fine; agent 2 going back from 5 to 4: not.
    require_increasing_ticks([0, 1, 2, 0, 1], agents=[1, 1, 1, 2, 2])
    with pytest.raises(LogError, match=r"^t\.txt:4: tick 4 comes after tick 5 for agent 2"):
        require_increasing_ticks(
            [0, 5, 1, 4], agents=[1, 2, 1, 2], source="t.txt", rows=[1, 2, 3, 4]
        )


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(st.integers(0, 30), st.integers(-5, 5)), min_size=1, max_size=60, unique=True
    ),
    st.randoms(),
)
def test_every_row_lands_at_its_tick_and_agent(pairs, rnd):
    rnd.shuffle(pairs)
    ticks = np.array([p[0] for p in pairs])
    ids = np.array([p[1] for p in pairs])
    xy = np.stack([ticks * 10.0 + ids, ids * 0.5], axis=1)
    tr = tracks_from_rows(ticks, ids, xy, tick_seconds=0.1)
    assert tr.dense().valid.sum() == len(pairs)
    t_idx = np.searchsorted(tr.metadata["ticks"], ticks)
    a_idx = np.searchsorted(tr.agent_ids, ids)
    np.testing.assert_array_equal(tr.dense().positions[t_idx, a_idx], xy)
    assert np.all(np.diff(tr.times) > 0)
    assert np.isnan(tr.dense().positions[~tr.dense().valid]).all()


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.integers(-(2**40), 2**40), min_size=1, max_size=50),
    st.integers(0, 2**40),
    st.sampled_from([np.int64, np.int32, np.uint16]),
)
def test_distinct_matches_np_unique(values, spread, dtype):
    # Dense and sparse ranges take different paths; both must equal np.unique.
    from replay.simlog.rows import _distinct

    info = np.iinfo(dtype)
    arr = np.clip(np.array(values) % (spread + 1), info.min, info.max).astype(dtype)
    got_values, got_index = _distinct(arr)
    want_values, want_index = np.unique(arr, return_inverse=True)
    np.testing.assert_array_equal(got_values, want_values)
    np.testing.assert_array_equal(got_index, want_index)


def test_memory_follows_the_rows_not_ticks_times_agents(tmp_path):
    # 6,000 rows, each a new tick and a new agent: dense ticks x agents arrays would be
    # 36 million cells (about 700 MB); the rows are a few hundred kilobytes.
    import tracemalloc

    from replay.simlog import read_log

    n = 6000
    path = tmp_path / "diagonal.rlog"
    lines = [f"{k},{k},{k * 0.01:.2f},0.5,walk\n" for k in range(n)]
    path.write_text(
        "# replay-log 1\n# space: continuous\n# tick: 0.1\ntick,agent,x,y,action\n" + "".join(lines)
    )
    tracemalloc.start()
    try:
        tracks = read_log(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert tracks.n_rows == n and tracks.n_agents == n and tracks.n_ticks == n
    assert peak < 20 * 2**20, f"peak {peak / 2**20:.1f} MiB for {n} rows"
