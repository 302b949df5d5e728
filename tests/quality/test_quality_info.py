"""`hara info` reports teleports, frozen poses and id swaps, and the plausible tracked share."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from test_quality import RATE_HZ, smooth_recording

from hara.info import format_info, recording_info
from hara.recording_file import write_recording
from hara_testing import run_cli


def damaged_recording():
    rec = smooth_recording()
    poses = rec.object_poses.copy()
    poses[100, 0, :3] += [0.0, 0.0, 2.0]  # cup: a one-frame glitch (2 jumps)
    poses[200:320, 1] = poses[200, 1]  # bowl: frozen for 1 s (119 repeats)
    box, bigbox = rec.scene.index("box"), rec.scene.index("bigbox")
    poses[400:, [box, bigbox]] = poses[400:, [bigbox, box]]  # box and bigbox swap for good
    joints = rec.joint_poses.copy()
    joints[700:, 0, :3] += [0.0, 0.5, 0.0]  # the hand jumps 0.5 m
    return dataclasses.replace(rec, object_poses=poses, joint_poses=joints)


def test_info_json_has_a_quality_key_per_body(tmp_path, capsys):
    path = tmp_path / "damaged.h5"
    write_recording(path, damaged_recording())
    status, out, err = run_cli(capsys, "info", path, "--json")
    assert status == 0, err
    report = json.loads(out)
    cup, bowl = report["objects"]["cup"], report["objects"]["bowl"]
    assert cup["tracked_fraction"] == pytest.approx(1.0)
    assert cup["tracked_plausible_fraction"] == pytest.approx(1 - 1 / 1200)
    assert cup["quality"]["teleports"]["count"] == 2
    assert cup["quality"]["teleports"]["worst_speed_m_s"] == pytest.approx(2.0 * RATE_HZ, rel=0.01)
    assert cup["quality"]["frozen"] == {"count": 0, "total_s": 0.0}
    assert bowl["quality"]["frozen"] == {"count": 1, "total_s": pytest.approx(119 / RATE_HZ)}
    # the held pose falls 10 cm behind the drifting bowl: coming back is a jump (12 m/s) too
    assert bowl["quality"]["teleports"]["count"] == 1
    assert bowl["tracked_plausible_fraction"] == pytest.approx(1 - 120 / 1200)
    assert report["objects"]["box"]["quality"]["id_swaps"] == {"count": 1, "with": ["bigbox"]}
    assert report["objects"]["bigbox"]["quality"]["id_swaps"] == {"count": 1, "with": ["box"]}
    hand = report["joints"]["RHand"]
    assert hand["quality"]["teleports"]["count"] == 1 and hand["quality"]["id_swaps"]["count"] == 0
    assert set(hand) == {"tracked_fraction", "tracked_plausible_fraction", "quality"}
    assert set(hand["quality"]) == {"teleports", "frozen", "id_swaps"}


def test_info_tables_show_raw_and_plausible_and_the_problems():
    text = format_info(recording_info(damaged_recording()), title="damaged")
    rows = {line.split()[0]: line for line in text.splitlines() if line.startswith("    ")}
    assert "raw" in text and "plausible" in text and "jumps faster than 10 m/s" in text
    assert rows["cup"].split()[1:5] == ["100.0", "%", f"{100 * (1 - 1 / 1200):.1f}", "%"]
    assert "2 jumps (worst 240 m/s)" in rows["cup"]
    assert "1 frozen (1.0 s)" in rows["bowl"] and f"{100 * (1 - 120 / 1200):.1f} %" in rows["bowl"]
    assert "1 id swaps with bigbox" in rows["box"]
    assert "1 jumps (worst 60 m/s)" in rows["RHand"]  # a joint with problems gets its own row


def test_plausible_share_also_counts_gaps_as_untracked():
    rec = smooth_recording()
    keep = np.ones(len(rec), dtype=bool)
    keep[600:720] = False  # 1 s without frames
    rec = dataclasses.replace(rec, times_s=rec.times_s[keep], object_poses=rec.object_poses[keep],
                              joint_poses=rec.joint_poses[keep])
    poses = rec.object_poses.copy()
    poses[100:160, 0] = poses[100, 0]  # 59 repeats of 1080 frames
    info = recording_info(dataclasses.replace(rec, object_poses=poses))
    covered = 1 - info.gap_total_s / info.duration_s
    assert info.gap_count == 1
    assert info.objects["cup"] == pytest.approx(covered)
    assert info.plausible_fraction("cup") == pytest.approx(covered * (1 - 59 / 1080))
    assert info.to_json()["objects"]["cup"]["tracked_plausible_fraction"] == pytest.approx(
        covered * (1 - 59 / 1080))


def test_info_says_which_joints_are_rigid_body_stand_ins(tmp_path, capsys):
    rec = smooth_recording()
    skeleton = dataclasses.replace(rec.scene.skeleton, rigid_bodies={rec.scene.skeleton.joints[0]: 21})
    path = tmp_path / "stand_ins.h5"
    write_recording(path, dataclasses.replace(rec, scene=dataclasses.replace(rec.scene, skeleton=skeleton)))
    joint = rec.scene.skeleton.joints[0]
    status, out, err = run_cli(capsys, "info", path)
    assert status == 0, err
    assert f"  stand-ins       {joint} is rigid body 21" in out.splitlines()
    status, out, err = run_cli(capsys, "info", path, "--json")
    assert json.loads(out)["stand_ins"] == {joint: 21}
    assert "stand-ins" not in format_info(recording_info(rec), title="t")  # a scene without them says nothing


def test_info_names_stretches_without_frames_frame_gaps():
    rec = smooth_recording()
    keep = np.r_[0:300, 500:len(rec)]  # 200 frames gone: one stretch without frames
    gappy = dataclasses.replace(rec, times_s=rec.times_s[keep], object_poses=rec.object_poses[keep],
                                joint_poses=rec.joint_poses[keep])
    report = recording_info(gappy).to_json()
    assert "gaps" not in report
    assert report["frame_gaps"]["count"] == 1
    assert report["frame_gaps"]["longest_s"] == pytest.approx(200 / RATE_HZ, abs=0.02)
    assert "  frame gaps      1 without frames" in format_info(recording_info(gappy), title="t")
