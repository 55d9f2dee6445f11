import math

import numpy as np
import pytest

from berrydata.camera import CameraConfig, Workspace, hemisphere_position, intrinsics
from berrydata.errors import RecipeError


def test_intrinsics_match_the_original():
    K = intrinsics(800, 800, 80.0)
    assert K[0, 0] == pytest.approx(476.7, abs=0.05)
    assert (K[0, 2], K[1, 2]) == (400.0, 400.0)


def test_hemisphere_position_formula():
    p = hemisphere_position(0.3, 0.7, 0.35)
    assert p == pytest.approx([0.35 * math.sin(0.7) * math.cos(0.3), 0.35 * math.sin(0.7) * math.sin(0.3),
                               0.35 * math.cos(0.7)])
    assert hemisphere_position(1.0, 0.0, 0.35) == pytest.approx([0, 0, 0.35])


@pytest.mark.parametrize("theta,phi", [(0.0, 0.0), (-math.pi / 4, 0.1), (2.0, 1.2), (-3.0, 0.6)])
def test_camera_frame_conventions(theta, phi):
    cam = CameraConfig().at(theta, phi)
    R = cam.rotation
    assert R @ R.T == pytest.approx(np.eye(3), abs=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    # the optical axis goes through the target, which projects to the image centre
    uv, z = cam.project(np.zeros((1, 3)))
    assert uv[0] == pytest.approx([208.0, 208.0])
    assert z[0] == pytest.approx(0.35)
    # image right follows +theta, image down follows +phi
    right = cam.config.at(theta + 0.05, phi).position
    down = cam.config.at(theta, phi + 0.05).position
    uv, _ = cam.project(np.stack([right, down]) * 0.5)  # points between target and the moved camera
    if phi > 0:
        assert uv[0, 0] > 208.0 + 1
    assert uv[1, 1] > 208.0 + 1
    # world_to_camera agrees with to_camera
    p = np.array([[0.05, -0.02, 0.03]])
    h = cam.world_to_camera @ np.r_[p[0], 1.0]
    assert h[:3] == pytest.approx(cam.to_camera(p)[0])


def test_workspace_sampling_is_uniform_over_the_area():
    ws = Workspace(phi_min=0.0, phi_max=1.2)
    j = ws.sample(np.random.default_rng(0), 40000)
    assert ws.contains(j[:, 0], j[:, 1]).all()
    c = np.cos(j[:, 1])
    # cos(phi) uniform on [cos 1.2, 1]: mean and variance of a uniform
    lo = math.cos(1.2)
    assert c.mean() == pytest.approx((lo + 1) / 2, abs=0.005)
    assert c.var() == pytest.approx((1 - lo) ** 2 / 12, rel=0.03)
    assert np.abs(j[:, 0]).max() <= math.pi


def test_workspace_bounds_and_wrap():
    ws = Workspace(theta_min=-0.5, theta_max=0.5, phi_min=0.1, phi_max=0.9)
    assert ws.contains(0.0, 0.5)
    assert not ws.contains(0.6, 0.5)
    assert not ws.contains(0.0, 0.95)
    assert ws.contains(2 * math.pi, 0.5)  # wrapped theta
    full = Workspace()
    assert full.contains(7.0, 0.3) and not full.contains(7.0, 1.3)


@pytest.mark.parametrize("kwargs,field", [({"phi_max": 2.0}, "phi_max"), ({"theta_min": 1.0, "theta_max": 0.0}, "theta_min")])
def test_workspace_validates(kwargs, field):
    with pytest.raises(RecipeError, match=field):
        Workspace(**kwargs)


def test_camera_config_validates():
    with pytest.raises(RecipeError, match="image_size"):
        CameraConfig(image_size=3)
    with pytest.raises(RecipeError, match="radius"):
        CameraConfig(radius=-1.0)
