"""The ``tiny`` backend: pybullet's TinyRenderer on a DIRECT client (CPU, deterministic on every machine).

One backend owns one pybullet client. TinyRenderer's cost grows with the number of bodies, so the
scene merges everything static of the plant into one body. pybullet does not give back the memory of
removed visual shapes (~9 MB a plant), so long-running users replace their process now and then
(``berrydata.pool.PLANTS_PER_PROCESS``).

Pixel convention: TinyRenderer samples pixel (col, row) at the point (col, row + 1) of ``camera``'s
convention; ``TINY_PIXEL_OFFSET`` moves the principal point it is given so that it samples pixel
centres, as ``annotate.rasterize_triangles`` does (measured: with it the rendered mask of a mesh
equals its rasterised silhouette exactly).
"""

from __future__ import annotations

import os
import tempfile

import cv2
import numpy as np

from .camera import Camera
from .mesh import vertex_normals
from .scene import Body, Lighting, SceneConfig, scene_textures

__all__ = ["TinyBackend", "TINY_PIXEL_OFFSET"]

TINY_PIXEL_OFFSET = (-0.5, 0.5)


def _import_pybullet():
    """Import pybullet without its build-time banner (printed by C code on stderr)."""
    import sys

    if "pybullet" in sys.modules:
        return sys.modules["pybullet"]
    try:
        sys.stderr.flush()
        saved, devnull = os.dup(2), os.open(os.devnull, os.O_WRONLY)
    except (OSError, ValueError, AttributeError):  # no usable fd 2
        import pybullet

        return pybullet
    try:
        os.dup2(devnull, 2)
        import pybullet
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)
    return pybullet


pb = _import_pybullet()


class TinyBackend:
    """A pybullet DIRECT client holding the bodies of one world."""

    name = "tiny"

    def __init__(self, config: SceneConfig):
        self.config = config
        self.client = pb.connect(pb.DIRECT)
        self._tmp = tempfile.TemporaryDirectory(prefix="berry-tex-")
        self._texture_files = {}
        for name, tex in scene_textures().items():
            path = os.path.join(self._tmp.name, name + ".png")
            cv2.imwrite(path, np.ascontiguousarray(np.flipud(tex)[..., ::-1]))  # v-up RGB -> PNG rows, BGR
            self._texture_files[name] = path
        self._textures = None

    def info(self) -> dict:
        return {"backend": "tiny"}

    def _add_mesh(self, mesh, texture: str) -> int:
        c = self.client
        vs = pb.createVisualShape(
            pb.GEOM_MESH,
            vertices=mesh.vertices.tolist(),
            indices=mesh.faces.ravel().tolist(),
            uvs=mesh.visual.uv.tolist(),
            normals=vertex_normals(mesh).tolist(),
            physicsClientId=c,
        )
        body = pb.createMultiBody(baseMass=0, baseVisualShapeIndex=vs, basePosition=[0.0, 0.0, 0.0], physicsClientId=c)
        pb.changeVisualShape(body, -1, textureUniqueId=self._textures[texture], rgbaColor=[1, 1, 1, 1],
                             specularColor=[0.2, 0.2, 0.2], physicsClientId=c)
        return body

    def set_bodies(self, bodies: list[Body], top: float | None = None) -> list[int]:
        """Remove every body, add these (in order); returns their pybullet body ids. (``top``, the gl
        backend's shadow map's reach, does not act here: TinyRenderer fits its own.)"""
        c = self.client
        if self._textures is None:
            # textures live as long as the client: loaded once, never with resetSimulation
            self._textures = {n: pb.loadTexture(path, physicsClientId=c) for n, path in self._texture_files.items()}
        for i in reversed(range(pb.getNumBodies(physicsClientId=c))):
            pb.removeBody(pb.getBodyUniqueId(i, physicsClientId=c), physicsClientId=c)
        return [self._add_mesh(b.mesh, b.texture) for b in bodies]

    def draw(self, camera: Camera, lighting: Lighting) -> tuple[np.ndarray, np.ndarray]:
        """RGB (H, W, 3) uint8 without noise and body ids (H, W) int32 (-1 = sky)."""
        w, h = camera.size
        _, _, rgba, _, seg = pb.getCameraImage(
            w, h,
            viewMatrix=camera.gl_view_matrix(),
            projectionMatrix=camera.gl_projection_matrix(TINY_PIXEL_OFFSET),
            lightDirection=list(lighting.direction),
            lightColor=list(lighting.color),
            lightDistance=3.0,
            shadow=int(self.config.shadows and lighting.cloud < 0.5),  # on or off: off under thick cloud
            lightAmbientCoeff=lighting.ambient,
            lightDiffuseCoeff=lighting.diffuse,
            lightSpecularCoeff=lighting.specular,
            renderer=pb.ER_TINY_RENDERER,
            physicsClientId=self.client,
        )
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)[..., :3].copy()
        seg = np.asarray(seg, dtype=np.int32).reshape(h, w)
        return rgb, seg

    def close(self) -> None:
        if self.client is not None and self.client >= 0:
            try:
                pb.disconnect(physicsClientId=self.client)
            except pb.error:  # already gone
                pass
            self.client = -1
        self._tmp.cleanup()
