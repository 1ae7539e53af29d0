"""Moving: the margin under the full gravito-inertial wrench, the set of feasible accelerations, and
the fastest safe motion along a path (docs/motion.md).

A body with mass ``m``, inertia ``I`` (about the COM, body frame, kg m^2), COM acceleration ``a``
(m/s^2), angular velocity ``omega`` (rad/s) and angular acceleration ``alpha`` (rad/s^2), all
in the body frame, needs from its contacts the wrench

    (m (a - G g),  I alpha + omega x I omega)        (force, N; moment about the COM, N m)

(Newton and Euler; Caron, Pham and Nakamura, RSS 2015, call it the gravito-inertial wrench):
:func:`inertial_wrench` writes the second part of it beyond gravity's, a scene's ``inertial``
leaf carries it (:func:`moving_scene`), and every analysis of the library then answers for the
moving body. The climbing step's load (``gait``: ``omega = alpha = 0``) is the special case.

* **Feasible accelerations** (:func:`accel_capacity`, :func:`accel_slice`, :func:`accel_ball`):
  at a stance the set of ``(a, alpha)`` with margin ``>= floor`` is a polytope (the projection of
  the load LP's feasible set); its support function in any direction is one load LP, a 2-D slice
  is a certified polygon (:func:`gecko_jax.analyses.regions.project`), and the largest ball
  about zero it contains is bracketed by the inner and outer polytopes of many support values.
* **The fastest safe motion along a path** (:func:`path_wrenches`, :func:`path_polygons`,
  :func:`topp`): with ``qdot = q' sdot`` and ``qddot = q' sddot + q'' sdot^2`` the wrench is
  affine in ``(u, x) = (sddot, sdot^2)``; margin ``>= floor`` is a polygon in that plane at each
  grid point; TOPP-RA's reachability recursion (Pham and Pham, IEEE T-RO 2018) on the polygons
  gives the time-optimal ``sdot(s)``. On the certified inner polygons every point of the profile
  holds the floor, and its duration bounds the true optimum from above; on the outer polygons the
  same recursion bounds it from below.

NOTE: the paper is quasi-static, its Fig. 11 step adds the linear inertia only; the rotational
terms, the acceleration sets and the time-optimal profile are this library's.
"""

from ._accel import Ball, accel_ball, accel_capacity, accel_load, accel_slice
from ._path import (
    PathWrenches,
    Profile,
    body_path,
    check_path,
    h_form,
    path_duration,
    path_polygons,
    path_wrenches,
    topp,
    topp_unchecked,
)
from ._wrench import STICKYBOT_INERTIA, box_inertia, check_inertia, inertial_wrench, motion_margin, moving_scene

__all__ = [
    "STICKYBOT_INERTIA",
    "check_inertia",
    "box_inertia",
    "inertial_wrench",
    "moving_scene",
    "motion_margin",
    "accel_load",
    "accel_capacity",
    "accel_slice",
    "Ball",
    "accel_ball",
    "PathWrenches",
    "body_path",
    "path_wrenches",
    "check_path",
    "path_polygons",
    "Profile",
    "topp",
    "topp_unchecked",
    "h_form",
    "path_duration",
]
