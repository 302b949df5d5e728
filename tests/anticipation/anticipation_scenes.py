"""Hand-placed states of the thesis scene for the sampler and rollout tests."""

from __future__ import annotations

import numpy as np

from hara.anticipation.state import SceneState
from hara.geometry import axis_angle_quaternions
from hara.scene import default_scene

TABLE_TOP_Z = 0.75
IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])
#: Lying on its side: local z along world x.
ON_SIDE = axis_angle_quaternions(np.array([0.0, 1.0, 0.0]), np.pi / 2)


def _pose(x: float, y: float, z: float, q: np.ndarray = IDENTITY) -> np.ndarray:
    return np.concatenate([[x, y, z], q])


def thesis_state(*, right_hand_at: str | None = None, left_hand_at: str | None = None, lid_deg: float = 0.0,
                 hand_motion: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> SceneState:
    """The thesis scene on two tables; a hand touching the named object, or resting far from all.

    ``hand_motion`` is how far the hands (and any object they touch) moved in the last 250 ms.
    """
    scene = default_scene()
    sizes = {o.name: np.array(o.size) for o in scene.objects}

    def resting(name: str, x: float, y: float, q: np.ndarray = IDENTITY, support_z: float = TABLE_TOP_Z) -> np.ndarray:
        from hara.anticipation.samplers import rest_height

        return _pose(x, y, support_z + float(rest_height(q, sizes[name])), q)

    base = resting("openable_base", 0.25, 0.25)
    poses = {
        "table": _pose(0.5, 0.0, TABLE_TOP_Z - 0.01),
        "bigtable": _pose(0.5, 1.4, TABLE_TOP_Z - 0.01),
        "cup": resting("cup", 0.45, -0.05),
        "bowl": resting("bowl", 0.65, 0.2),
        "scrubber": resting("scrubber", 0.35, -0.3, ON_SIDE),
        "box": resting("box", 0.75, -0.25),
        "bigbox": resting("bigbox", 0.5, 1.4),
        "openable_base": base,
    }
    lid = scene.object("openable_lid")
    assert lid.lid is not None
    closed = _pose(base[0], base[1], base[2] + sizes["openable_base"][2] / 2 + lid.size[2] / 2)
    hinge = np.asarray(lid.lid.hinge_point)
    rotation = axis_angle_quaternions(np.asarray(lid.lid.hinge_axis), np.radians(lid_deg))
    from hara.geometry import compose_poses, rotate_vectors

    poses["openable_lid"] = compose_poses(closed, np.concatenate([hinge - rotate_vectors(rotation, hinge), rotation]))
    objects = np.array([poses[o.name] for o in scene.objects])
    joints = np.array([_pose(-0.1, 0.0, 1.0 + 0.03 * i) for i in range(len(scene.skeleton.joints))])
    head = scene.skeleton.index("Head")
    joints[head] = _pose(-0.1, 0.0, 1.65)
    far = {"LHand": _pose(-0.2, 0.3, 1.0), "RHand": _pose(-0.2, -0.3, 1.0)}
    for joint, at in (("RHand", right_hand_at), ("LHand", left_hand_at)):
        index = scene.skeleton.index(joint)
        assert index is not None
        if at is None:
            joints[index] = far[joint]
        else:
            target = objects[scene.index(at)]
            joints[index] = _pose(target[0] - sizes[at][0] / 2 - 0.03, target[1], target[2])
    objects_before, joints_before = objects.copy(), joints.copy()
    motion = np.asarray(hand_motion)
    for joint, at in (("RHand", right_hand_at), ("LHand", left_hand_at)):
        index = scene.skeleton.index(joint)
        joints_before[index, :3] -= motion
        if at is not None:
            objects_before[scene.index(at), :3] -= motion
    hands = tuple(i for i in (scene.skeleton.index("LHand"), scene.skeleton.index("RHand")) if i is not None)
    return SceneState(scene=scene, time_s=10.0, objects=objects, joints=joints, objects_before=objects_before,
                      joints_before=joints_before, hands=hands, head=head)
