"""What the viewers draw, as plain arrays (numerical core; :mod:`tactloc.io.foxglove` converts).

* the outline, sampled;
* every candidate's traversed segments and end points;
* the best candidate's contacts and disk centres over the recording;
* the object's pose in the world over the recording, when the log has finger
  positions: orientation theta_B = angle + u - psi(s) - pi/2 from finger 0, and
  translation p_B = c_world - R(theta_B) c_object from its disk centre.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tactloc._types import FloatArray
from tactloc.geometry.profile import Profile
from tactloc.kinematics.rolling import disk_centre
from tactloc.localize.readings import Readings
from tactloc.localize.result import Localization
from tactloc.series import TactileLog

__all__ = ["MotionView", "motion_view", "outline_points", "segment_points"]


#: Outline samples drawn.
OUTLINE_SAMPLES = 720
#: Time samples per second of the moving contacts in the views.
VIEW_RATE_HZ = 20.0


def outline_points(profile: Profile) -> FloatArray:
    """The outline, OUTLINE_SAMPLES points (a closed loop without the repeated start)."""
    s = np.linspace(0.0, profile.perimeter, OUTLINE_SAMPLES, endpoint=False)
    return np.asarray(profile.point(s))


def segment_points(profile: Profile, s_start: float, s_end: float, samples: int = 60) -> FloatArray:
    """Points along the traversed segment from s_start to s_end (the shorter way round)."""
    p = profile.perimeter
    d = (s_end - s_start) % p
    end = s_start + d if d <= p / 2 else s_start + d - p
    return np.asarray(profile.point(np.linspace(s_start, end, samples)))


@dataclass(frozen=True)
class MotionView:
    """The best candidate over time.

    Attributes
    ----------
    t_ns : int64 array (K,)
    contacts : (F, K, 2) contact points, object frame
    centres : (F, K, 2) disk centres, object frame
    radii : tuple of float
    pose_t_ns : int64 array (M,) or empty
    pose : (M, 3) object pose x, y, theta in the world (when the log has positions)
    """

    t_ns: NDArray[np.int64]
    contacts: FloatArray
    centres: FloatArray
    radii: tuple[float, ...]
    pose_t_ns: NDArray[np.int64]
    pose: FloatArray


def motion_view(
    profile: Profile, log: TactileLog, readings: Readings, loc: Localization
) -> MotionView:
    """Contacts and disks of the best candidate at VIEW_RATE_HZ over the readings, and the pose."""
    best = loc.candidates[0]
    t = readings.t
    k = np.unique(
        np.linspace(0, t.size - 1, max(2, int((t[-1] - t[0]) * VIEW_RATE_HZ) + 1)).astype(int)
    )
    contacts, centres = [], []
    paths = []
    for c in best.contacts:
        i = c.finger
        r = readings.radii[i]
        s = c.s_start - r * (readings.u[i] - readings.u[i, 0])
        paths.append(s)
        contacts.append(profile.point(s[k]))
        centres.append(disk_centre(profile, s[k], r))
    t_ns = (readings.t_ref_ns + np.round(t[k] * 1e9)).astype(np.int64)
    pose_t = np.empty(0, dtype=np.int64)
    pose = np.empty((0, 3))
    f0 = log.fingers[best.contacts[0].finger]
    if f0.position is not None and paths:
        i = best.contacts[0].finger
        r = readings.radii[i]
        px, py = f0.position
        tp = (px.t_ns - readings.t_ref_ns) / 1e9
        inside = (tp >= t[0]) & (tp <= t[-1])
        tp = tp[inside]
        if tp.size:
            s = np.interp(tp, t, paths[0])
            u = np.interp(tp, t, readings.u[i])
            ang = np.interp(tp, t, readings.angle[i])
            ev = profile.evaluate(s)
            theta = ang + u - ev.psi - math.pi / 2
            c_obj = ev.point + r * ev.normal_out
            ct, st = np.cos(theta), np.sin(theta)
            rot = np.column_stack(
                [ct * c_obj[:, 0] - st * c_obj[:, 1], st * c_obj[:, 0] + ct * c_obj[:, 1]]
            )
            world = np.column_stack([px.value[inside], py.value[inside]])
            pose = np.column_stack([world - rot, theta])
            pose_t = px.t_ns[inside]
    return MotionView(
        t_ns,
        np.array(contacts),
        np.array(centres),
        tuple(c.radius for c in best.contacts),
        pose_t,
        pose,
    )
