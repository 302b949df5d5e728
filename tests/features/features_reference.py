"""Slow, obviously correct references for every feature: one frame, one object, one pair at a time.

Nothing here imports the code it checks (``hara.features``); rotations come from scipy, and
every formula is written out for a single box in plain numpy. Tests compare the fast,
vectorized features against these on random scenes and poses, missing data included.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from scipy.spatial.transform import Rotation

from hara.recording import Recording
from hara.scene import PROPERTIES

LAGS = (0.25, 0.5, 1.0)
CORNER_SIGNS = list(itertools.product((-1.0, 1.0), repeat=3))
NAN = float("nan")


# --- one frame, one box ----------------------------------------------------------------


def matrix(quaternion):
    """Rotation matrix of a quaternion (x, y, z, w), or None when it is not finite or zero."""
    q = np.asarray(quaternion, dtype=float)
    if not np.all(np.isfinite(q)) or np.linalg.norm(q) == 0:
        return None
    return Rotation.from_quat(q).as_matrix()


def box(pose, size):
    """(centre, rotation, half extents) of a box, or None when its pose is missing."""
    pose = np.asarray(pose, dtype=float)
    rot = matrix(pose[3:])
    if rot is None or not np.all(np.isfinite(pose[:3])):
        return None
    return pose[:3], rot, 0.5 * np.asarray(size, dtype=float)


def local_point(b, point):
    centre, rot, _ = b
    return rot.T @ (np.asarray(point, dtype=float) - centre)


def point_box_distance(b, point):
    if b is None or not np.all(np.isfinite(point)):
        return NAN
    p = local_point(b, point)
    excess = [max(abs(p[i]) - b[2][i], 0.0) for i in range(3)]
    return math.sqrt(sum(e * e for e in excess))


def corners(b):
    centre, rot, half = b
    return [centre + rot @ (np.array(s) * half) for s in CORNER_SIGNS]


def angle_between(u, v):
    return math.atan2(np.linalg.norm(np.cross(u, v)), float(np.dot(u, v)))


def tilt(b):
    return NAN if b is None else angle_between(b[1][:, 2], np.array([0.0, 0.0, 1.0]))


def ray_box(b, origin, far_point):
    """(distance, entry) between the ray from origin through far_point and the box.

    Distance: NaN when the box lies wholly behind the origin; otherwise the minimum over
    every piece of the piecewise quadratic f(t) = sum_i max(|o_i + t d_i| - h_i, 0)^2,
    t >= 0, each piece minimized exactly. Entry: where a ray that meets the box enters it
    (slab method), +inf for a ray that misses.
    """
    if b is None or not (np.all(np.isfinite(origin)) and np.all(np.isfinite(far_point))):
        return NAN, math.inf
    _, rot, half = b
    o = local_point(b, origin)
    d = rot.T @ (np.asarray(far_point, dtype=float) - np.asarray(origin, dtype=float))
    length = np.linalg.norm(d)
    if length > 0:
        d = d / length
    if all(float(np.dot(c, d)) < 0 for c in (np.array(s) * half - o for s in CORNER_SIGNS)):
        return NAN, math.inf
    # Slab test.
    t_enter, t_leave, inside = -math.inf, math.inf, True
    for i in range(3):
        if d[i] == 0.0:
            inside = inside and abs(o[i]) <= half[i]
        else:
            a, c = (-half[i] - o[i]) / d[i], (half[i] - o[i]) / d[i]
            t_enter, t_leave = max(t_enter, min(a, c)), min(t_leave, max(a, c))
    if inside and t_enter <= t_leave and t_leave >= 0:
        return 0.0, max(t_enter, 0.0)

    def f(t):
        return sum(max(abs(o[i] + t * d[i]) - half[i], 0.0) ** 2 for i in range(3))

    knots = sorted({0.0} | {t for i in range(3) if d[i] != 0.0
                            for t in ((half[i] - o[i]) / d[i], (-half[i] - o[i]) / d[i]) if t > 0})
    pieces = list(zip(knots, knots[1:] + [knots[-1] + 1e6], strict=True))
    best = f(0.0)
    for lo, hi in pieces:
        mid = 0.5 * (lo + hi)
        # On this piece, axis i contributes (o_i + t d_i - sign_i h_i)^2 when outside.
        num, den = 0.0, 0.0
        for i in range(3):
            p = o[i] + mid * d[i]
            if abs(p) > half[i]:
                shift = o[i] - math.copysign(half[i], p)
                num -= shift * d[i]
                den += d[i] * d[i]
        t_star = min(max(num / den, lo), hi) if den > 0 else lo
        best = min(best, f(lo), f(hi), f(t_star))
    return math.sqrt(best), math.inf


def gaze_in_plane(b, origin, far_point):
    if b is None or not (np.all(np.isfinite(origin)) and np.all(np.isfinite(far_point))):
        return [NAN, NAN]
    _, rot, half = b
    o = local_point(b, origin)
    d = rot.T @ (np.asarray(far_point, dtype=float) - np.asarray(origin, dtype=float))
    if np.linalg.norm(d) > 0:
        d = d / np.linalg.norm(d)
    if abs(d[2]) < 1e-12:
        return [NAN, NAN]
    t = (half[2] - o[2]) / d[2]
    if t < 0:
        return [NAN, NAN]
    return list(o[:2] + t * d[:2])


def corner_distance(a, b):
    """Smallest distance from a corner of box a to box b."""
    if a is None or b is None:
        return NAN
    return min(point_box_distance(b, c) for c in corners(a))


def normal_angle(a, b):
    return NAN if a is None or b is None else angle_between(a[1][:, 2], b[1][:, 2])


def position_in_plane(a, plane):
    if a is None or plane is None:
        return [NAN, NAN, NAN]
    half_z = plane[2][2]
    centre = local_point(plane, a[0])
    lowest = min(local_point(plane, c)[2] for c in corners(a)) - half_z
    return [centre[0], centre[1], lowest]


def relative_orientation(a, b):
    if a is None or b is None:
        return [NAN] * 4
    q = Rotation.from_matrix(b[1].T @ a[1]).as_quat()
    return list(q if q[3] >= 0 else -q)


# --- frames of a recording -------------------------------------------------------------


def frame_at(recording: Recording, t: float) -> int:
    """Last frame at or before t (1 µs tolerance), -1 when there is none."""
    found = -1
    for i, frame_time in enumerate(recording.times_s):
        if frame_time <= t + 1e-6:
            found = i
    return found


class Frame:
    """Everything the features read at one frame, one object at a time."""

    def __init__(self, recording: Recording, index: int, *, with_gaze: bool = True):
        scene = recording.scene
        self.count = len(scene.objects)
        self._memo: dict[int, list[float]] = {}
        if index < 0:
            self.boxes = [None] * self.count
            self.head = self.left = self.right = np.full(3, np.nan)
            self.origin = self.far = np.full(3, np.nan)
            return
        self.boxes = [box(recording.object_poses[index, i], scene.objects[i].size) for i in range(self.count)]

        def joint(name):
            j = scene.skeleton.index(name)
            return np.full(3, np.nan) if j is None else recording.joint_poses[index, j, :3]

        self.head = joint(scene.skeleton.head)
        self.left = joint(scene.skeleton.left_hand)
        self.right = joint(scene.skeleton.right_hand)
        aligned = recording.aligned_gaze
        if with_gaze and aligned.valid[index]:
            self.origin, self.far = aligned.origins[index], aligned.far_points[index]
        else:
            self.origin = self.far = np.full(3, np.nan)

    def object_values(self, i):
        """[angle, gaze distance, head, left hand, right hand distances] of object i."""
        if i not in self._memo:
            b = self.boxes[i]
            self._memo[i] = [tilt(b), ray_box(b, self.origin, self.far)[0], point_box_distance(b, self.head),
                             point_box_distance(b, self.left), point_box_distance(b, self.right)]
        return self._memo[i]


def centre_distance(b, point):
    return NAN if b is None else float(np.linalg.norm(b[0] - np.asarray(point)))


def nearest(candidates, count):
    """Indices of the ``count`` smallest (key, tie, index) among finite keys, padded with -1."""
    ranked = sorted((key, tie, i) for i, (key, tie) in enumerate(candidates) if math.isfinite(key))
    chosen = [i for _, _, i in ranked[:count]]
    return chosen + [-1] * (count - len(chosen))


def svm_row(recording: Recording, t: float, *, gaze: bool = True):
    """The SVM vector at time t: (values with NaN for missing, primaries, references)."""
    scene = recording.scene
    props = [[1.0 if p in o.properties else 0.0 for p in PROPERTIES] for o in scene.objects]
    now_index = frame_at(recording, t)
    now = Frame(recording, now_index, with_gaze=gaze)
    lagged = [Frame(recording, frame_at(recording, t - lag), with_gaze=gaze) for lag in LAGS]
    n = now.count
    groups = [
        [(ray_box(now.boxes[i], now.origin, now.far)[0], ray_box(now.boxes[i], now.origin, now.far)[1])
         for i in range(n)],
        [(point_box_distance(now.boxes[i], now.left), centre_distance(now.boxes[i], now.left)) for i in range(n)],
        [(point_box_distance(now.boxes[i], now.right), centre_distance(now.boxes[i], now.right)) for i in range(n)],
    ]
    if not gaze:
        groups = groups[1:]
    primaries = [i for group in groups for i in nearest(group, 3)]
    features = [0, 1, 2, 3, 4] if gaze else [0, 2, 3, 4]
    row, references = [], []
    for p in primaries:
        if p < 0:
            row += [NAN] * (8 + 4 * len(features) + 3 * 16)
            references.append([-1, -1, -1])
            continue
        row += props[p]
        current = now.object_values(p)
        past = [frame.object_values(p) for frame in lagged]
        for f in features:
            row.append(current[f])
            for lag, values in zip(LAGS, past, strict=True):
                scale = 2.5 / lag * (0.5 if f == 0 else 1.0)
                row.append((current[f] - values[f]) * scale)
        others = [(corner_distance(now.boxes[p], now.boxes[j]) if j != p else NAN,
                   centre_distance(now.boxes[p], now.boxes[j][0]) if j != p and now.boxes[j] is not None else NAN)
                  for j in range(n)]
        refs = nearest(others, 3)
        references.append(refs)
        for r in refs:
            if r < 0:
                row += [NAN] * 16
                continue
            row += props[r]
            for measure, is_angle in ((corner_distance, False), (normal_angle, True)):
                value = measure(now.boxes[p], now.boxes[r])
                row.append(value)
                for lag, frame in zip(LAGS, lagged, strict=True):
                    scale = 2.5 / lag * (0.5 if is_angle else 1.0)
                    row.append((value - measure(frame.boxes[p], frame.boxes[r])) * scale)
    return np.array(row, dtype=float), primaries, references
