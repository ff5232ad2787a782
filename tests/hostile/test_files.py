"""Broken and hostile recorded files: bounded memory, clear errors naming the file and the line,
and every skipped line reported in a warning."""

import time
import tracemalloc
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import hri_gym  # noqa: F401  (registers the envs)
from hri_gym.humans.datasets import load_buetepage, load_vicon
from hri_gym.humans.live.recording import (
    SkeletonStreamHuman,
    SkeletonStreamWriter,
    load_skeleton_stream,
)
from hri_gym.humans.skeleton import N_JOINTS
from hri_gym.humans.timeline import MAX_GAP_S, SkippedLinesWarning

PERSON = np.array([
    [1.2, 0.0, 0.35], [1.2, 0.0, 0.60], [1.2, 0.0, 0.82], [1.2, -0.16, 0.60], [1.2, 0.16, 0.60],
    [1.2, -0.18, 0.34], [1.2, 0.18, 0.34], [1.2, -0.19, 0.06], [1.2, 0.19, 0.06],
])


def stream_file(path: Path, n: int = 90) -> list[str]:
    """A normal 30 Hz skeleton stream of ``n`` frames; returns its lines."""
    with SkeletonStreamWriter(path) as w:
        for k in range(n):
            w.write(k / 30, PERSON + np.array([0.001 * k, 0, 0]), np.ones(N_JOINTS, bool))
    return path.read_text().splitlines(keepends=True)


def with_time(line: str, t: str) -> str:
    return t + line[line.index(","):]


@pytest.mark.parametrize("last_time", ["1e5", "1e7"])
def test_a_huge_last_timestamp_is_a_clear_error_fast_and_small(tmp_path, last_time):
    path = tmp_path / "person.skeleton.csv"
    lines = stream_file(path)
    lines[-1] = with_time(lines[-1], last_time)
    path.write_text("".join(lines))
    n_lines = len(lines)
    with pytest.raises(ValueError):  # once untimed: the first env build imports and compiles
        gym.make("hri_gym/StaticTarget-v0", human=str(path))
    tracemalloc.start()
    start = time.perf_counter()
    try:
        with pytest.raises(ValueError, match=rf"person\.skeleton\.csv, line {n_lines}: .* more than the"):
            gym.make("hri_gym/StaticTarget-v0", human=str(path))
        elapsed = time.perf_counter() - start
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert elapsed < 5.0, f"{elapsed:.1f} s to refuse the file"
    assert peak < 300e6, f"{peak / 1e6:.0f} MB allocated before refusing the file"


def test_a_gap_of_a_few_seconds_is_kept(tmp_path):
    path = tmp_path / "pause.skeleton.csv"
    lines = stream_file(path, 30)
    lines[-1] = with_time(lines[-1], f"{29 / 30 + MAX_GAP_S - 1:.6f}")
    path.write_text("".join(lines))
    stream = load_skeleton_stream(path)
    assert stream.n_frames == 30 and stream.skipped_lines == 0


@pytest.mark.parametrize("rate", ["1e7", "0.01", "nan", "fast"])
def test_a_header_rate_out_of_bounds_is_a_clear_error(tmp_path, rate):
    path = tmp_path / "r.skeleton.csv"
    lines = stream_file(path, 10)
    assert "rate_hz: 30" in lines[1]
    lines[1] = lines[1].replace("rate_hz: 30", f"rate_hz: {rate}")
    path.write_text("".join(lines))
    with pytest.raises(ValueError, match=r"r\.skeleton\.csv, line 2 .*rate_hz.*outside 1-1000 Hz"):
        load_skeleton_stream(path)


def test_rates_asked_of_a_stream_are_checked_before_allocating(tmp_path):
    path = tmp_path / "s.skeleton.csv"
    stream_file(path, 10)
    stream = load_skeleton_stream(path)
    for rate in (1e7, 0.0, -30.0, float("inf")):
        with pytest.raises(ValueError, match="outside 1-1000 Hz"):
            stream.resample(rate)
        with pytest.raises(ValueError, match="outside 1-1000 Hz"):
            SkeletonStreamHuman(stream, rate_hz=rate)
    with pytest.raises(ValueError, match="outside 1-1000 Hz"):
        SkeletonStreamWriter(tmp_path / "w.skeleton.csv", rate_hz=1e7)


def test_out_of_order_and_duplicated_lines_are_reported_with_line_numbers(tmp_path):
    path = tmp_path / "shuffled.skeleton.csv"
    lines = stream_file(path, 60)
    header, body = lines[:3], lines[3:]
    body = body[:20] + body[10:20] + body[20:]  # 10 lines repeated: times go back
    path.write_text("".join(header + body))
    with pytest.warns(SkippedLinesWarning) as record:
        stream = load_skeleton_stream(path)
    assert stream.n_frames == 60 and stream.skipped_lines == 10
    message = str(record[0].message)
    assert "shuffled.skeleton.csv: skipped 10 of 70 data lines" in message
    assert "line 24: time 0.333333 s is not after the last frame's 0.633333 s" in message
    assert "line 28" in message and "..." in message


def test_a_field_cut_short_is_not_read_as_a_shorter_number(tmp_path):
    path = tmp_path / "cut.skeleton.csv"
    lines = stream_file(path, 30)
    lines[-1] = lines[-1].rstrip("\n")[:-2]  # the crash cut the last number: 0.06000 -> 0.060
    path.write_text("".join(lines))
    with pytest.warns(SkippedLinesWarning, match=r"line 33: cut short \(no line end\)"):
        stream = load_skeleton_stream(path)
    assert stream.n_frames == 29 and stream.skipped_lines == 1


@pytest.mark.parametrize(("flag", "why"), [("yes", "covered must be 0 or 1, not 'yes'"),
                                            ("true", "covered must be 0 or 1"), ("", "covered must be 0 or 1")])
def test_a_covered_flag_other_than_0_or_1_is_reported_not_read_as_uncovered(tmp_path, flag, why):
    path = tmp_path / "c.skeleton.csv"
    lines = stream_file(path, 30)
    cells = lines[10].split(",")
    cells[1] = flag
    lines[10] = ",".join(cells)
    path.write_text("".join(lines))
    with pytest.warns(SkippedLinesWarning, match=rf"line 11: {why}"):
        stream = load_skeleton_stream(path)
    assert stream.n_frames == 29 and stream.skipped_lines == 1


def _bp_line(dt: float, value: float = 100.0) -> str:
    return " ".join([f"{dt}", "8", *[f"{value + i}" for i in range(24)]])


def test_buetepage_huge_dt_is_a_clear_error(tmp_path):
    path = tmp_path / "waving" / "pair_0_rec_0_user_1.txt"
    path.parent.mkdir()
    lines = [_bp_line(0.033) for _ in range(40)] + [_bp_line(1e5)]
    path.write_text("\n".join(lines) + "\n")
    tracemalloc.start()
    try:
        with pytest.raises(ValueError, match=r"pair_0_rec_0_user_1\.txt, line 41: .*100000 s after"):
            load_buetepage(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 50e6
    with pytest.raises(ValueError, match="outside 1-1000 Hz"):
        load_buetepage(path, rate_hz=1e7)


def test_buetepage_skipped_lines_are_warned_with_line_numbers(tmp_path):
    path = tmp_path / "waving" / "pair_0_rec_0_user_2.txt"
    path.parent.mkdir()
    lines = [_bp_line(0.033) for _ in range(10)]
    lines[3] = "0.033 8 1 2 3"
    path.write_text("\n".join(lines) + "\n")
    with pytest.warns(SkippedLinesWarning, match=r"skipped 1 of 10 data lines \(line 4: 5 numbers, not 26\)"):
        rec = load_buetepage(path)
    assert rec.skipped_lines == 1


def _vicon(rate: str, frames: list[int]) -> str:
    objects = ["head", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
               "left_hand", "right_hand", "hip"]
    names = ["", ""] + [x for o in objects for x in (f"Global Angle {o}:{o}", "", "", "", "", "")]
    cols = ["Frame", "Sub Frame"] + ["RX", "RY", "RZ", "TX", "TY", "TZ"] * len(objects)
    units = ["", ""] + ["rad"] * 3 * len(objects) + ["mm"] * 3 * len(objects)
    rows = [",".join([str(f), "0"] + ["0", "0", "0", "100", "200", "1000"] * len(objects)) for f in frames]
    return "\n".join(["Objects", rate, ",".join(names), ",".join(cols), ",".join(units[: len(cols)]), *rows]) + "\n"


def test_vicon_rate_and_gaps_are_checked(tmp_path):
    folder = tmp_path / "Task"
    folder.mkdir()
    ok = folder / "0.csv"
    ok.write_text(_vicon("100", list(range(1, 50))))
    assert load_vicon(ok).n_frames > 10
    fast = folder / "1.csv"
    fast.write_text(_vicon("1e7", list(range(1, 50))))
    with pytest.raises(ValueError, match=r"1\.csv, line 2.*outside 1-1000 Hz"):
        load_vicon(fast)
    gap = folder / "2.csv"
    gap.write_text(_vicon("100", [*range(1, 50), 10_000_000]))
    with pytest.raises(ValueError, match=r"2\.csv, line 55: the frame comes 99999.5 s after the one on line 54"):
        load_vicon(gap)
    back = folder / "3.csv"
    back.write_text(_vicon("100", [*range(1, 50), 20, 50]))
    with pytest.warns(SkippedLinesWarning, match=r"3\.csv: skipped 1 of 51 data lines \(line 55: frame number 20 is not after"):
        assert load_vicon(back).skipped_lines == 1
