"""Tests of the recorded-motion loaders, the clip index, the download and RecordedHuman placement."""

from __future__ import annotations

import json
import math
import os
import socket
import threading
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import numpy as np
import pytest

from hri_gym.humans import datasets as ds
from hri_gym.humans.datasets import (
    DataDownloadError,
    Recording,
    UnknownClipError,
    data_root,
    download,
    list_clips,
    load_buetepage,
    load_clip,
    load_vicon,
)
from hri_gym.humans.recorded import DEFAULT_TORSO_HEIGHT, RecordedHuman, facing_yaw
from hri_gym.humans.skeleton import (
    HEAD,
    L_ELBOW,
    L_HAND,
    L_SHOULDER,
    N_JOINTS,
    NECK,
    R_ELBOW,
    R_HAND,
    R_SHOULDER,
    TORSO,
)

# ---------------------------------------------------------------------------------------------
# Helpers that write small files in the two formats
# ---------------------------------------------------------------------------------------------

# A Bütepage frame in the sensor frame (mm; x sideways, y up, z depth), source joint order:
# torso, head, right shoulder, left shoulder, right elbow, left elbow, right hand, left hand.
# The person faces the sensor, hands towards it; in the mirrored frame their right is at -x.
_BP_BASE = np.array(
    [
        [0.0, 0.0, 1500.0],
        [0.0, 380.0, 1500.0],
        [-150.0, 170.0, 1500.0],
        [150.0, 170.0, 1500.0],
        [-170.0, -80.0, 1500.0],
        [170.0, -80.0, 1500.0],
        [-200.0, -100.0, 1300.0],
        [200.0, -100.0, 1300.0],
    ]
)


def _bp_line(dt: float, joints_mm: np.ndarray) -> str:
    return " ".join([repr(float(dt)), "8", *(repr(float(v)) for v in joints_mm.ravel())])


def _write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    return path


_VICON_OBJECTS = (
    "collar",
    "head",
    "left_elbow",
    "left_hand",
    "left_shoulder",
    "right_elbow",
    "right_hand",
    "right_shoulder",
    "hip",
)


def _vicon_text(
    tracks: dict[str, np.ndarray],
    rate: float = 100.0,
    bom: bool = True,
    frames: list[int] | None = None,
) -> str:
    """A Vicon Tracker export: ``tracks[obj]`` is ``(N, 3)`` mm, NaN written as an empty cell."""
    objs = list(tracks)
    n = len(next(iter(tracks.values())))
    names = ["", ""]
    cols = ["Frame", "Sub Frame"]
    units = ["", ""]
    for o in objs:
        names += [f"Global Angle {o}:{o}"] + [""] * 5
        cols += ["RX", "RY", "RZ", "TX", "TY", "TZ"]
        units += ["rad"] * 3 + ["mm"] * 3
    lines = ["Objects", f"{rate:g}", ",".join(names) + ",", ",".join(cols), ",".join(units)]
    frames = frames if frames is not None else list(range(1, n + 1))
    for k in range(n):
        cells = [str(frames[k]), "0"]
        for o in objs:
            p = tracks[o][k]
            if np.isnan(p).any():
                cells += [""] * 6
            else:
                cells += ["0.1", "0.2", "0.3", *(f"{v:.6f}" for v in p)]
        lines.append(",".join(cells))
    return ("\ufeff" if bom else "") + "\n".join(lines) + "\n"


def _vicon_static(n: int) -> dict[str, np.ndarray]:
    """A person in the lab frame (mm, z up) facing +y: their left (z x y = -x) is at -x."""
    base = {
        "collar": (0.0, 20.0, 1450.0),
        "head": (0.0, -50.0, 1800.0),
        "left_shoulder": (-140.0, 0.0, 1450.0),
        "right_shoulder": (140.0, 0.0, 1450.0),
        "left_elbow": (-180.0, -30.0, 1180.0),
        "right_elbow": (180.0, -30.0, 1180.0),
        "left_hand": (-150.0, 250.0, 1100.0),
        "right_hand": (150.0, 250.0, 1100.0),
        "hip": (0.0, 0.0, 1050.0),
    }
    return {o: np.tile(np.asarray(base[o]), (n, 1)) for o in _VICON_OBJECTS}


# ---------------------------------------------------------------------------------------------
# Bütepage loader
# ---------------------------------------------------------------------------------------------


def test_buetepage_mapping_units_and_frame(tmp_path: Path) -> None:
    f = _write(
        tmp_path / "waving" / "pair_1_rec_0_user_1.txt",
        "\n".join(_bp_line(1.0 / 30.0, _BP_BASE) for _ in range(4)) + "\n",
    )
    rec = load_buetepage(f)
    assert rec.name == "buetepage/waving/pair_1_rec_0_user_1"
    assert rec.dataset == "buetepage" and rec.path == f and rec.skipped_lines == 0
    assert rec.rate_hz == 30.0 and rec.positions.shape == (4, N_JOINTS, 3)
    assert rec.valid.all()
    world = np.stack([_BP_BASE[:, 2], -_BP_BASE[:, 0], _BP_BASE[:, 1]], axis=-1) / 1000.0
    p = rec.positions[0]
    np.testing.assert_allclose(p[TORSO], world[0])
    np.testing.assert_allclose(p[HEAD], world[1])
    np.testing.assert_allclose(p[R_SHOULDER], world[2])
    np.testing.assert_allclose(p[L_SHOULDER], world[3])
    np.testing.assert_allclose(p[R_ELBOW], world[4])
    np.testing.assert_allclose(p[L_ELBOW], world[5])
    np.testing.assert_allclose(p[R_HAND], world[6])
    np.testing.assert_allclose(p[L_HAND], world[7])
    np.testing.assert_allclose(p[NECK], 0.5 * (world[2] + world[3]))
    # z up, metres: the head is 0.38 m above the torso.
    assert p[HEAD, 2] - p[TORSO, 2] == pytest.approx(0.38)
    # Right-handed: facing f = (left - right shoulder) x z points at the sensor (-X), the side
    # the hands are on; the person's left, z x f = -Y, is where the left shoulder is.
    f_dir = np.cross(p[L_SHOULDER] - p[R_SHOULDER], [0.0, 0.0, 1.0])
    assert f_dir[0] < 0 and abs(f_dir[1]) < 1e-12
    assert p[L_HAND, 0] < p[TORSO, 0] and p[L_SHOULDER, 1] < 0 < p[R_SHOULDER, 1]


def test_buetepage_skips_malformed_and_truncated_lines(tmp_path: Path) -> None:
    good = [_bp_line(0.033, _BP_BASE + k) for k in range(5)]
    bad_count = _bp_line(0.033, _BP_BASE)[:-40].rsplit(" ", 3)[0]  # too few numbers
    text = "\n".join(
        [
            good[0],
            "foo bar baz",  # non-numeric, no readable dt
            good[1],
            bad_count,
            good[2],
            good[3].replace(" 8 ", " 8 nan ", 1).rsplit(" ", 1)[0],  # non-finite number
            "",  # blank lines are not counted
            good[4].replace(" 8 ", " 7 ", 1),  # n != 8
            good[4].replace("0.033", "-0.033", 1),  # dt <= 0
            good[4],
            good[0][: len(good[0]) // 2],  # cut mid-line, no newline at the end
        ]
    )
    rec = load_buetepage(_write(tmp_path / "shaking" / "pair_0_rec_1_user_1.txt", text))
    assert rec.skipped_lines == 6
    assert rec.valid.all() and np.isfinite(rec.positions).all()


def test_buetepage_clock_advances_over_a_line_with_readable_dt(tmp_path: Path) -> None:
    # Frames at t = 0, 0.1 (joints unreadable), 0.2: the last one must stay at 0.2 s.
    lines = [_bp_line(0.1, _BP_BASE), "0.1 8 x y z", _bp_line(0.1, _BP_BASE + 10.0)]
    rec = load_buetepage(_write(tmp_path / "a" / "pair_0_rec_0_user_1.txt", "\n".join(lines)))
    assert rec.skipped_lines == 1
    assert rec.n_frames == 7  # 0 .. 0.2 s at 30 Hz
    assert rec.duration == pytest.approx(0.2)


@pytest.mark.parametrize("text", ["", "\n\n", "garbage line\n1 2 3\n"])
def test_buetepage_no_usable_frame_raises(tmp_path: Path, text: str) -> None:
    f = _write(tmp_path / "waving" / "pair_9_rec_0_user_1.txt", text)
    with pytest.raises(ValueError, match=r"pair_9_rec_0_user_1\.txt.*no usable frame"):
        load_buetepage(f)


def test_buetepage_resampling_matches_analytic_motion(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    dts = rng.uniform(0.019, 0.054, size=200)
    t_src = np.concatenate([[0.0], np.cumsum(dts[1:])])  # the first line's dt is not used
    vel = np.array([0.3, -0.2, 0.1]) * 1000.0  # mm/s, in the sensor frame
    amp, omega = 100.0, 2 * math.pi * 1.0  # a 1 Hz, 10 cm sine on the right hand's x

    def joints(t: float) -> np.ndarray:
        j = _BP_BASE + vel * t
        j[6, 0] = _BP_BASE[6, 0] + amp * math.sin(omega * t)
        return j

    text = "\n".join(_bp_line(dt, joints(t)) for dt, t in zip(dts, t_src, strict=True))
    rec = load_buetepage(_write(tmp_path / "rocket" / "pair_1_rec_0_user_2.txt", text))
    assert rec.n_frames == math.floor(t_src[-1] * 30.0 + 1e-6) + 1
    t_out = rec.times
    expect = np.array([joints(t) for t in t_out]) / 1000.0
    world = np.stack([expect[..., 2], -expect[..., 0], expect[..., 1]], axis=-1)
    # Linear motion is reproduced exactly by linear interpolation.
    np.testing.assert_allclose(rec.positions[:, TORSO], world[:, 0], atol=1e-9)
    np.testing.assert_allclose(rec.positions[:, L_HAND], world[:, 7], atol=1e-9)
    # The sine is within the interpolation bound h^2/8 * max|f''| (h <= 54 ms).
    bound = 0.054**2 / 8 * (amp / 1000.0) * omega**2
    err = np.abs(rec.positions[:, R_HAND, 1] - world[:, 6, 1])
    assert err.max() <= bound + 1e-12
    assert err.max() > 0  # it was interpolated, not copied


def test_recording_checks_shapes() -> None:
    with pytest.raises(ValueError, match="shape"):
        Recording("x", np.zeros((5, 8, 3)), np.ones((5, 8), dtype=bool))
    with pytest.raises(ValueError, match="valid"):
        Recording("x", np.zeros((5, 9, 3)), np.ones((4, 9), dtype=bool))
    with pytest.raises(ValueError, match="boolean"):
        Recording("x", np.zeros((5, 9, 3)), np.ones((5, 9)))
    with pytest.raises(ValueError, match="T >= 1"):
        Recording("x", np.zeros((0, 9, 3)), np.ones((0, 9), dtype=bool))
    pos = np.zeros((2, 9, 3))
    pos[1, 3] = np.nan
    valid = np.ones((2, 9), dtype=bool)
    valid[0, 2] = False
    rec = Recording("x", pos, valid)
    assert not rec.valid[1, 3] and np.isnan(rec.positions[0, 2]).all()
    assert not rec.positions.flags.writeable


# ---------------------------------------------------------------------------------------------
# Vicon loader
# ---------------------------------------------------------------------------------------------


def test_vicon_mapping_bom_and_columns_by_name(tmp_path: Path) -> None:
    tracks = _vicon_static(4)
    # Objects in another order than the real exports: columns must be found by name.
    shuffled = {o: tracks[o] for o in reversed(_VICON_OBJECTS)}
    f = _write(tmp_path / "ObjectInspection" / "3.csv", _vicon_text(shuffled, bom=True))
    assert f.read_bytes().startswith(b"\xef\xbb\xbf")
    rec = load_vicon(f)
    assert rec.name == "thumm/ObjectInspection/3" and rec.dataset == "thumm"
    assert rec.skipped_lines == 0 and rec.valid.all()
    m = {o: tracks[o][0] / 1000.0 for o in tracks}
    p = rec.positions[0]
    np.testing.assert_allclose(p[HEAD], m["head"])
    np.testing.assert_allclose(p[L_HAND], m["left_hand"])
    np.testing.assert_allclose(p[R_ELBOW], m["right_elbow"])
    np.testing.assert_allclose(
        p[TORSO], (m["left_shoulder"] + m["right_shoulder"] + 2 * m["hip"]) / 4
    )
    np.testing.assert_allclose(p[NECK], (m["left_shoulder"] + m["right_shoulder"]) / 2)
    # 4 frames at 100 Hz span 30 ms: a single 30 Hz frame.
    assert rec.n_frames == 1


def test_vicon_resampling_100_to_30_hz(tmp_path: Path) -> None:
    n = 301  # 3 s at 100 Hz
    t = np.arange(n) / 100.0
    tracks = _vicon_static(n)
    tracks["left_hand"] = tracks["left_hand"] + np.outer(t, [100.0, -200.0, 50.0])
    tracks["right_hand"] = tracks["right_hand"].copy()
    tracks["right_hand"][:, 2] += 100.0 * np.sin(2 * math.pi * 0.5 * t)
    rec = load_vicon(_write(tmp_path / "T" / "0.csv", _vicon_text(tracks, bom=False)))
    assert rec.rate_hz == 30.0 and rec.n_frames == 91
    t_out = rec.times
    lh = (tracks["left_hand"][0] + np.outer(t_out, [100.0, -200.0, 50.0])) / 1000.0
    np.testing.assert_allclose(rec.positions[:, L_HAND], lh, atol=1e-8)
    rz = (tracks["right_hand"][0, 2] + 100.0 * np.sin(2 * math.pi * 0.5 * t_out)) / 1000.0
    bound = 0.01**2 / 8 * 0.1 * (2 * math.pi * 0.5) ** 2
    assert np.abs(rec.positions[:, R_HAND, 2] - rz).max() <= bound + 1e-9


def test_vicon_frame_numbers_give_the_clock(tmp_path: Path) -> None:
    # A dropped frame (no row for frame 3) must not shift later frames in time.
    n = 12
    tracks = _vicon_static(n)
    frames = [1, 2, *range(4, 4 + n - 2)]
    tracks["left_hand"] = tracks["left_hand"] + np.outer(np.asarray(frames) - 1, [10.0, 0.0, 0.0])
    rec = load_vicon(_write(tmp_path / "T" / "1.csv", _vicon_text(tracks, frames=frames)))
    # Output frame 3 is t = 0.1 s = source frame 11 (value 10 mm per frame step).
    np.testing.assert_allclose(
        rec.positions[3, L_HAND, 0], (tracks["left_hand"][0, 0] + 100.0) / 1000.0
    )


def test_vicon_empty_cells_are_masked_not_zero(tmp_path: Path) -> None:
    n = 31  # 0.3 s: output frames at source samples 0, 3.33, 6.67, 10, ...
    tracks = _vicon_static(n)
    tracks["left_hand"][3] = np.nan  # output 1 (t = 1/30) interpolates between sources 3 and 4
    tracks["right_hand"][11] = np.nan  # output 3 falls exactly on source 10: still valid
    tracks["head"][20] = np.nan  # output 6 falls exactly on source 20: invalid
    tracks["left_shoulder"][6:8] = np.nan  # output 2 (6.67) -> torso invalid, neck from the collar
    rec = load_vicon(_write(tmp_path / "T" / "2.csv", _vicon_text(tracks)))
    v = rec.valid
    assert not v[1, L_HAND] and v[0, L_HAND] and v[2, L_HAND]
    assert v[3, R_HAND]
    assert not v[6, HEAD] and v[5, HEAD] and v[7, HEAD]
    assert not v[2, L_SHOULDER] and not v[2, TORSO]
    assert v[2, NECK]
    np.testing.assert_allclose(rec.positions[2, NECK], tracks["collar"][0] / 1000.0)
    assert np.isnan(rec.positions[~v]).all()
    assert (~v).sum() == 4  # left hand at 1, head at 6, left shoulder and torso at 2
    assert not np.any(np.all(rec.positions == 0.0, axis=-1))  # never read as zeros


def test_vicon_neck_invalid_without_shoulder_or_collar(tmp_path: Path) -> None:
    tracks = {o: v for o, v in _vicon_static(11).items() if o != "collar"}
    tracks["right_shoulder"][:] = np.nan
    rec = load_vicon(_write(tmp_path / "T" / "3.csv", _vicon_text(tracks)))
    assert not rec.valid[:, NECK].any() and not rec.valid[:, TORSO].any()
    assert not rec.valid[:, R_SHOULDER].any() and rec.valid[:, L_SHOULDER].all()


def test_vicon_missing_object_column_is_named(tmp_path: Path) -> None:
    tracks = {o: v for o, v in _vicon_static(5).items() if o != "hip"}
    f = _write(tmp_path / "T" / "4.csv", _vicon_text(tracks))
    with pytest.raises(ValueError, match=r"4\.csv.*'hip'"):
        load_vicon(f)


def test_vicon_bad_lines_are_skipped_and_counted(tmp_path: Path) -> None:
    text = _vicon_text(_vicon_static(20)).rstrip("\n").split("\n")
    header, rows = text[:5], text[5:]

    def edit(row: str, col: int, value: str) -> str:
        cells = row.split(",")
        cells[col] = value
        return ",".join(cells)

    rows[4] = edit(rows[4], 5, "abc")  # non-numeric collar TX
    rows[7] = ",".join(rows[7].split(",")[:30])  # truncated row
    rows[9] = edit(rows[9], 11, "inf")  # infinite head TX
    rows.insert(12, rows[11])  # repeated frame number
    rows.append(rows[-1][: len(rows[-1]) // 2])  # cut mid-line at the end of the file
    rec = load_vicon(_write(tmp_path / "T" / "5.csv", "\n".join(header + rows)))
    assert rec.skipped_lines == 5
    assert rec.valid.all()


@pytest.mark.parametrize(
    "text",
    [
        "",
        "\ufeffObjects\n100\n",
        None,  # header only
    ],
)
def test_vicon_empty_or_headerless_raises(tmp_path: Path, text: str | None) -> None:
    if text is None:
        text = "\n".join(_vicon_text(_vicon_static(1)).split("\n")[:5]) + "\n"
    f = _write(tmp_path / "T" / "6.csv", text)
    with pytest.raises(ValueError, match=r"6\.csv"):
        load_vicon(f)


def test_vicon_bad_frame_rate_raises(tmp_path: Path) -> None:
    text = _vicon_text(_vicon_static(3)).replace("\n100\n", "\nfast\n", 1)
    with pytest.raises(ValueError, match="frame rate"):
        load_vicon(_write(tmp_path / "T" / "7.csv", text))


# ---------------------------------------------------------------------------------------------
# Data root and clip index
# ---------------------------------------------------------------------------------------------


def _fake_root(root: Path) -> Path:
    for action in ("waving", "shaking"):
        for user in (1, 2):
            _write(
                root / "buetepage_data4" / action / f"pair_1_rec_0_user_{user}.txt",
                "\n".join(_bp_line(0.033, _BP_BASE) for _ in range(10)),
            )
    _write(
        root / "buetepage_data4" / "waving" / "pair_10_rec_0_user_1.txt", _bp_line(0.03, _BP_BASE)
    )
    _write(root / "buetepage_data4" / "annotation.txt", "w 1 0 29 270 0\n")
    _write(root / "thumm_vicon" / "ObjectInspection" / "3.csv", _vicon_text(_vicon_static(40)))
    _write(root / "thumm_vicon" / "LICENSE", "MIT\n")
    return root


def test_data_root_precedence(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    a = _fake_root(tmp_path / "a")
    b = _fake_root(tmp_path / "b")
    cache = _fake_root(tmp_path / "xdg" / "hri_gym" / "human_motion")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.delenv("HRI_GYM_DATA", raising=False)
    assert ds.default_cache_dir() == cache
    assert data_root() == cache
    monkeypatch.setenv("HRI_GYM_DATA", str(b))
    assert data_root() == b
    assert data_root(a) == a
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert ds.default_cache_dir() == Path.home() / ".cache" / "hri_gym" / "human_motion"


def test_data_root_errors(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("HRI_GYM_DATA", raising=False)
    with pytest.raises(
        FileNotFoundError, match=r"does not exist.*HRI_GYM_DATA.*hri-gym data download"
    ):
        data_root(tmp_path / "nowhere")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "empty_cache"))
    with pytest.raises(FileNotFoundError, match="default user cache"):
        data_root()
    (tmp_path / "junk").mkdir()
    with pytest.raises(FileNotFoundError, match="holds none of"):
        data_root(tmp_path / "junk")
    inner = _fake_root(tmp_path / "r") / "buetepage_data4"
    with pytest.raises(FileNotFoundError, match="parent"):
        data_root(inner)
    empty = tmp_path / "e"
    (empty / "thumm_vicon" / "Task").mkdir(parents=True)
    _write(empty / "thumm_vicon" / "Task" / "notes.txt", "x")
    with pytest.raises(FileNotFoundError, match="no recognisable clip files"):
        list_clips(empty)


def test_list_and_load_clips(tmp_path: Path) -> None:
    root = _fake_root(tmp_path)
    clips = list_clips(root)
    assert clips == [
        "buetepage/shaking/pair_1_rec_0_user_1",
        "buetepage/shaking/pair_1_rec_0_user_2",
        "buetepage/waving/pair_1_rec_0_user_1",
        "buetepage/waving/pair_1_rec_0_user_2",
        "buetepage/waving/pair_10_rec_0_user_1",
        "thumm/ObjectInspection/3",
    ]
    assert list_clips(root, dataset="thumm") == ["thumm/ObjectInspection/3"]
    assert list_clips(root, dataset="buetepage_data4")[0].startswith("buetepage/")
    with pytest.raises(ValueError, match="unknown data set"):
        list_clips(root, dataset="cmu")
    rec = load_clip("thumm/ObjectInspection/3", root)
    assert rec.dataset == "thumm" and rec.n_frames == 12
    assert load_clip("buetepage/waving/pair_1_rec_0_user_2", root).n_frames == 9


def test_unknown_clip_suggests_close_matches(tmp_path: Path) -> None:
    root = _fake_root(tmp_path)
    with pytest.raises(
        UnknownClipError, match=r"did you mean .*'buetepage/waving/pair_1_rec_0_user_1'"
    ):
        load_clip("buetepage/waving/pair_1_rec_0_user_3", root)
    with pytest.raises(KeyError, match="ObjectInspection/3"):
        load_clip("thumm/ObjectInspektion/3", root)
    with pytest.raises(ValueError, match="unknown clip 'cmu/walk'"):
        load_clip("cmu/walk", root)


# ---------------------------------------------------------------------------------------------
# Placement
# ---------------------------------------------------------------------------------------------


def _synthetic_recording(dataset: str, yaw: float = 0.7, n: int = 60) -> Recording:
    """A person facing ``yaw`` (rad) in the recording frame, swaying, torso 0.4 m up."""
    f = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    left = np.cross([0.0, 0.0, 1.0], f)
    up = np.array([0.0, 0.0, 1.0])
    body = np.zeros((N_JOINTS, 3))
    body[TORSO] = 0.0
    body[NECK] = 0.17 * up
    body[HEAD] = 0.38 * up
    body[L_SHOULDER] = 0.17 * up + 0.15 * left
    body[R_SHOULDER] = 0.17 * up - 0.15 * left
    body[L_ELBOW] = -0.08 * up + 0.18 * left
    body[R_ELBOW] = -0.08 * up - 0.18 * left
    body[L_HAND] = -0.1 * up + 0.15 * left + 0.25 * f
    body[R_HAND] = -0.1 * up - 0.15 * left + 0.25 * f
    t = np.arange(n) / 30.0
    origin = np.array([0.5, -2.0, 0.4])
    pos = origin + body[None] + 0.05 * np.sin(2 * math.pi * t)[:, None, None] * left
    valid = np.ones((n, N_JOINTS), dtype=bool)
    valid[10:20, L_HAND] = False
    pos[10:20, L_HAND] = np.nan
    return Recording(f"{dataset}/x/0", pos, valid, 30.0, dataset=dataset)


def _facing(frames: np.ndarray) -> np.ndarray:
    l_r = np.mean(frames[:, L_SHOULDER] - frames[:, R_SHOULDER], axis=0)
    fwd = np.cross(l_r, [0.0, 0.0, 1.0])
    return fwd / np.linalg.norm(fwd)


def test_placement_faces_the_robot_with_torso_at_position() -> None:
    rec = _synthetic_recording("buetepage")
    assert facing_yaw(rec.positions, rec.valid) == pytest.approx(0.7)
    h = RecordedHuman.from_recording(rec)
    np.testing.assert_allclose(_facing(h.frames), [-1.0, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(
        np.median(h.frames[:, TORSO], axis=0), [1.2, 0.0, DEFAULT_TORSO_HEIGHT], atol=1e-9
    )
    # Facing -x, the person's left is z x (-x) = -y: the left shoulder has the smaller y.
    left = np.cross([0.0, 0.0, 1.0], [-1.0, 0.0, 0.0])
    np.testing.assert_allclose(left, [0.0, -1.0, 0.0])
    assert np.all((h.frames[:, L_SHOULDER] - h.frames[:, R_SHOULDER]) @ left > 0.25)
    # The hands are in front of the body (towards the robot).
    assert np.all(h.frames[:, R_HAND, 0] < h.frames[:, TORSO, 0] - 0.2)
    # Shape is preserved (rigid motion): bone lengths unchanged.
    d0 = np.linalg.norm(rec.positions[:, HEAD] - rec.positions[:, L_SHOULDER], axis=-1)
    d1 = np.linalg.norm(h.frames[:, HEAD] - h.frames[:, L_SHOULDER], axis=-1)
    np.testing.assert_allclose(d0, d1, atol=1e-12)


def test_placement_heights_options_and_masks() -> None:
    vic = _synthetic_recording("thumm")
    h = RecordedHuman(vic, position=(0.0, 1.5), torso_height=None)
    # torso_height=None keeps the recorded height; facing defaults to the robot base.
    np.testing.assert_allclose(np.median(h.frames[:, TORSO], axis=0), [0.0, 1.5, 0.4], atol=1e-9)
    # By default the torso stands DEFAULT_TORSO_HEIGHT above the floor, wherever that is.
    h_table = RecordedHuman(vic, position=(0.0, 1.5), floor_z=-0.8)
    assert np.median(h_table.frames[:, TORSO, 2]) == pytest.approx(-0.8 + 1.15)
    np.testing.assert_allclose(_facing(h.frames), [0.0, -1.0, 0.0], atol=1e-9)
    h2 = RecordedHuman(vic, torso_height=1.25, facing=(0.0, 1.0))
    assert np.median(h2.frames[:, TORSO, 2]) == pytest.approx(1.25)
    np.testing.assert_allclose(_facing(h2.frames), [0.0, 1.0, 0.0], atol=1e-9)
    h3 = RecordedHuman(vic, facing=math.pi / 2)
    np.testing.assert_allclose(_facing(h3.frames), [0.0, 1.0, 0.0], atol=1e-9)
    # Masked joints stay masked in observe(), while pose() is complete.
    obs = h.observe(12 / 30.0)
    assert not obs.valid[L_HAND] and obs.valid[R_HAND]
    assert h.pose(12 / 30.0).complete
    assert h.observe(0.0).valid.all()


def test_start_duration_loop() -> None:
    rec = _synthetic_recording("buetepage", n=90)
    h = RecordedHuman(rec, start=1.0, duration=1.0)
    assert h.n_frames == 31 and h.duration == pytest.approx(1.0)
    h_full = RecordedHuman(rec, start=1.0)
    assert h_full.n_frames == 60
    hl = RecordedHuman(rec, loop=True, duration=0.5)
    assert hl.duration is None
    np.testing.assert_allclose(hl.pose(16 / 30.0).positions, hl.pose(0.0).positions)
    with pytest.raises(ValueError, match="start"):
        RecordedHuman(rec, start=5.0)
    with pytest.raises(ValueError, match="duration"):
        RecordedHuman(rec, duration=-1.0)
    with pytest.raises(ValueError, match="facing"):
        RecordedHuman(rec, facing=(0.0, 0.0))


def test_recorded_human_by_clip_name(tmp_path: Path) -> None:
    root = _fake_root(tmp_path)
    h = RecordedHuman("buetepage/waving/pair_1_rec_0_user_1", data_dir=root, position=(1.0, 0.5))
    assert h.clip == "buetepage/waving/pair_1_rec_0_user_1"
    np.testing.assert_allclose(
        np.median(h.frames[:, TORSO], axis=0), [1.0, 0.5, DEFAULT_TORSO_HEIGHT]
    )


# ---------------------------------------------------------------------------------------------
# Download (against a local server)
# ---------------------------------------------------------------------------------------------

_BP_SHA = "70412ac6eb23163a5191443a7fe8ea07349e510f"
_TH_SHA = "4a177d1" + "0" * 33


class _FakeGitHub:
    def __init__(self) -> None:
        self.files: dict[str, bytes] = {
            f"jbutepage/human_robot_interaction_data/{_BP_SHA}/data4/waving/pair_1_rec_0_user_1.txt": b"a"
            * 1000,
            f"jbutepage/human_robot_interaction_data/{_BP_SHA}/data4/annotation.txt": b"w 1 0 29 270 0\n",
            f"jbutepage/human_robot_interaction_data/{_BP_SHA}/data1/pair_0.txt": b"not wanted",
            f"JakobThumm/human-robot-animations/{_TH_SHA}/ObjectInspection/3.csv": b"c" * 5000,
            f"JakobThumm/human-robot-animations/{_TH_SHA}/Hammer%20Task/CHammer%200.csv": b"d" * 10,
            f"JakobThumm/human-robot-animations/{_TH_SHA}/LICENSE": b"MIT",
            f"JakobThumm/human-robot-animations/{_TH_SHA}/ObjectInspection/3.bvh": b"not wanted",
            f"JakobThumm/human-robot-animations/{_TH_SHA}/a/b/deep.csv": b"not wanted",
        }
        self.truncate: set[str] = set()
        self.lie_size: set[str] = set()
        self.requests: list[str] = []

    def tree(self, repo: str, sha: str) -> dict:
        prefix = f"{repo}/{sha}/"
        entries = [{"path": "data4", "type": "tree", "sha": "0" * 40}]
        for key, data in self.files.items():
            if key.startswith(prefix):
                path = key[len(prefix) :].replace("%20", " ")
                size = len(data) + (7 if key in self.lie_size else 0)
                entries.append({"path": path, "type": "blob", "size": size, "sha": "1" * 40})
        return {"sha": sha, "tree": entries, "truncated": False}


@pytest.fixture(autouse=True)
def _no_proxy(monkeypatch: pytest.MonkeyPatch) -> None:
    """The fake servers listen on 127.0.0.1: a machine's proxy must not be asked for them."""
    for name in ("http_proxy", "https_proxy", "all_proxy"):
        monkeypatch.delenv(name, raising=False)
        monkeypatch.delenv(name.upper(), raising=False)
    monkeypatch.setenv("no_proxy", "127.0.0.1,localhost")
    monkeypatch.setenv("NO_PROXY", "127.0.0.1,localhost")


@pytest.fixture
def fake_github() -> Iterator[tuple[_FakeGitHub, str]]:
    gh = _FakeGitHub()

    class Handler(BaseHTTPRequestHandler):
        def log_message(self, *args: object) -> None:
            pass

        def _send(self, body: bytes, length: int | None = None, code: int = 200) -> None:
            self.send_response(code)
            self.send_header("Content-Length", str(len(body) if length is None else length))
            self.end_headers()
            self.wfile.write(body)

        def do_GET(self) -> None:
            gh.requests.append(self.path)
            parts = self.path.split("?")[0].strip("/").split("/")
            if parts[:2] == ["api", "repos"]:
                repo = "/".join(parts[2:4])
                if parts[4] == "commits":
                    sha = {"JakobThumm/human-robot-animations": _TH_SHA}.get(repo)
                    if sha is None or not sha.startswith(parts[5]):
                        self._send(b'{"message": "Not Found"}', code=404)
                        return
                    self._send(json.dumps({"sha": sha}).encode())
                    return
                if parts[4:6] == ["git", "trees"]:
                    self._send(json.dumps(gh.tree(repo, parts[6])).encode())
                    return
            if parts[0] == "raw":
                key = "/".join(parts[1:])
                if key in gh.files:
                    data = gh.files[key]
                    if key in gh.truncate:  # announce the full length, send half, hang up
                        self._send(data[: len(data) // 2], length=len(data))
                        self.close_connection = True
                        return
                    self._send(data)
                    return
            self._send(b"not found", code=404)

    server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    thread = threading.Thread(
        target=server.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True
    )
    thread.start()
    try:
        yield gh, f"http://127.0.0.1:{server.server_address[1]}"
    finally:
        server.shutdown()
        server.server_close()
        thread.join(timeout=5)


def test_download_fetches_selected_files_and_skips_present(
    tmp_path: Path, fake_github: tuple[_FakeGitHub, str]
) -> None:
    gh, base = fake_github
    events: list[str] = []
    kw = {"api_url": f"{base}/api", "raw_url": f"{base}/raw", "timeout": 5.0}
    assert download("all", tmp_path, progress=events.append, **kw) == tmp_path
    rel = sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*") if p.is_file())
    assert rel == [
        "buetepage_data4/annotation.txt",
        "buetepage_data4/waving/pair_1_rec_0_user_1.txt",
        "thumm_vicon/Hammer Task/CHammer 0.csv",
        "thumm_vicon/LICENSE",
        "thumm_vicon/ObjectInspection/3.csv",
    ]
    assert (tmp_path / "thumm_vicon/ObjectInspection/3.csv").read_bytes() == b"c" * 5000
    assert [e.split(" ", 1)[0] for e in events] == [f"[{i}/5]" for i in range(1, 6)]
    assert all("downloaded" in e for e in events)
    assert "thumm_vicon/ObjectInspection/3.csv: downloaded" in events[2]
    # The full Bütepage commit is used as is; Thumm's short one is resolved through the API.
    assert any(
        r.startswith("/api/repos/JakobThumm/human-robot-animations/commits/4a177d1")
        for r in gh.requests
    )
    assert not any("human_robot_interaction_data/commits" in r for r in gh.requests)
    # Second run: everything present, nothing fetched from the raw host.
    gh.requests.clear()
    events.clear()
    download("thumm", tmp_path, progress=events.append, **kw)
    assert len(events) == 3 and all(e.endswith("already present") for e in events)
    assert not any(r.startswith("/raw/") for r in gh.requests)
    assert not list(tmp_path.rglob("*.part"))


def test_download_is_atomic(tmp_path: Path, fake_github: tuple[_FakeGitHub, str]) -> None:
    gh, base = fake_github
    key = f"JakobThumm/human-robot-animations/{_TH_SHA}/ObjectInspection/3.csv"
    gh.truncate.add(key)
    kw = {"api_url": f"{base}/api", "raw_url": f"{base}/raw", "timeout": 5.0}
    with pytest.raises(DataDownloadError, match=r"incomplete|interrupted"):
        download("thumm", tmp_path, **kw)
    target = tmp_path / "thumm_vicon" / "ObjectInspection" / "3.csv"
    assert not target.exists()
    assert not list(tmp_path.rglob("*.part"))
    # A listing size that the server does not deliver is an incomplete file too.
    gh.truncate.clear()
    gh.lie_size.add(key)
    with pytest.raises(DataDownloadError, match="incomplete"):
        download("thumm", tmp_path, **kw)
    assert not target.exists()
    # A file of the wrong size on disk (not what the listing says) is fetched again.
    gh.lie_size.clear()
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_bytes(b"short")
    download("thumm", tmp_path, **kw)
    assert target.read_bytes() == b"c" * 5000


def test_download_offline_error(tmp_path: Path) -> None:
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    url = f"http://127.0.0.1:{port}"
    with pytest.raises(DataDownloadError, match=r"could not reach.*offline"):
        download("thumm", tmp_path, api_url=url, raw_url=url, timeout=2.0)
    with pytest.raises(ValueError, match="unknown data set"):
        download("cmu", tmp_path, api_url=url, raw_url=url)
    assert not list(tmp_path.iterdir())


def test_download_default_dest_is_user_cache(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, fake_github: tuple[_FakeGitHub, str]
) -> None:
    _, base = fake_github
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.delenv("HRI_GYM_DATA", raising=False)
    root = download("buetepage", api_url=f"{base}/api", raw_url=f"{base}/raw", timeout=5.0)
    assert data_root() == root == tmp_path / "cache" / "hri_gym" / "human_motion"
    assert (data_root() / "buetepage_data4" / "annotation.txt").is_file()


# ---------------------------------------------------------------------------------------------
# The real data (HRI_GYM_DATA; CI points it at ../shared/data/human_motion)
# ---------------------------------------------------------------------------------------------

_REAL = os.environ.get("HRI_GYM_DATA")
needs_data = pytest.mark.skipif(
    not _REAL or not Path(_REAL).is_dir(),
    reason="real human-motion data absent: set HRI_GYM_DATA to a folder with buetepage_data4/ and thumm_vicon/",
)


@pytest.fixture(scope="module")
def real_clips() -> dict[str, Recording]:
    return {name: load_clip(name) for name in list_clips()}


def _fwd(p: np.ndarray) -> np.ndarray:
    f = np.cross(p[:, L_SHOULDER] - p[:, R_SHOULDER], [0.0, 0.0, 1.0])
    f[:, 2] = 0.0
    return f / np.linalg.norm(f, axis=-1, keepdims=True)


@needs_data
def test_real_every_clip_loads(real_clips: dict[str, Recording]) -> None:
    by = {d: [r for r in real_clips.values() if r.dataset == d] for d in ("buetepage", "thumm")}
    assert len(by["buetepage"]) == 72 and len(by["thumm"]) == 57
    for d, recs in by.items():
        frames = sum(r.n_frames for r in recs)
        masked = sum(int((~r.valid).sum()) for r in recs) / sum(r.valid.size for r in recs)
        skipped = sum(r.skipped_lines for r in recs)
        print(
            f"{d}: {len(recs)} clips, {frames} frames at 30 Hz, {skipped} skipped lines, {masked:.2%} masked"
        )
        assert all(r.rate_hz == 30.0 and r.n_frames > 30 for r in recs)
    assert 18000 < sum(r.n_frames for r in by["buetepage"]) < 21000
    assert all(r.valid.all() for r in by["buetepage"])


@needs_data
def test_real_truncated_shaking_files(real_clips: dict[str, Recording]) -> None:
    for user in (1, 2):
        rec = real_clips[f"buetepage/shaking/pair_0_rec_1_user_{user}"]
        print(f"{rec.name}: {rec.skipped_lines} skipped line(s), {rec.n_frames} frames")
        assert rec.skipped_lines == 1 and 40 <= rec.n_frames <= 50
    assert sum(r.skipped_lines for r in real_clips.values()) == 2


@needs_data
def test_real_bone_lengths_plausible(real_clips: dict[str, Recording]) -> None:
    # Per-clip medians within broad human ranges; per-data-set medians near SOURCE.md's values.
    bones = {
        "shoulder_width": [(L_SHOULDER, R_SHOULDER)],
        "upper_arm": [(L_SHOULDER, L_ELBOW), (R_SHOULDER, R_ELBOW)],
        "forearm": [(L_ELBOW, L_HAND), (R_ELBOW, R_HAND)],
        "neck_head": [(NECK, HEAD)],
        "torso_neck": [(TORSO, NECK)],
    }
    broad = {
        "shoulder_width": (0.2, 0.45),
        "upper_arm": (0.1, 0.4),
        "forearm": (0.15, 0.4),
        "neck_head": (0.1, 0.5),  # the Vicon head tracker sits on top of the head
        "torso_neck": (0.03, 0.3),
    }
    per: dict[tuple[str, str], list[float]] = {}
    for rec in real_clips.values():
        p = rec.positions
        for bone, pairs in bones.items():
            for a, b in pairs:
                m = float(np.nanmedian(np.linalg.norm(p[:, a] - p[:, b], axis=-1)))
                lo, hi = broad[bone]
                assert lo <= m <= hi, (rec.name, bone, m)
                per.setdefault((rec.dataset, bone), []).append(m)
        # z is up: the head is above the torso.
        assert np.nanmedian(p[:, HEAD, 2] - p[:, TORSO, 2]) > 0.2, rec.name
    typical = {
        ("buetepage", "shoulder_width"): 0.30,
        ("buetepage", "upper_arm"): 0.25,
        ("buetepage", "forearm"): 0.295,
        ("buetepage", "torso_neck"): 0.17,
        ("buetepage", "neck_head"): 0.21,
        ("thumm", "shoulder_width"): 0.28,
    }
    for key, value in typical.items():
        assert np.median(per[key]) == pytest.approx(value, abs=0.03), key


@needs_data
def test_real_buetepage_handedness(real_clips: dict[str, Recording]) -> None:
    # Partners face each other (with left = z x forward), and shake with their right hands.
    for name, r1 in real_clips.items():
        if not name.endswith("_user_1"):
            continue
        r2 = real_clips[name[:-1] + "2"]
        n = min(r1.n_frames, r2.n_frames)
        a, b = r1.positions[:n], r2.positions[:n]
        to = b[:, TORSO] - a[:, TORSO]
        to[:, 2] = 0.0
        to /= np.linalg.norm(to, axis=-1, keepdims=True)
        assert np.median(np.sum(_fwd(a) * to, axis=-1)) > 0.8, name
        assert np.median(np.sum(_fwd(b) * -to, axis=-1)) > 0.8, name
        if "/shaking/" in name and "pair_0_rec_1" not in name:  # that one is cut before the shake
            rr = np.linalg.norm(a[:, R_HAND] - b[:, R_HAND], axis=-1).min()
            ll = np.linalg.norm(a[:, L_HAND] - b[:, L_HAND], axis=-1).min()
            assert rr < 0.15 and rr < ll, name


@needs_data
def test_real_forearms_point_forward(real_clips: dict[str, Recording]) -> None:
    # Elbows do not bend backwards: with the labels as given, the hands lie in front of the
    # elbows (along the facing direction from the shoulders) in most frames of every clip.
    fractions = {}
    for rec in real_clips.values():
        p = rec.positions
        f = _fwd(p)
        for side, e, h in (("left", L_ELBOW, L_HAND), ("right", R_ELBOW, R_HAND)):
            ahead = np.sum((p[:, h] - p[:, e]) * f, axis=-1)
            ok = np.isfinite(ahead)
            fractions[rec.name, side] = float(np.mean(ahead[ok] > 0))
    frac = np.array(list(fractions.values()))
    print(f"hands ahead of elbows: mean {frac.mean():.1%}, min {frac.min():.1%}")
    assert frac.mean() > 0.9
    assert np.mean(frac > 0.5) > 0.95  # with left/right swapped these would all be < 0.5


@needs_data
def test_real_placement(real_clips: dict[str, Recording]) -> None:
    for name, rec in real_clips.items():
        h = RecordedHuman.from_recording(rec)
        ok = h.valid[:, L_SHOULDER] & h.valid[:, R_SHOULDER]
        # The mean shoulder line makes the person face -x ...
        np.testing.assert_allclose(_facing(h.frames[ok]), [-1.0, 0.0, 0.0], atol=1e-9)
        # ... and most frames do (people turn a little while they work).
        assert np.median(_fwd(h.frames[ok])[:, 0]) < -0.8, name
        torso = np.median(h.frames[h.valid[:, TORSO], TORSO], axis=0)
        np.testing.assert_allclose(torso[:2], [1.2, 0.0], atol=1e-9)
        if rec.dataset == "buetepage":
            assert torso[2] == pytest.approx(DEFAULT_TORSO_HEIGHT)
        # The left shoulder is on the person's left: -y for a person facing -x.
        assert np.median(h.frames[ok, L_SHOULDER, 1] - h.frames[ok, R_SHOULDER, 1]) < -0.2, name
    for name in ("buetepage/waving/pair_1_rec_0_user_1", "thumm/HumanRobotHandover/1"):
        h = RecordedHuman.from_recording(real_clips[name])
        # The hands are on the robot's side of the shoulders.
        hands_x = h.frames[:, (L_HAND, R_HAND), 0].mean(axis=1)
        assert np.median(hands_x - h.frames[:, NECK, 0]) < 0, name
