"""The paper's camera model: general and simplified reprojection onto the hand plane."""

from __future__ import annotations

import math

import numpy as np
import pytest

from retarget.camera import (
    Intrinsics,
    SimplifiedCamera,
    project,
    projection_matrix,
    reproject_to_plane,
)
from retarget.exceptions import RetargetError

EXACT_M = 1e-9
BROKEN_M = 0.01  # a broken assumption moves reconstructed points by more than this [m]
PLANE_Z = 1.2  # hand plane depth [m]


def _plane_points(n: int = 200, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-0.5, 0.5, n), rng.uniform(-0.3, 0.6, n), np.full(n, PLANE_Z)])


@pytest.fixture()
def paper_camera() -> SimplifiedCamera:
    # The paper's webcam: looking down 30 degrees from 0.4 m above the head.
    return SimplifiedCamera(a_u=520.0, a_v=510.0, tilt_rad=math.radians(30), t_y=0.4, t_z=0.3)


def test_simplified_matrix_is_equation_5(paper_camera):
    P = paper_camera.P
    R = paper_camera.R
    expected = np.array(
        [
            [paper_camera.a_u, 0, 0, 0],
            [0, paper_camera.a_v * R[1, 1], paper_camera.a_v * R[1, 2], paper_camera.a_v * paper_camera.t_y],
            [0, R[2, 1], R[2, 2], paper_camera.t_z],
        ]
    )
    np.testing.assert_allclose(P, expected, atol=1e-12)


def test_general_and_simplified_agree_under_the_papers_assumptions(paper_camera):
    points = _plane_points()
    uv = project(paper_camera.P, points)
    general = reproject_to_plane(paper_camera.P, uv, plane_z_w=PLANE_Z)
    simplified = paper_camera.reproject(uv, plane_z_w=PLANE_Z)
    np.testing.assert_allclose(general, points, atol=EXACT_M)
    np.testing.assert_allclose(simplified, points, atol=EXACT_M)


def test_equation_7_needs_its_brackets(paper_camera):
    """Read as printed (X = a2 b2 - b1 a3 / a1 b1) the formula is wrong; bracketed it is right."""
    point = np.array([0.3, 0.2, PLANE_Z])
    u, v = project(paper_camera.P, point)
    R = paper_camera.R
    a1, a2, a3 = paper_camera.a_u, -u * R[2, 1], -u * (R[2, 2] * PLANE_Z + paper_camera.t_z)
    b1 = paper_camera.a_v * R[1, 1] - v * R[2, 1]
    b2 = (
        (paper_camera.a_v * R[1, 2] - v * R[2, 2]) * PLANE_Z
        + paper_camera.a_v * paper_camera.t_y
        - v * paper_camera.t_z
    )
    assert (a2 * b2 - a3 * b1) / (a1 * b1) == pytest.approx(point[0], abs=EXACT_M)
    assert abs(a2 * b2 - b1 * a3 / a1 * b1 - point[0]) > 1.0  # the printed reading
    assert -b2 / b1 == pytest.approx(point[1], abs=EXACT_M)


@pytest.mark.parametrize(
    "broken",
    ["yaw", "t_x", "principal_point"],
)
def test_general_and_simplified_differ_when_the_assumptions_break(paper_camera, broken):
    K = Intrinsics(paper_camera.a_u, paper_camera.a_v, 0.0, 0.0)
    R = paper_camera.R
    t = np.array([0.0, paper_camera.t_y, paper_camera.t_z])
    if broken == "yaw":  # the camera also turned about the vertical axis
        c, s = math.cos(0.15), math.sin(0.15)
        R = R @ np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    elif broken == "t_x":  # the camera sits off to one side
        t[0] = 0.08
    else:  # pixel coordinates not centred on the principal point
        K = Intrinsics(paper_camera.a_u, paper_camera.a_v, 12.0, -9.0)
    P = projection_matrix(K, R, t)
    points = _plane_points(seed=1)
    uv = project(P, points)
    np.testing.assert_allclose(reproject_to_plane(P, uv, plane_z_w=PLANE_Z), points, atol=1e-8)
    simplified = paper_camera.reproject(uv, plane_z_w=PLANE_Z)
    assert np.max(np.linalg.norm(simplified - points, axis=1)) > BROKEN_M


def test_intrinsics_from_field_of_view():
    K = Intrinsics.from_fovy(60.0, 640, 480)
    assert K.a_v == pytest.approx(240 / math.tan(math.radians(30)))
    assert (K.u0, K.v0) == (319.5, 239.5)  # OpenCV: pixel centres at integers
    with pytest.raises(RetargetError, match=r"field of view must be in \(0, 180\)"):
        Intrinsics.from_fovy(0.0, 640, 480)


def test_ray_parallel_to_the_plane_is_an_error():
    # A camera looking along world X: the ray through the principal point never meets Z = 0.5.
    R = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    P = projection_matrix(Intrinsics(500, 500, 0, 0), R, np.zeros(3))
    with pytest.raises(RetargetError, match="parallel to the plane"):
        reproject_to_plane(P, np.array([0.0, 0.0]), plane_z_w=0.5)
