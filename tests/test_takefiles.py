import numpy as np
import pytest

from golem_addon.body import kinematics as kin
from golem_addon.body.skeleton import JOINTS, N_JOINTS, skeleton_for_height
from golem_addon.errors import TakeError
from golem_addon.takefiles import (
    JOINTS_HEADER,
    POSITIONS_HEADER,
    read_joints,
    read_positions,
    write_joints,
    write_positions,
)
from golem_addon.tracking.types import N_PARTS, BodyPoints, PartState, Pose


def bodies(n):
    rng = np.random.default_rng(3)
    out = []
    for i in range(n):
        b = BodyPoints(index=50 + i, timestamp=i / 30, positions=rng.normal(size=(N_PARTS, 3)),
                       states=np.zeros(N_PARTS, dtype=np.int8))
        b.states[1] = PartState.PREDICTED
        if i == 1:
            b.states[2] = PartState.LOST
            b.positions[2] = np.nan
        out.append(b)
    return out


def test_positions_round_trip(tmp_path):
    bs = bodies(3)
    path = write_positions(tmp_path / "sub" / "positions.csv", bs)
    lines = path.read_text().splitlines()
    assert lines[0] == ",".join(POSITIONS_HEADER) and len(lines) == 1 + 3 * N_PARTS
    assert lines[1 + N_PARTS + 2] == "51,r_hand,,,,lost"
    frames, pos, states = read_positions(path)
    assert frames.tolist() == [50, 51, 52]
    expect = np.array([b.positions for b in bs])
    np.testing.assert_allclose(pos, expect, atol=1e-5)  # NaN where lost, on both sides
    assert states[1, 2] == PartState.LOST and states[0, 1] == PartState.PREDICTED


def test_joints_round_trip(tmp_path):
    s = skeleton_for_height(1.7)
    rot = kin.identity(N_JOINTS)
    rot[0] = kin.from_axis_angle([0, 0, 1], 0.5)
    poses = [Pose(i, 0.0, s.rest[0] + [0.1 * i, 0, 0], rot,
                  kin.forward_kinematics(s, s.rest[0] + [0.1 * i, 0, 0], rot)) for i in range(4)]
    path = write_joints(tmp_path / "joints.csv", poses, frames=[10, 11, 12, 13])
    rows = path.read_text().splitlines()
    assert rows[0] == ",".join(JOINTS_HEADER) and len(rows) == 1 + 4 * len(JOINTS)
    assert [r.split(",")[1] for r in rows[1:len(JOINTS) + 1]] == list(JOINTS)
    frames, joints = read_joints(path)
    assert frames.tolist() == [10, 11, 12, 13]
    np.testing.assert_allclose(joints, [p.joints for p in poses], atol=1e-6)


def test_bad_files_are_take_errors(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    with pytest.raises(TakeError, match="cannot write the positions CSV"):
        write_positions(blocker / "positions.csv", bodies(1))
    with pytest.raises(TakeError, match="is not a joints CSV"):
        read_joints(blocker)
    bad = tmp_path / "bad.csv"
    bad.write_text(",".join(POSITIONS_HEADER) + "\n3,elbow,0,0,0,tracked\n")
    with pytest.raises(TakeError, match="line 2 of the positions CSV"):
        read_positions(bad)
    with pytest.raises(TakeError, match="cannot read the joints CSV"):
        read_joints(tmp_path / "missing.csv")
