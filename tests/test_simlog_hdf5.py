"""HDF5 trajectories (replay.simlog.hdf5) on files written here with h5py in each layout:
the Pedestrian Dynamics Data Archive's (as PedPy reads it) and JuPedSim's
``Hdf5TrajectoryWriter`` schemas 1 and 2 (docs/readers.md says where each comes from)."""

import json
import subprocess
import sys
import warnings

import h5py
import numpy as np
import pytest
import shapely

from replay.errors import LogError
from replay.simlog import LogWarning, detect_format, hdf5, read_log

ROOM = "POLYGON ((0 0, 10 0, 10 6, 0 6, 0 0))"
ARCHIVE = np.dtype([("id", "<i8"), ("frame", "<i8"), ("x", "<f8"), ("y", "<f8"), ("z", "<f8")])


def _walkers(n_agents=3, n_frames=20, fps=25.0, speed=1.2):
    """Rows (id, frame, x, y, z) of agents walking +x at ``speed``; agent k enters at
    frame 2k (sorted by id, then frame, as the archive's files are)."""
    rows = []
    for k in range(n_agents):
        for frame in range(2 * k, n_frames):
            rows.append((k + 1, frame, 1.0 + speed * (frame - 2 * k) / fps, 1.0 + k, 1.7))
    return rows


def _archive(path, rows=None, *, fps=25.0, dtype=ARCHIVE, unit="m", **root):
    """A data-archive file: /trajectory with fps and per-column descriptions, root WKT."""
    data = np.array(rows or _walkers(), dtype=dtype)
    with h5py.File(path, "w") as f:
        ds = f.create_dataset("trajectory", data=data)
        if fps is not None:
            ds.attrs["fps"] = fps
        ds.attrs["id"] = "unique identifier for pedestrian"
        ds.attrs["frame"] = "frame number"
        ds.attrs["x"] = f"pedestrian x-coordinate [{unit}]"
        ds.attrs["y"] = f"pedestrian y-coordinate [{unit}]"
        ds.attrs["z"] = f"pedestrian z-coordinate [{unit}]"
        attrs = {
            "wkt_geometry": ROOM,
            "file_version": "1.0.0",
            "experiment_title": "corridor",
            "run_name": "run 1",
            **root,
        }
        for key, value in attrs.items():
            if value is not None:
                f.attrs[key] = value
    return path


def test_archive_layout_read(tmp_path):
    path = _archive(tmp_path / "run.h5")
    assert detect_format(path) == "hdf5"
    tracks = read_log(path)
    assert tracks.format == "hdf5" and tracks.agent_ids.tolist() == [1, 2, 3]
    np.testing.assert_allclose(tracks.times, np.arange(20) / 25)
    dense = tracks.dense()
    assert dense.valid[:, 0].all() and not dense.valid[:4, 2].any() and dense.valid[4:, 2].all()
    np.testing.assert_allclose(dense.positions[10, 0], [1.0 + 1.2 * 10 / 25, 1.0])
    assert tracks.geometry.walkable.equals(shapely.from_wkt(ROOM))
    meta = tracks.metadata
    assert (meta["fps"], meta["unit"], meta["z_range"]) == (25.0, "m", (1.7, 1.7))
    assert (meta["file_version"], meta["experiment_title"], meta["run_name"]) == (
        "1.0.0",
        "corridor",
        "run 1",
    )
    assert tracks.actions_derived


def test_archive_unit_from_the_column_description_and_option(tmp_path):
    rows = [(i, f, x * 100, y * 100, z * 100) for i, f, x, y, z in _walkers()]
    path = _archive(tmp_path / "cm.h5", rows, unit="cm")
    tracks = hdf5.read(path)
    assert tracks.metadata["unit"] == "cm"
    np.testing.assert_allclose(tracks.rows.xy, hdf5.read(_archive(tmp_path / "m.h5")).rows.xy)
    assert hdf5.read(path, unit="m").rows.xy.max() > 100


def test_fps_option_and_missing_fps(tmp_path):
    path = _archive(tmp_path / "nofps.h5", fps=None)
    with pytest.raises(
        LogError,
        match=r"^nofps\.h5: no frame rate: /trajectory has no 'fps' attribute \(nor the root "
        r"'fps' or 'dt'\); give the reader option fps \(-O fps=25;",
    ):
        read_log(path)
    np.testing.assert_allclose(read_log(path, fps=10).times, np.arange(20) / 10)
    with pytest.raises(LogError, match=r"fps is 'fast'; expected a positive number"):
        hdf5.read(path, fps="fast")


def test_jupedsim_schema_1_layout(tmp_path):
    # Hdf5TrajectoryWriter, schema 1: frame/id uint32 first, orientation columns, fps on
    # the dataset and the root, column units as JSON, gzip.
    dtype = np.dtype(
        [
            ("frame", "<u4"),
            ("id", "<u4"),
            ("x", "<f8"),
            ("y", "<f8"),
            ("z", "<f8"),
            ("ox", "<f8"),
            ("oy", "<f8"),
        ]
    )
    rows = sorted((f, i, x, y, 0.0, 1.0, 0.0) for i, f, x, y, _ in _walkers(fps=10))
    path = tmp_path / "jps1.h5"
    with h5py.File(path, "w") as f:
        ds = f.create_dataset(
            "trajectory", data=np.array(rows, dtype=dtype), compression="gzip", shuffle=True
        )
        ds.attrs["fps"] = 10.0
        ds.attrs["column_units"] = json.dumps({"frame": "-", "id": "-", "x": "m", "y": "m"})
        f.attrs.update(schema_version=1, producer="JuPedSim", fps=10.0, wkt_geometry=ROOM)
    tracks = read_log(path)
    assert tracks.n_agents == 3 and tracks.metadata["schema_version"] == "1"
    np.testing.assert_allclose(tracks.times, np.arange(20) / 10)
    assert tracks.metadata["producer"] == "JuPedSim" and tracks.geometry.walkable.area == 60


def _jupedsim_v2(path, rows, *, every_nth_frame=4, dt=0.01, zstd=True):
    import hdf5plugin

    dtype = np.dtype(
        [
            ("frame", "<u8"),
            ("id", "<u8"),
            ("x", "<f4"),
            ("y", "<f4"),
            ("z", "<f4"),
            ("region_id", "<u8"),
        ]
    )
    regions = np.array(
        [
            (0, "POLYGON ((0 0, 10 0, 10 3, 0 3, 0 0))"),
            (1, "POLYGON ((0 3, 10 3, 10 6, 0 6, 0 3))"),
        ],
        dtype=[("id", "<u8"), ("wkt", h5py.string_dtype())],
    )
    with h5py.File(path, "w") as f:
        f.attrs.update(
            schema_version=2, producer="JuPedSim", dt=dt, every_nth_frame=every_nth_frame
        )
        extra = hdf5plugin.Zstd(clevel=3) if zstd else {}
        ds = f.create_dataset(
            "trajectory", data=np.array(rows, dtype=dtype), chunks=(16,), shuffle=True, **extra
        )
        ds.attrs["x"] = "X position of the agent [m] x/y forms the ground plane"
        f.create_dataset("regions", data=regions)
    return path


def test_jupedsim_schema_2_layout_zstd_regions_and_storeys(tmp_path):
    # schema 2: no fps (dt x every_nth_frame), geometry as /regions, z up, Zstd.
    rows = [(f, i, x, y, 0.0 if i < 3 else 4.0, 0) for i, f, x, y, _ in _walkers(fps=25)]
    path = _jupedsim_v2(tmp_path / "jps2.h5", sorted(rows))
    with pytest.warns(LogWarning, match=r"^jps2\.h5: z runs from 0 to 4 m, more than a storey"):
        tracks = read_log(path)
    np.testing.assert_allclose(tracks.times, np.arange(20) / 25)  # 1 / (0.01 * 4)
    assert tracks.geometry.walkable.equals(shapely.box(0, 0, 10, 6))
    assert tracks.metadata["z_range"] == (0.0, 4.0) and tracks.metadata["schema_version"] == "2"


def test_zstd_without_hdf5plugin_names_it(tmp_path):
    path = _jupedsim_v2(
        tmp_path / "jps2.h5", sorted((f, i, x, y, 0, 0) for i, f, x, y, _ in _walkers())
    )
    code = (
        "import sys; sys.modules['hdf5plugin'] = None\n"
        "from replay.simlog import hdf5\n"
        "from replay.errors import LogError\n"
        "try:\n"
        f"    hdf5.read({str(path)!r})\n"
        "except LogError as err:\n"
        "    print(err)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True
    )
    assert done.stdout.strip() == (
        "jps2.h5: /trajectory is compressed with Zstd (HDF5 filter 32015), which h5py reads "
        "only with the hdf5plugin package; install it (pip install hdf5plugin, or replay[zstd])"
    )


def _edit(path, fn):
    with h5py.File(path, "a") as f:
        fn(f)
    return path


def _replace_trajectory(data):
    def fn(f):
        del f["trajectory"]
        f.create_dataset("trajectory", data=data).attrs["fps"] = 25.0

    return fn


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (
            lambda f: f.move("trajectory", "positions"),
            r"^bad\.h5: no dataset /trajectory; expected the data archive or JuPedSim "
            r"layout \(found positions\)$",
        ),
        (
            _replace_trajectory(np.zeros((4, 5))),
            r"^bad\.h5: /trajectory holds float64 values; expected compound rows with "
            r"fields id, frame, x, y$",
        ),
        (
            _replace_trajectory(
                np.zeros(3, dtype=[("id", "<i8"), ("frame", "<f8"), ("x", "<f8"), ("y", "<f8")])
            ),
            r"^bad\.h5: /trajectory field frame has dtype float64; expected an integer$",
        ),
        (
            _replace_trajectory(
                np.zeros(3, dtype=[("id", "S4"), ("frame", "<i8"), ("x", "<f8"), ("y", "<f8")])
            ),
            r"^bad\.h5: /trajectory field id has dtype \|S4; expected an integer$",
        ),
        (
            _replace_trajectory(np.zeros(3, dtype=[("id", "<i8"), ("frame", "<i8"), ("x", "<f8")])),
            r"^bad\.h5: /trajectory has no field y; expected id, frame, x, y "
            r"\(found id, frame, x\)$",
        ),
        (
            lambda f: f.attrs.__setitem__("wkt_geometry", "POLYGON ((0 0, 1"),
            r"^bad\.h5: the root attribute wkt_geometry: expected WKT of the walkable area",
        ),
        (
            lambda f: f["trajectory"].attrs.__setitem__("fps", -3.0),
            r"^bad\.h5: the fps attribute of /trajectory is '-3\.0'; expected a positive number$",
        ),
        (
            _replace_trajectory(np.array([(1, 0, 0.0, 0.0, 0.0), (1, 0, 1.0, 0.0, 0.0)], ARCHIVE)),
            r"^bad\.h5:2: agent 1 appears twice at tick 0",
        ),
        (
            _replace_trajectory(np.zeros(0, ARCHIVE)),
            r"^bad\.h5: no trajectory rows",
        ),
    ],
)
def test_bad_files(tmp_path, edit, message):
    path = _edit(_archive(tmp_path / "bad.h5"), edit)
    with pytest.raises(LogError, match=message):
        read_log(path)


def test_not_hdf5_and_cut_off(tmp_path):
    fake = tmp_path / "fake.h5"
    fake.write_text("id frame x y\n")
    assert not hdf5.sniff(fake, fake.read_bytes())
    whole = _archive(tmp_path / "whole.h5").read_bytes()
    cut = tmp_path / "cut.h5"
    cut.write_bytes(whole[: len(whole) // 2])
    assert detect_format(cut) == "hdf5"
    with pytest.raises(LogError, match=r"^cut\.h5: (cannot open as HDF5|cannot read /trajectory)"):
        read_log(cut)


def test_file_is_not_modified(tmp_path):
    path = _archive(tmp_path / "run.h5")
    before = path.read_bytes()
    with warnings.catch_warnings():
        warnings.simplefilter("error", LogWarning)
        read_log(path)
    assert path.read_bytes() == before
