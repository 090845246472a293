"""What the motion says about how a log was read (replay.simlog.plausibility): the unit,
agents outside the walkable area for their whole life, several storeys."""

import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest
import shapely

from replay.simlog import Geometry, LogWarning, Tracks, read_log
from replay.simlog.plausibility import agents_outside, warn_outside, warn_storeys, warn_units

DATA = Path(__file__).parent / "data" / "logs"


def _walk(scale=1.0, *, fps=10.0, n_ticks=30, n_agents=4, unit="m", **fields):
    """Agents walking +x at 1.3 m/s in a room, sampled at 10 Hz, positions in 1/scale
    metres, the ticks read at ``fps`` (10: right)."""
    t = np.arange(n_ticks) / fps
    x = 1.0 + 1.3 * np.arange(n_ticks)[:, None] / 10.0 + 0.0 * np.arange(n_agents)
    y = np.broadcast_to(1.0 + np.arange(n_agents), x.shape)
    positions = np.stack([x, y], axis=-1) / scale
    valid = np.ones(x.shape, dtype=bool)
    tracks = Tracks.from_dense(np.arange(1, n_agents + 1), t, positions, valid, **fields)
    tracks.metadata["unit"] = unit
    return tracks


def _messages(fn, *args, **kw):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", LogWarning)
        result = fn(*args, **kw)
    return result, [str(w.message) for w in caught]


def test_metres_pass():
    assert _messages(warn_units, _walk(), options=("unit",)) == (False, [])


@pytest.mark.parametrize(("scale", "unit"), [(0.01, "cm"), (0.001, "mm")])
def test_centimetres_and_millimetres_read_as_metres(scale, unit):
    warned, messages = _messages(
        warn_units, _walk(scale, source="run.txt"), options=("fps", "unit")
    )
    assert warned and len(messages) == 1
    assert messages[0].startswith(f"run.txt: agents move at a median {1.3 / scale:.3g} m/s")
    assert f"the unit is probably {unit} (1.3 m/s" in messages[0]
    assert f"give the reader option unit (-O unit={unit};" in messages[0]


def test_millimetres_read_as_centimetres():
    # The reader scaled by 0.01 where 0.001 was right: ten times too far, 13 m/s.
    warned, messages = _messages(warn_units, _walk(0.1, unit="cm"), options=("unit",))
    assert warned and "read as cm: implausible for people; the unit is probably mm" in messages[0]


def test_a_reader_without_a_unit_option_says_so():
    _, messages = _messages(warn_units, _walk(0.01, source="a.rlog"), options=())
    assert "this reader takes no unit option: convert the file to metres" in messages[0]


def test_too_fast_for_any_unit_asks_about_the_frame_rate():
    # Metres at ten times the real frame rate: 13 m/s, and no smaller unit walks.
    _, messages = _messages(warn_units, _walk(fps=100, source="run.txt"), options=("fps", "unit"))
    assert messages == [
        "run.txt: agents move at a median 13 m/s, 0.13 m between samples, over a site 3.77 m "
        "across, read as m: faster than people move; is the frame rate right, and the unit? "
        "(reader options fps, unit); jump check skipped"
    ]


def test_standing_crowd_is_not_judged():
    tracks = _walk()
    still = Tracks.from_dense(
        tracks.agent_ids,
        tracks.times,
        np.broadcast_to(tracks.dense().positions[:1], tracks.dense().positions.shape),
        tracks.dense().valid,
    )
    assert _messages(warn_units, still) == (False, [])


# --- outside the walkable area ---------------------------------------------------------


def _room_tracks(positions, **fields):
    positions = np.asarray(positions, dtype=float)
    valid = np.ones(positions.shape[:2], dtype=bool)
    room = Geometry(walkable=shapely.box(0, 0, 10, 5), obstacles=(shapely.box(4, 2, 6, 3),))
    return Tracks.from_dense(
        [1, 2, 3, 4], np.arange(positions.shape[0]) * 0.1, positions, valid, geometry=room, **fields
    )


def test_agents_outside_for_their_whole_life():
    t = np.arange(5)[:, None]
    inside = np.stack([1 + 0.1 * t, 1 + 0 * t], axis=-1)
    outside = np.stack([20 + 0.1 * t, 1 + 0 * t], axis=-1)
    walks_in = np.stack([-3 + 1.0 * t, 1 + 0 * t], axis=-1)  # enters at t = 3
    in_obstacle = np.stack([5 + 0.01 * t, 2.5 + 0 * t], axis=-1)
    tracks = _room_tracks(np.concatenate([inside, outside, walks_in, in_obstacle], axis=1))
    assert agents_outside(tracks).tolist() == [1, 3]
    count, messages = _messages(warn_outside, tracks, options=("unit",), path_options=("geometry",))
    assert count == 2
    assert messages == [
        "<input>: 2 of 4 agent(s) stay outside the walkable area for their whole life (ids "
        "2, 4); drawn where the log puts them; if the geometry or the unit is wrong, give the "
        'reader option geometry (-O geometry=PATH; geometry = "PATH" under a scene\'s '
        '[log_options]), or give the reader option unit (-O unit=cm; unit = "cm" under a '
        "scene's [log_options])"
    ]


def test_within_the_tolerance_is_inside():
    t = np.arange(3)[:, None]
    on_the_wall = np.stack([10.2 + 0 * t, 1 + 0 * t], axis=-1)  # 0.2 m beyond the wall
    tracks = _room_tracks(np.concatenate([on_the_wall] * 4, axis=1))
    assert agents_outside(tracks).size == 0


def test_jpscore_geometry_of_another_run(tmp_path):
    # The corridor's agents, shifted 50 m: the named geometry does not hold them.
    text = (DATA / "jpscore_corridor.txt").read_text()
    lines = [
        "\t".join([f[0], f[1], f"{float(f[2]) + 50:.2f}", *f[3:]])
        if not line.startswith("#") and line.strip()
        else line
        for line in text.splitlines()
        for f in [line.split("\t")]
    ]
    (tmp_path / "run.txt").write_text("\n".join(lines) + "\n")
    shutil.copy(DATA / "corridor_geometry.xml", tmp_path)
    with pytest.warns(
        LogWarning,
        match=r"^run\.txt: 3 of 3 agent\(s\) stay outside the walkable area for their whole "
        r"life \(ids 1, 2, 3\); drawn where the log puts them; if the geometry or the unit is "
        r"wrong, give the reader option geometry \(-O geometry=PATH;",
    ):
        read_log(tmp_path / "run.txt")


# --- storeys ---------------------------------------------------------------------------


def test_several_levels_warn_once():
    levels = np.zeros((30, 4), dtype=int)
    levels[15:, 2] = 1
    _, messages = _messages(warn_storeys, _walk(levels=levels, source="house.rlog"))
    assert messages == [
        "house.rlog: agents on 2 levels (0, 1); multi-storey buildings are not drawn yet: "
        "each agent is drawn at its level's height (level x [animation] level_height, 3 m by "
        "default) and the building as one floor at ground level"
    ]
    assert _messages(warn_storeys, _walk(levels=np.zeros((30, 4), dtype=int))) == (False, [])


def test_z_range_beyond_a_storey():
    tracks = _walk(source="hall.txt")
    tracks.metadata["z_range"] = (0.0, 6.0)
    warned, messages = _messages(warn_storeys, tracks)
    assert warned and messages[0].startswith("hall.txt: z runs from 0 to 6 m, more than a storey")
    tracks.metadata["z_range"] = (0.0, 2.0)
    assert _messages(warn_storeys, tracks) == (False, [])
    tracks.metadata["z_range"] = (0.0, 6.0)
    assert _messages(warn_storeys, tracks, use_z=False) == (False, [])
