"""Rigid transforms for the comparison scripts: unit quaternions (w, x, y, z)
and (rotation, translation) pairs, as the store and truth/ write them."""
import math


def quat_mul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return (w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2)


def rotate(q, v):
    w, x, y, z = quat_mul(quat_mul(q, (0.0, *v)), (q[0], -q[1], -q[2], -q[3]))
    return (x, y, z)


def quat_angle_deg(a, b):
    """Angle between two unit quaternions, degrees."""
    dot = abs(sum(x * y for x, y in zip(a, b)))
    return math.degrees(2.0 * math.acos(min(1.0, dot)))


def compose(a, b):
    """a * b for (rotation_wxyz, translation) pairs."""
    qa, ta = a
    qb, tb = b
    r = rotate(qa, tb)
    return quat_mul(qa, qb), tuple(ta[i] + r[i] for i in range(3))


def inverse(a):
    q, t = a
    qi = (q[0], -q[1], -q[2], -q[3])
    return qi, tuple(-x for x in rotate(qi, t))


def from_json(j):
    """A core rigid_to_json object as a (rotation_wxyz, translation_m) pair."""
    return tuple(j["rotation_wxyz"]), tuple(j["translation_m"])
