"""The ray caster against closed-form ray-plane and ray-sphere answers."""

from __future__ import annotations

import numpy as np

from dags_slam.synth.actors import ActorSet
from dags_slam.synth.raycast import Box, Camera, Ellipsoid, RoomBox, Texture, render
from dags_slam.synth.scene import SyntheticScene

CAM = Camera(fx=100.0, fy=110.0, cx=39.5, cy=29.5, width=80, height=60)
CHECKER = np.array([[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], [[0.0, 0.0, 1.0], [1.0, 1.0, 0.0]]])
CELL = 0.1


def pixel_rays(cam: Camera) -> tuple[np.ndarray, np.ndarray]:
    v, u = np.mgrid[0 : cam.height, 0 : cam.width]
    return (u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy


def rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def test_textured_tilted_plane_depth_and_colour_are_analytic():
    # A thin slab whose front face is the plane n . X = c, tilted 25 degrees about y, 2 m ahead.
    rot = rot_y(np.deg2rad(25.0))
    half = np.array([3.0, 3.0, 0.01])
    centre = np.array([0.1, -0.05, 2.0])
    slab = Box(centre, half, Texture(CHECKER, CELL), rot)
    pose = np.eye(4)
    buffers = render(CAM, pose, [slab])
    x, y = pixel_rays(CAM)
    normal = rot[:, 2]
    plane_c = normal @ (centre - normal * half[2])  # the face towards the camera
    z_expected = plane_c / (normal[0] * x + normal[1] * y + normal[2])
    np.testing.assert_allclose(buffers.depth, z_expected, rtol=1e-12, atol=1e-12)
    # Colour: the (bottom, -z) face's surface coordinates are the local (x, y) from the corner.
    points = np.stack([x * z_expected, y * z_expected, z_expected], axis=-1)
    local = (points - centre) @ rot
    s, r = local[..., 0] + half[0], local[..., 1] + half[1]
    col, row = np.floor(s / CELL).astype(int) % 2, np.floor(r / CELL).astype(int) % 2
    expected = CHECKER[row, col]
    def off_border(c):
        return np.abs(c / CELL - np.round(c / CELL)) > 1e-6

    away = off_border(s) & off_border(r)
    assert away.mean() > 0.95
    np.testing.assert_array_equal(buffers.albedo[away], expected[away])
    # With ambient-only light, the shaded colour is the texture itself.
    scene = SyntheticScene(CAM, [slab], ActorSet(), light=np.zeros(3), ambient=1.0, diffuse=0.0)
    frame = scene.render(pose, 0.0)
    np.testing.assert_array_equal(frame.rgb[away], expected[away])
    np.testing.assert_allclose(frame.depth, z_expected, rtol=1e-12)


def test_room_walls_give_ray_plane_depth_from_a_moved_camera():
    textures = [Texture(CHECKER, CELL)] * 6
    room = RoomBox((-2.0, -1.5, 0.0), (3.0, 2.5, 2.6), textures)
    pose = np.eye(4)
    # Camera looking along +x (camera z = world x, camera y = -world z), at (0.3, 0.2, 1.4).
    pose[:3, :3] = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    pose[:3, 3] = [0.3, 0.2, 1.4]
    buffers = render(CAM, pose, [room])
    x, y = pixel_rays(CAM)
    d_world = np.stack([x, y, np.ones_like(x)], axis=-1) @ pose[:3, :3].T
    t_front = (3.0 - 0.3) / d_world[..., 0]
    hit = pose[:3, 3] + d_world * t_front[..., None]
    on_front = (hit[..., 1] > -1.5) & (hit[..., 1] < 2.5) & (hit[..., 2] > 0) & (hit[..., 2] < 2.6)
    assert on_front.all()  # the whole view is the front wall
    np.testing.assert_allclose(buffers.depth, t_front, rtol=1e-12)
    # z-depth: the ray parameter is the camera-frame z of the hit point.
    cam_z = (hit - pose[:3, 3]) @ pose[:3, :3][:, 2]
    np.testing.assert_allclose(buffers.depth, cam_z, rtol=1e-12)


def test_sphere_mask_and_depth_match_the_ray_sphere_solution():
    wall = Box((0.0, 0.0, 3.0), (5.0, 5.0, 0.01), Texture(CHECKER, CELL))
    centre, radius = np.array([0.15, -0.1, 1.5]), 0.3
    sphere = Ellipsoid(centre, (radius, radius, radius), Texture(CHECKER, CELL))
    buffers = render(CAM, np.eye(4), [wall, sphere])
    x, y = pixel_rays(CAM)
    d = np.stack([x, y, np.ones_like(x)], axis=-1)
    a = (d * d).sum(-1)
    b = (d * -centre).sum(-1)
    c = centre @ centre - radius**2
    disc = b * b - a * c
    analytic_hit = disc > 0
    margin = np.abs(disc) > 1e-4 * a  # leave out pixels whose ray grazes the silhouette
    np.testing.assert_array_equal((buffers.prim == 1)[margin], analytic_hit[margin])
    t = (-b - np.sqrt(np.maximum(disc, 0))) / a
    np.testing.assert_allclose(buffers.depth[analytic_hit & margin], t[analytic_hit & margin],
                               rtol=1e-9)
    np.testing.assert_allclose(buffers.depth[~analytic_hit & margin], 3.0 - 0.01, rtol=1e-12)
    assert 0.05 < analytic_hit.mean() < 0.6


def test_box_side_faces_show_their_texture_upright_and_unmirrored():
    # Each side of an upright box in turn faces the camera; its 2x2-texel texture must appear
    # with texel (0, 0) top-left and (0, 1) top-right, as a poster would.
    half = np.array([0.4, 0.4, 0.4])
    texture = Texture(CHECKER, 0.4)  # one texel per face quadrant
    up = np.array([0.0, -1.0, 0.0])  # world up in the camera frame (y down)
    for yaw in range(4):
        c, s = np.cos(yaw * np.pi / 2), np.sin(yaw * np.pi / 2)
        spin = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        base = np.stack([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], up], axis=1)  # x to camera, z up
        rot = base @ spin  # yaw 0..3 turn the +x, -y, -x, +y face to the camera
        box = Box((0.0, 0.0, 2.0), half, texture, rot)
        buffers = render(CAM, np.eye(4), [box])
        hit = buffers.prim == 0
        v, u = np.nonzero(hit)
        top, bottom, left, right = v.min(), v.max(), u.min(), u.max()
        for fv, fu, texel in ((0.25, 0.25, (0, 0)), (0.25, 0.75, (0, 1)), (0.75, 0.25, (1, 0)),
                              (0.75, 0.75, (1, 1))):
            pixel = buffers.albedo[int(top + fv * (bottom - top)), int(left + fu * (right - left))]
            np.testing.assert_array_equal(pixel, CHECKER[texel])
