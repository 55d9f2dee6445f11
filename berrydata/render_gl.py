"""The ``gl`` backend: OpenGL 3.3 through moderngl on a headless context (EGL on Linux).

On a CPU machine the context is Mesa's llvmpipe; on a machine with NVIDIA GPUs it is the EGL device
of the CUDA device asked for (``SceneConfig.gl_device``, matched through ``EGL_CUDA_DEVICE_NV``).
Where EGL is absent (macOS) moderngl's default standalone context is used. One context per process,
made on first use and shared by every ``Scene`` of the process; a forked child makes its own.

What is drawn reproduces the ``tiny`` backend (pybullet's TinyRenderer, ``render_tiny``):

* the same bodies, textures (``scene.scene_textures``, nearest texel, repeating) and vertex normals;
* TinyRenderer's lighting formula, per pixel, with the sampled sun direction ``l`` and colour ``c``::

      n = normalize(interpolated normal);  r = normalize(2 (n.l) n - l)
      diffuse = max(n.l, 0);  specular = max(r_z, 0)^2          (r_z: world z, as TinyRenderer)
      rgb = min(255, floor(ka t + s (kd diffuse + ks specular) t c))   t: texel in [0, 255]

  with s = 1 in light and 0.8 in shadow (TinyRenderer's shadow strength);
* back faces culled as TinyRenderer culls them (counter-clockwise front faces);
* shadows from a directional (orthographic) shadow map fitted to the bed around the plant
  (``shadow_map_size`` texels over +- ``shadow_extent`` metres) instead of TinyRenderer's
  perspective map from 3 m: sharper, and without its self-shadowing artefacts;
* an integer id attachment written in the same pass (no blending, no multisampling): body index + 1,
  0 for the sky; ``draw`` returns body index, -1 for the sky.

Pixel convention: the projection comes from the camera's K exactly (``Camera.gl_projection_matrix``
with no offset). OpenGL samples each pixel at its centre, so framebuffer pixel (col, r) is image pixel
(col, H - 1 - r) sampled at (col + 0.5, H - 1 - r + 0.5) of ``camera``'s convention: the rows are read
back flipped and the image is the pixel-centre sampling of ``annotate.rasterize_triangles``.
TinyRenderer samples (col, row + 1) and is given a principal point moved by (-0.5, +0.5) pixels to
land on the same centres (``render_tiny.TINY_PIXEL_OFFSET``); the two differ only in how pixels whose
centre lies exactly on an edge are assigned.

The context itself (the EGL device query, one context per process, the probe in a child process) is
``berrydata.gl_context``, which imports nothing heavy, so that the probe's child starts quickly; its
names are importable from here as before.
"""

from __future__ import annotations

import math

import numpy as np

from .camera import Camera, boxes_meet, frustum_box, sun_swept_box
from .errors import RendererError
from .gl_context import context_info, egl_devices, gl_context, holds_context, probe  # the context, importable here too
from .mesh import vertex_normals_many
from .scene import Body, Lighting, SceneConfig, scene_textures

__all__ = ["GLBackend", "gl_context", "egl_devices", "probe", "holds_context", "context_info", "light_matrix"]


_VERTEX = """
#version 330
uniform mat4 mvp;
uniform mat4 light_mvp;
in vec3 in_pos;
in vec3 in_normal;
in vec2 in_uv;
out vec3 v_normal;
out vec2 v_uv;
out vec3 v_light;
out vec3 v_pos;
void main() {
    gl_Position = mvp * vec4(in_pos, 1.0);
    v_pos = in_pos;
    v_normal = in_normal;
    v_uv = in_uv;
    v_light = (light_mvp * vec4(in_pos, 1.0)).xyz * 0.5 + 0.5;  // orthographic: w = 1
}
"""

_FRAGMENT = """
#version 330
uniform sampler2D tex;
uniform sampler2DShadow shadow_map;
uniform vec3 light_dir;
uniform vec3 light_color;
uniform vec3 coeffs;  // ambient, diffuse, specular
uniform int shadows;
uniform float bias_const;
uniform float bias_slope;
uniform int body;
uniform float gloss;  // the sun's white highlight (0: none, TinyRenderer's formula exactly)
uniform float cloud;  // the sun behind cloud: shadows fade by this share (0: the sun's, exactly as without)
uniform int tinted;  // a berry's ripeness: its flesh texels (v below the calyx) times tint, rounded
uniform vec3 tint;
uniform vec3 eye;
in vec3 v_normal;
in vec2 v_uv;
in vec3 v_light;
in vec3 v_pos;
layout(location = 0) out vec4 f_color;
layout(location = 1) out int f_id;
void main() {
    vec3 n = normalize(v_normal);
    float ndl = dot(n, light_dir);
    vec3 r = normalize(n * (2.0 * ndl) - light_dir);
    float specular = pow(max(r.z, 0.0), 2.0);
    float diffuse = max(0.0, ndl);
    float s = 1.0;
    if (shadows == 1 && all(greaterThanEqual(v_light, vec3(0.0))) && all(lessThanEqual(v_light, vec3(1.0)))) {
        float bias = bias_const + bias_slope * (1.0 - clamp(abs(ndl), 0.0, 1.0));
        s = 0.8 + 0.2 * texture(shadow_map, vec3(v_light.xy, v_light.z - bias));
    }
    vec3 t = floor(texture(tex, v_uv).rgb * 255.0 + 0.5);
    if (tinted == 1 && v_uv.y < 0.83) {
        t = min(floor(t * tint + 0.5), vec3(255.0));
    }
    float lit = s;
    if (cloud > 0.0) {
        lit = s + (1.0 - s) * cloud;
    }
    vec3 c = coeffs.x * t + lit * (coeffs.y * diffuse + coeffs.z * specular) * t * light_color;
    if (gloss > 0.0) {
        float glare = pow(max(dot(reflect(-light_dir, n), normalize(eye - v_pos)), 0.0), 24.0);
        c += gloss * (s - 0.8) * 5.0 * glare * 255.0 * light_color;  // none in shadow
    }
    f_color = vec4(min(floor(c), vec3(255.0)) / 255.0, 1.0);
    f_id = body;
}
"""

_DEPTH_VERTEX = """
#version 330
uniform mat4 light_mvp;
in vec3 in_pos;
void main() { gl_Position = light_mvp * vec4(in_pos, 1.0); }
"""

_DEPTH_FRAGMENT = """
#version 330
void main() {}
"""


# --- per-context resources -------------------------------------------------------------------------
_SHARED: dict[int, dict] = {}  # id(context) -> programs and textures (the same for every scene)


def _shared(ctx) -> dict:
    got = _SHARED.get(id(ctx))
    if got is not None and got["ctx"] is ctx:
        return got
    import moderngl

    textures = {}
    for name, tex in scene_textures().items():
        h, w = tex.shape[:2]
        t = ctx.texture((w, h), 3, np.ascontiguousarray(tex).tobytes(), alignment=1)
        t.filter = (moderngl.NEAREST, moderngl.NEAREST)
        t.repeat_x = t.repeat_y = True
        textures[name] = t
    got = {
        "ctx": ctx,
        "program": ctx.program(vertex_shader=_VERTEX, fragment_shader=_FRAGMENT),
        "depth_program": ctx.program(vertex_shader=_DEPTH_VERTEX, fragment_shader=_DEPTH_FRAGMENT),
        "textures": textures,
    }
    got["program"]["tex"].value = 0
    got["program"]["shadow_map"].value = 1
    _SHARED[id(ctx)] = got
    return got


def _mat(m: np.ndarray) -> bytes:
    """A row-major (4, 4) matrix as the column-major float32 bytes GLSL reads."""
    return np.ascontiguousarray(np.asarray(m, np.float64).T, dtype=np.float32).tobytes()


TILE_ABOVE = 0.6  # metres: a body wider than this is drawn in tiles of TILE metres of its triangles' centres
TILE = 0.25


def _tiles(vertices: np.ndarray, faces: np.ndarray) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """``faces`` as one part, or for a body wider than ``TILE_ABOVE`` in x or y, as parts of the faces
    whose centres fall in one TILE x TILE cell of the ground, each in its original order; with each
    part's bounding box: (parts, lo (P, 3), hi (P, 3))."""
    if len(faces) == 0:
        return [faces], np.full((1, 3), np.inf), np.full((1, 3), -np.inf)
    if float((vertices[:, :2].max(0) - vertices[:, :2].min(0)).max()) <= TILE_ABOVE:
        corners = vertices[faces.ravel()]  # the box of the faces' corners (a vertex of no face is left out)
        return [faces], corners.min(0, keepdims=True), corners.max(0, keepdims=True)
    a, b, c = (vertices[faces[:, k]] for k in range(3))  # each face's corners (elementwise: 5x a reduce's speed)
    lo, hi = np.minimum(np.minimum(a, b), c), np.maximum(np.maximum(a, b), c)
    cell = np.floor((a[:, :2] + b[:, :2] + c[:, :2]) / (3 * TILE)).astype(np.int64)
    cell -= cell.min(0)
    order = np.argsort(cell[:, 0] * (int(cell[:, 1].max()) + 1) + cell[:, 1], kind="stable")
    key = cell[order]
    starts = np.concatenate([[0], np.flatnonzero(np.any(key[1:] != key[:-1], axis=1)) + 1])
    return (np.split(faces[order], starts[1:]), np.minimum.reduceat(lo[order], starts),
            np.maximum.reduceat(hi[order], starts))


def light_matrix(direction, target, extent: float, z_low: float, z_high: float) -> tuple[np.ndarray, float, float]:
    """Orthographic world -> light clip transform (4, 4) fitted to the box target +- extent (x, y),
    [z_low, z_high] (z), looking along -direction; the depth range it spans and its wider side (metres)."""
    d = np.asarray(direction, float)
    d = d / np.linalg.norm(d)
    up = np.array([0.0, 0.0, 1.0]) if abs(d[2]) < 0.99 else np.array([1.0, 0.0, 0.0])
    f = -d  # the light looks along -d
    s = np.cross(f, up)
    s /= np.linalg.norm(s)
    u = np.cross(s, f)
    t = np.asarray(target, float)
    view = np.eye(4)
    view[0, :3], view[1, :3], view[2, :3] = s, u, -f
    view[:3, 3] = -view[:3, :3] @ t
    xs = [t[0] - extent, t[0] + extent]
    ys = [t[1] - extent, t[1] + extent]
    corners = np.array([[x, y, z, 1.0] for x in xs for y in ys for z in (z_low, z_high)])
    c = corners @ view.T
    lo, hi = c[:, :3].min(0), c[:, :3].max(0)
    near, far = -hi[2] - 0.05, -lo[2] + 0.05  # eye looks down -z: depth = -z
    l, r, b, tp = lo[0], hi[0], lo[1], hi[1]
    ortho = np.array([
        [2 / (r - l), 0, 0, -(r + l) / (r - l)],
        [0, 2 / (tp - b), 0, -(tp + b) / (tp - b)],
        [0, 0, -2 / (far - near), -(far + near) / (far - near)],
        [0, 0, 0, 1.0],
    ])
    return ortho @ view, far - near, max(r - l, tp - b)


class GLBackend:
    """The bodies of one world in vertex buffers of this process's GL context, drawn per view."""

    name = "gl"

    def __init__(self, config: SceneConfig):
        self.config = config
        self.ctx = gl_context(config.gl_device)
        try:
            self._shared = _shared(self.ctx)
        except Exception as e:  # moderngl.Error: a driver that cannot compile or upload what we need
            msg = " ".join(str(e).split()) or type(e).__name__
            raise RendererError(f"the OpenGL context cannot run berrydata's shaders: {msg}; use --renderer tiny") from None
        self._bodies: list[tuple] = []  # (its parts' indices, texture, buffers, gloss, tint or None)
        self._parts: list[tuple] = []  # (vao, whether it casts a shadow) of each body's tiles, in drawing order
        self._lo = self._hi = np.zeros((0, 3))  # (P, 3): each part's bounding box
        self._casters = np.zeros(0, bool)  # (P,): whether each part casts a shadow
        self._depth = None  # (vao, buffers, (P, 2) first index and count of each caster part) of the sun's pass
        self._world_z = None  # (lowest, highest) z of the bodies
        self.cull = True  # draw only the tiles a view can see or be shadowed by (False: all; the same image)
        self._targets: dict[tuple[int, int], tuple] = {}  # (w, h) -> framebuffer and its attachments
        self._shadow = None  # (framebuffer, depth texture)
        self._shadow_key = None
        self._z_high = 0.5
        self._generation = 0

    def info(self) -> dict:
        return context_info(self.ctx)

    # -- bodies -------------------------------------------------------------------------------------
    def _release_bodies(self):
        for vao, _ in self._parts:
            vao.release()
        for _, _, bufs, *_ in self._bodies:
            for b in bufs:
                b.release()
        if self._depth is not None:
            self._depth[0].release()
            for b in self._depth[1]:
                b.release()
            self._depth = None
        self._bodies, self._parts = [], []

    def set_bodies(self, bodies: list[Body], top: float | None = None) -> list[int]:
        """Replace the world's bodies (buffers of the previous ones are released); returns their ids.
        ``top``: the height the sun's depth map spans up to (None: its highest caster's; a row built for
        its views alone gives the top of every plant it left out too, so that its shadows are theirs).

        A body wider than ``TILE_ABOVE`` metres (a row of plants, a long bed) is drawn in tiles of its
        triangles (``_tiles``), each with its bounding box, so that a view draws only the tiles its
        frustum can reach (``camera.frustum_box``) and the sun's map only those that can shadow what it sees."""
        self._release_bodies()
        self._shadow_key = None
        self._generation += 1
        ctx, prog, dprog = self.ctx, self._shared["program"], self._shared["depth_program"]
        z_high = -math.inf
        los, his = [], []
        # the sun's pass draws every caster from one buffer of positions and one of indices, a run of
        # consecutive parts in one call: the same triangles in the same order as a call a part
        d_pos, d_idx, d_ranges, d_base, d_first = [], [], [], 0, 0
        for b, normals in zip(bodies, vertex_normals_many([b.mesh for b in bodies])):
            m = b.mesh
            verts = np.asarray(m.vertices, np.float64)
            v = np.hstack([verts, normals, m.visual.uv]).astype(np.float32)
            vbo = ctx.buffer(v.tobytes())
            bufs, first = [vbo], len(self._parts)
            tiles, lo, hi = _tiles(verts, np.asarray(m.faces))
            for faces in tiles:
                ibo = ctx.buffer(np.ascontiguousarray(faces, dtype=np.int32).tobytes())
                vao = ctx.vertex_array(prog, [(vbo, "3f 3f 2f", "in_pos", "in_normal", "in_uv")], index_buffer=ibo,
                                       index_element_size=4)
                self._parts.append((vao, b.caster))
                bufs.append(ibo)
                if b.caster:
                    d_idx.append(np.asarray(faces, np.int64).ravel() + d_base)
                d_ranges.append((d_first, faces.size if b.caster else 0))
                d_first += faces.size if b.caster else 0
            if b.caster:
                d_pos.append(v[:, :3])
                d_base += len(v)
            los.append(lo)
            his.append(hi)
            if b.caster and not b.ground:  # the bed is long: the map's depth range is fitted to the plant
                z_high = max(z_high, float(m.vertices[:, 2].max()))
            tint = None if tuple(b.tint) == (1.0, 1.0, 1.0) else tuple(float(x) for x in b.tint)
            self._bodies.append((range(first, len(self._parts)), b.texture, bufs, float(b.gloss), tint))
        if d_idx:
            pos = ctx.buffer(np.ascontiguousarray(np.concatenate(d_pos)).tobytes())
            idx = ctx.buffer(np.concatenate(d_idx).astype(np.int32).tobytes())
            self._depth = (ctx.vertex_array(dprog, [(pos, "3f", "in_pos")], index_buffer=idx, index_element_size=4),
                           [pos, idx], np.array(d_ranges, np.int64).reshape(-1, 2))
        self._lo = np.concatenate(los) if los else np.zeros((0, 3))
        self._hi = np.concatenate(his) if his else np.zeros((0, 3))
        self._casters = np.array([c for _, c in self._parts], bool)
        self._z_high = float(top) if top is not None else z_high if math.isfinite(z_high) else 0.5
        finite = np.isfinite(self._lo[:, 2])
        self._world_z = (float(self._lo[finite, 2].min()), float(self._hi[finite, 2].max())) if finite.any() else None
        return list(range(len(bodies)))

    # -- drawing ------------------------------------------------------------------------------------
    def _release_targets(self):
        for fbo, *atts in self._targets.values():
            fbo.release()
            for a in atts:
                a.release()
        self._targets = {}

    def _target(self, w: int, h: int):
        got = self._targets.get((w, h))
        if got is None:
            self._release_targets()  # one size at a time: nothing grows when sizes change
            ctx = self.ctx
            color = ctx.renderbuffer((w, h), 4)
            ids = ctx.renderbuffer((w, h), 1, dtype="i4")
            depth = ctx.depth_renderbuffer((w, h))
            got = (ctx.framebuffer(color_attachments=[color, ids], depth_attachment=depth), color, ids, depth)
            self._targets[(w, h)] = got
        return got

    def _shadow_pass(self, lighting: Lighting, target, view_box) -> tuple[bytes, float, float]:
        """Draw the casters' depth from the sun: those whose box meets the region that can shadow
        ``view_box`` (``camera.sun_swept_box``; all where it is None). Reused while the plant and the sun stay and
        the map drawn holds every caster this view needs; under the same sun, a view that needs one the map
        left out redraws it with every caster (an episode redraws it once at most)."""
        import moderngl

        cfg = self.config
        m, depth_range, side = light_matrix(lighting.direction, target, cfg.shadow_extent, -cfg.bed_height - 0.01,
                                            self._z_high + 0.01)
        key = (self._generation, tuple(lighting.direction), tuple(target))
        box = None if view_box is None else sun_swept_box(view_box, lighting.direction, self._world_z[1],
                                                        4.0 * side / cfg.shadow_map_size)
        need = frozenset(np.flatnonzero(self._casters & boxes_meet(self._lo, self._hi, box)).tolist())
        if self._shadow is None:
            tex = self.ctx.depth_texture((cfg.shadow_map_size, cfg.shadow_map_size))
            tex.compare_func = "<="
            tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
            tex.repeat_x = tex.repeat_y = False
            self._shadow = (self.ctx.framebuffer(depth_attachment=tex), tex)
        mb = _mat(m)
        same = self._shadow_key is not None and self._shadow_key[0] == key
        if same and not need <= self._shadow_key[1]:  # the same sun, another reach (an episode's moving camera):
            need = frozenset(np.flatnonzero(self._casters).tolist())  # every caster, so one redraw at most
        if not same or not need <= self._shadow_key[1]:
            fbo, _ = self._shadow
            fbo.use()
            fbo.clear(depth=1.0)
            self.ctx.disable(moderngl.CULL_FACE)
            self.ctx.enable(moderngl.DEPTH_TEST)
            self._shared["depth_program"]["light_mvp"].write(mb)
            vao, _, ranges = self._depth if need else (None, None, None)
            run = None  # [first, count] of the run of consecutive parts being gathered
            for k in sorted(need):
                first, count = (int(x) for x in ranges[k])
                if run is not None and first == run[0] + run[1]:
                    run[1] += count
                    continue
                if run is not None:
                    vao.render(moderngl.TRIANGLES, vertices=run[1], first=run[0])
                run = [first, count]
            if run is not None:
                vao.render(moderngl.TRIANGLES, vertices=run[1], first=run[0])
            self._shadow_key = (key, need)
        return mb, depth_range, side / cfg.shadow_map_size

    def draw(self, camera: Camera, lighting: Lighting) -> tuple[np.ndarray, np.ndarray]:
        """RGB (H, W, 3) uint8 without noise and body ids (H, W) int32 (-1 = sky)."""
        import moderngl

        cfg = self.config
        ctx, prog, textures = self.ctx, self._shared["program"], self._shared["textures"]
        w, h = camera.size
        shadows = cfg.shadows and bool(self._bodies)
        view = np.array(camera.gl_view_matrix(), float).reshape(4, 4).T
        proj = np.array(camera.gl_projection_matrix(), float).reshape(4, 4).T
        view_box = None if self._world_z is None or not self.cull else frustum_box(proj @ view, *self._world_z)
        if shadows:
            light_mvp, depth_range, texel = self._shadow_pass(lighting, camera.config.target, view_box)  # texel: metres
            prog["bias_const"].value = 1.0 * texel / depth_range
            prog["bias_slope"].value = 2.0 * texel / depth_range
            prog["light_mvp"].write(light_mvp)
            self._shadow[1].use(location=1)
        fbo = self._target(w, h)[0]
        fbo.use()
        fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)  # ids 0: the sky (all-zero clear: exact for the int attachment too)
        ctx.enable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
        ctx.front_face = "ccw"
        ctx.cull_face = "back"
        prog["mvp"].write(_mat(proj @ view))
        prog["light_dir"].value = tuple(float(x) for x in lighting.direction)
        prog["light_color"].value = tuple(float(x) for x in lighting.color)
        prog["coeffs"].value = (lighting.ambient, lighting.diffuse, lighting.specular)
        prog["cloud"].value = float(lighting.cloud)
        prog["shadows"].value = int(shadows)
        prog["eye"].value = tuple(float(x) for x in camera.position)
        seen = boxes_meet(self._lo, self._hi, view_box)  # a tile out of the frustum draws no pixel
        for i, (parts, texture, _, gloss, tint) in enumerate(self._bodies):
            if not seen[parts.start:parts.stop].any():
                continue
            textures[texture].use(location=0)
            prog["body"].value = i + 1
            prog["gloss"].value = gloss * (1.0 - lighting.cloud)  # no glare from a hidden sun
            prog["tinted"].value = int(tint is not None)
            if tint is not None:
                prog["tint"].value = tint
            for k in parts:
                if seen[k]:
                    self._parts[k][0].render(moderngl.TRIANGLES)
        rgba = np.frombuffer(fbo.read(components=4, attachment=0, alignment=1), np.uint8).reshape(h, w, 4)
        ids = np.frombuffer(fbo.read(components=1, attachment=1, dtype="i4", alignment=1), np.int32).reshape(h, w)
        seg = ids[::-1] - 1
        rgb = np.ascontiguousarray(rgba[::-1, :, :3])
        rgb[seg < 0] = 255  # the sky: TinyRenderer's white (a clear colour would clear the ids too)
        return rgb, np.ascontiguousarray(seg, dtype=np.int32)

    def close(self) -> None:
        """Release this world's buffers and framebuffers (the context and its textures stay for the process)."""
        self._release_bodies()
        self._release_targets()
        if self._shadow is not None:
            self._shadow[0].release()
            self._shadow[1].release()
            self._shadow = None
