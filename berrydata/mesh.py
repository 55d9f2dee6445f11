"""Procedural meshes and textures of the plant and the world (trimesh + numpy, nothing downloaded).

Every builder returns a ``trimesh.Trimesh`` in local coordinates (metres) whose
``visual.uv`` (N, 2) addresses a texture atlas; textures are ``(H, W, 3) uint8`` RGB arrays in
*v-up* order (row 0 is v = 0, the OpenGL convention pybullet uses; flip before writing a PNG).

(~480 lines: one builder per plant part and its texture, kept together because they share one atlas
layout; split them only with the atlas.)

Atlases:
* the berry atlas of one stage: flesh with achenes for v in [0, 0.8], calyx green above 0.85;
* the plant atlas: leaf top, leaf underside, stem and crown in four quadrants (``PLANT_REGIONS``).

Triangle budget (TinyRenderer's cost grows with it): a berry ~ 450 triangles, a leaflet 96
(both sides), a petiole 50; a plant of 10 berries and 40 leaf stems ~ 20 k triangles.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import trimesh
from trimesh.visual import TextureVisuals

from .plant import STAGES, Berry, Plant, quat_to_matrix

__all__ = [
    "PLANT_REGIONS",
    "berry_mesh",
    "leaflet_mesh",
    "tube_mesh",
    "crown_mesh",
    "plant_static_mesh",
    "berry_world_mesh",
    "berry_world_meshes",
    "merge",
    "berry_texture",
    "plant_texture",
    "dirt_texture",
    "mulch_texture",
    "leaf_look_texture",
    "box_mesh",
    "quad_mesh",
    "disc_mesh",
]

#: Quadrants of the plant atlas: (u0, v0, u1, v1).
PLANT_REGIONS = {
    "leaf_top": (0.0, 0.0, 0.5, 0.5),
    "leaf_bottom": (0.5, 0.0, 1.0, 0.5),
    "stem": (0.0, 0.5, 0.5, 1.0),
    "crown": (0.5, 0.5, 1.0, 1.0),
}
BERRY_FLESH_V = (0.0, 0.8)
BERRY_CALYX_V = (0.86, 0.99)


@functools.lru_cache(maxsize=1)
def _no_material():
    """trimesh's empty material, made once (it would build a new image for each mesh: 0.2 ms, a third of a
    berry's mesh): the atlases are the renderers' (``scene.scene_textures``), the meshes carry only uv."""
    from trimesh.visual.material import empty_material

    return empty_material()


def _mesh(vertices, faces, uv) -> trimesh.Trimesh:
    m = trimesh.Trimesh(np.asarray(vertices, float), np.asarray(faces, np.int64), process=False)
    m.visual = TextureVisuals(uv=np.asarray(uv, float), material=_no_material())
    return m


def vertex_normals(m: trimesh.Trimesh) -> np.ndarray:
    """``m.vertex_normals`` as trimesh computes it (each face's unit normal weighted by the angle of its
    corner at the vertex, summed per vertex, unitized: ``trimesh.geometry.weighted_vertex_normals``), the
    same numbers (tested), summed by ``np.bincount`` instead of through a sparse matrix and caches:
    ~2x faster on a plant's meshes."""
    V, F = np.asarray(m.vertices, np.float64), np.asarray(m.faces)
    if len(F) == 0:
        return m.vertex_normals
    return _weighted_normals(V, F)


def vertex_normals_many(ms: list) -> list[np.ndarray]:
    """``vertex_normals`` of each mesh of ``ms``, computed in one pass over all of them (a vertex's
    normal is of its own faces alone, summed in their order: the same numbers as one mesh at a time,
    tested; one numpy pass instead of one a body: a field world's normals cost about the same either way,
    their big bodies dominate, docs/experiments/2026-12-20-same-data-faster.md)."""
    with_faces = [i for i, m in enumerate(ms) if len(m.faces)]
    out = [None if len(m.faces) else m.vertex_normals for m in ms]
    if with_faces:
        Vs = [np.asarray(ms[i].vertices, np.float64) for i in with_faces]
        sizes = np.array([len(v) for v in Vs])
        offsets = np.cumsum(sizes) - sizes
        F = np.concatenate([np.asarray(ms[i].faces) + o for i, o in zip(with_faces, offsets)])
        normals = _weighted_normals(np.concatenate(Vs), F)
        for i, part in zip(with_faces, np.split(normals, np.cumsum(sizes)[:-1])):
            out[i] = part
    return out


def _weighted_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    tri = V[F]
    vec = tri[:, 1:] - tri[:, :2]  # trimesh.triangles.cross: (b - a) x (c - b)
    a, b = vec[:, 0], vec[:, 1]
    crosses = np.stack([a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1], a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                        a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]], 1)
    unit, valid = trimesh.util.unitize(crosses, check_valid=True)
    normals = unit if valid.all() else np.zeros((len(F), 3))
    if not valid.all():
        normals[valid] = unit
    angles = trimesh.triangles.angles(tri)
    ok = trimesh.util.diagonal_dot(normals, normals) > 0.5
    if not ok.all():
        F, normals, angles = F[ok], normals[ok], angles[ok]
    if not angles.all():
        weight = np.bincount(F.ravel(), weights=angles.ravel(), minlength=len(V))
        angles = np.where(weight[F] > 0.0, angles, 1.0)
    terms = normals[:, None, :] * angles[:, :, None]  # (F, 3 corners, 3)
    idx = F.ravel()
    summed = np.stack([np.bincount(idx, weights=terms[:, :, k].ravel(), minlength=len(V)) for k in range(3)], 1)
    return trimesh.util.unitize(summed)


def _region_uv(region, u, v):
    u0, v0, u1, v1 = PLANT_REGIONS[region] if isinstance(region, str) else region
    # keep half a texel-ish margin away from the quadrant borders
    mu, mv = 0.02 * (u1 - u0), 0.02 * (v1 - v0)
    return np.stack([u0 + mu + (u1 - u0 - 2 * mu) * np.asarray(u), v0 + mv + (v1 - v0 - 2 * mv) * np.asarray(v)], -1)


def merge(meshes) -> trimesh.Trimesh:
    """Concatenate textured meshes that share one atlas (keeps uv, no vertex merging)."""
    verts, faces, uvs, off = [], [], [], 0
    for m in meshes:
        verts.append(m.vertices)
        faces.append(m.faces + off)
        uvs.append(m.visual.uv)
        off += len(m.vertices)
    return _mesh(np.concatenate(verts), np.concatenate(faces), np.concatenate(uvs))


def reordered(mesh: trimesh.Trimesh, face_order: np.ndarray) -> trimesh.Trimesh:
    """The same mesh with its triangles in ``face_order`` (renderers draw them in that order)."""
    return _mesh(mesh.vertices, mesh.faces[np.asarray(face_order)], mesh.visual.uv)


def transformed(mesh: trimesh.Trimesh, R: np.ndarray, t) -> trimesh.Trimesh:
    """A copy of ``mesh`` rotated by R (3, 3) and translated by t (3,)."""
    return _mesh(mesh.vertices @ np.asarray(R).T + np.asarray(t), mesh.faces, mesh.visual.uv)


# ---------------------------------------------------------------------------------------------
# berries
# ---------------------------------------------------------------------------------------------
def berry_mesh(radius: float, elongation: float = 1.2, shoulder: float = 0.32, n_around: int = 16,
               n_along: int = 12, n_sepals: int = 8) -> trimesh.Trimesh:
    """A conical strawberry with a calyx of sepals, local z up (calyx at +z, tip at -z).

    The mesh is translated and scaled so that its bounding sphere is centred at the origin with
    radius ``radius`` metres exactly: the berry's annotated sphere is this sphere.
    ``elongation`` is length / width, ``shoulder`` in (0, 1) where along the axis it is widest.
    """
    return _mesh(*_berry_arrays(radius, elongation, shoulder, n_around, n_along, n_sepals))


@functools.lru_cache(maxsize=8)
def _berry_grid(n_around: int, n_along: int):
    """What every berry's flesh shares: ring parameters s, angles, uv and the quads' faces (read-only)."""
    s = np.linspace(0.0, 1.0, n_along + 1)
    ang = np.linspace(0.0, 2 * math.pi, n_around + 1)  # duplicated seam for the texture
    vv = BERRY_FLESH_V[1] - (BERRY_FLESH_V[1] - BERRY_FLESH_V[0]) * s
    uvs = np.stack([np.tile(ang / (2 * math.pi), n_along + 1), np.repeat(vv, n_around + 1)], 1)
    w = n_around + 1
    i, k = np.meshgrid(np.arange(n_along), np.arange(n_around), indexing="ij")
    a0, a1 = i * w + k, i * w + k + 1
    b0, b1 = a0 + w, a1 + w
    # outward-facing, counter-clockwise seen from outside
    faces = np.stack([np.stack([a0, b0, b1], -1), np.stack([a0, b1, a1], -1)], 2).reshape(-1, 3)
    out = (s, ang, np.cos(ang)[None, :], np.sin(ang)[None, :], uvs, faces)
    for a in out:
        a.setflags(write=False)
    return out


def _berry_arrays(radius, elongation, shoulder, n_around, n_along, n_sepals):
    """``berry_mesh``'s vertices (V, 3), faces (F, 3) and uv (V, 2), as plain arrays."""
    V, F, uv = _berry_shape(elongation, shoulder, n_around, n_along, n_sepals)
    return _berry_sized(V, _sphere_centre(V), radius), F, uv


def _berry_sized(V: np.ndarray, centre: float, radius: float) -> np.ndarray:
    """A berry's vertices moved so that its bounding sphere (centred at height ``centre``) is at the origin,
    and scaled to ``radius``."""
    V = V - np.array([0.0, 0.0, centre])
    V *= radius / np.sqrt((V ** 2).sum(1)).max()
    return V


def _berry_shape(elongation, shoulder, n_around, n_along, n_sepals):
    """A berry of width 1, its top at +length / 2, before ``_berry_sized``: vertices, faces and uv."""
    s, ang, cos_a, sin_a, uvs, faces = _berry_grid(n_around, n_along)
    # rounded shoulders (a quarter ellipse) down to ``shoulder``, then a convex taper to the tip
    top = np.sqrt(np.clip(1.0 - (1.0 - s / shoulder) ** 2, 0.0, 1.0))
    bottom = 1.0 - np.clip((s - shoulder) / (1.0 - shoulder), 0.0, 1.0) ** 1.7
    prof = np.where(s <= shoulder, top, bottom)
    prof[-1] = 0.0
    width = 1.0
    length = elongation * width
    rho = 0.5 * width * prof  # radius of each ring
    z = 0.5 * length - length * s  # top at +L/2, tip at -L/2
    # rings along the axis (poles included as degenerate rings), vertices ring-major
    verts = np.stack([(rho[:, None] * cos_a).ravel(), (rho[:, None] * sin_a).ravel(), np.repeat(z, n_around + 1)], 1)
    # drop degenerate triangles at the poles
    tri = verts[faces]
    area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    flesh_f = faces[area > 1e-12]
    # Calyx: a star of thin sepals from a small cap over the top, lying on the shoulders, both sides.
    sep_v, sep_f, sep_uv = [], [], []
    cap_r = 0.14 * width
    z_top = z[0]

    def surf(i, phi, lift):
        r = rho[i] * (1 + lift)
        return [r * math.cos(phi), r * math.sin(phi), z[i] + lift * 0.1 * length]

    cv0, cv1 = BERRY_CALYX_V
    for j in range(n_sepals):
        phi0 = 2 * math.pi * j / n_sepals
        half = math.pi / n_sepals * 0.45
        i_tip = 3 if j % 2 else 2  # sepals of two lengths
        base_l = [0.9 * cap_r * math.cos(phi0 - 2 * half), 0.9 * cap_r * math.sin(phi0 - 2 * half), z_top + 0.01 * length]
        base_r = [0.9 * cap_r * math.cos(phi0 + 2 * half), 0.9 * cap_r * math.sin(phi0 + 2 * half), z_top + 0.01 * length]
        mid_l = surf(1, phi0 - half, 0.1)
        mid_r = surf(1, phi0 + half, 0.1)
        tip = surf(min(i_tip, n_along - 1), phi0, 0.06)
        o = len(sep_v)
        sep_v += [base_l, base_r, mid_l, mid_r, tip]
        sep_uv += [[0.1, cv0], [0.3, cv0], [0.1, 0.5 * (cv0 + cv1)], [0.3, 0.5 * (cv0 + cv1)], [0.2, cv1]]
        for f in ([0, 2, 1], [1, 2, 3], [2, 4, 3]):
            sep_f.append([o + f[0], o + f[1], o + f[2]])
    # the cap over the top pole, where the stem enters
    o = len(sep_v)
    sep_v.append([0.0, 0.0, z_top + 0.03 * length])
    sep_uv.append([0.5, cv1])
    for k in range(8):
        t = 2 * math.pi * k / 8
        sep_v.append([cap_r * math.cos(t), cap_r * math.sin(t), z_top + 0.012 * length])
        sep_uv.append([0.5 + 0.1 * math.cos(t), 0.5 * (cv0 + cv1)])
    for k in range(8):
        sep_f.append([o, o + 1 + k, o + 1 + (k + 1) % 8])
    # the flesh, the calyx and its back side with vertices of its own (each side its own normals)
    sv, sf, suv = np.asarray(sep_v, float), np.asarray(sep_f, np.int64), np.asarray(sep_uv, float)
    n0, n1 = len(verts), len(verts) + len(sv)
    V = np.concatenate([verts, sv, sv])
    F = np.concatenate([flesh_f, sf + n0, sf[:, ::-1] + n1])
    uv = np.concatenate([uvs, suv, suv])
    return V, F, uv


def _sphere_centre(V: np.ndarray) -> float:
    """The height on the z axis that minimises the largest distance to the vertices ``V`` (N, 3): the
    bounding sphere's centre of a berry, by a ternary search of 60 steps."""
    return _sphere_centres([V])[0]


def _sphere_centres(Vs: list) -> list[float]:
    """``_sphere_centre`` of each vertex array of ``Vs``, the searches run side by side: each step's
    arithmetic is the same float64 operations on each berry's numbers (its candidates padded with -inf,
    which no maximum takes), so each result is the one-at-a-time search's, bit for bit (tested)."""
    cands, los, his = [], [], []
    for V in Vs:
        z, far, lo, hi = _centre_candidates(V)
        cands.append((z, far))
        los.append(lo)
        his.append(hi)
    width = max(len(z) for z, _ in cands)
    Z = np.zeros((len(Vs), width))
    Fr = np.full((len(Vs), width), -np.inf)
    for i, (z, far) in enumerate(cands):
        Z[i, :len(z)], Fr[i, :len(z)] = z, far
    lo, hi = np.array(los, np.float64), np.array(his, np.float64)
    for _ in range(60):  # the farthest-vertex distance is convex in the centre height: ternary search
        m1, m2 = lo + (hi - lo) / 3, hi - (hi - lo) / 3
        d1, d2 = Z - m1[:, None], Z - m2[:, None]
        left = (Fr + d1 * d1).max(1) < (Fr + d2 * d2).max(1)
        lo, hi = np.where(left, lo, m1), np.where(left, m2, hi)
    return (0.5 * (lo + hi)).tolist()


def _centre_candidates(V: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float]:
    """The vertices of ``V`` that can be the farthest from a centre on the z axis in [lo, hi] (their
    heights and squared distances from the axis), and lo and hi (the lowest and highest vertex)."""
    rr = V[:, 0] ** 2 + V[:, 1] ** 2
    lo, hi = V[:, 2].min(), V[:, 2].max()
    # The search below sees only the vertices that can be the farthest from a centre in [lo, hi], and finds
    # what it finds over all of them, bit for bit: at one height only the one farthest from the axis (the
    # sum's rounding is monotonic), and of those none that another beats by more than 1e-9 at both ends
    # (the squared distances differ by a line in the centre's height; rounding errs by ~1e-16)
    zs, first = np.unique(V[:, 2], return_inverse=True)
    far = np.full(len(zs), -np.inf)
    np.maximum.at(far, first, rr)
    ends = far[:, None] + (zs[:, None] - np.array([lo, hi])[None]) ** 2  # (K, 2)
    beaten = ((ends[None, :, 0] > ends[:, None, 0] + 1e-9) & (ends[None, :, 1] > ends[:, None, 1] + 1e-9)).any(1)
    return zs[~beaten], far[~beaten], float(lo), float(hi)


def berry_world_mesh(berry: Berry, n_around: int = 16, n_along: int = 12) -> trimesh.Trimesh:
    """The berry's mesh in world coordinates (metres)."""
    return berry_world_meshes([berry], n_around, n_along)[0]


def berry_world_meshes(berries: list[Berry], n_around: int = 16, n_along: int = 12) -> list[trimesh.Trimesh]:
    """``berry_world_mesh`` of each berry, their bounding spheres found side by side (``_sphere_centres``):
    the same meshes, bit for bit; a field row's berries in 0.44-0.51 ms a berry against 0.70 one at a time
    (docs/experiments/2026-12-24-field-collection-exact.md)."""
    if not berries:
        return []
    shapes = [_berry_shape(b.shape[0], b.shape[1], n_around, n_along, 8) for b in berries]
    centres = _sphere_centres([V for V, _, _ in shapes])
    out = []
    for b, (V, F, uv), c in zip(berries, shapes, centres):
        V = _berry_sized(V, c, b.radius)
        out.append(_mesh(V @ np.asarray(quat_to_matrix(b.orientation)).T + np.asarray(b.center), F, uv))
    return out


# ---------------------------------------------------------------------------------------------
# leaves, stems, crown
# ---------------------------------------------------------------------------------------------
def _leaflet_template(n_teeth: int, width_ratio: float):
    """Unit-length leaflet: flat vertices (V, 3), faces (F, 3) facing +z, uv (V, 2) in [0, 1]."""
    n = 2 * n_teeth
    x = np.linspace(0.0, 1.0, n + 1)
    half_w = 0.5 * width_ratio * np.sin(np.pi * x ** 0.85) ** 0.8  # ovate outline, broadest past the middle
    tooth = np.where(np.arange(n + 1) % 2 == 1, 1.0, 0.86)  # serration: tooth tips and notches
    tooth[0] = tooth[-1] = 1.0
    edge = half_w * tooth
    side = np.array([-1.0, 0.0, 1.0])
    yy = (edge[:, None] * side[None, :]).ravel()
    xx = np.repeat(x, 3)
    V = np.stack([xx, yy, np.zeros_like(xx)], 1)
    uv = np.stack([xx, 0.5 + 0.5 * yy / (0.5 * width_ratio)], 1)
    faces = []
    for i in range(n):
        for j in range(2):
            a0, a1 = 3 * i + j, 3 * i + j + 1
            b0, b1 = 3 * (i + 1) + j, 3 * (i + 1) + j + 1
            faces += [[a0, b0, b1], [a0, b1, a1]]  # counter-clockwise seen from +z
    faces = np.asarray(faces)
    tri = V[faces]
    area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    return V, faces[area > 1e-14], uv


def leaflets_mesh(lengths, curls, rotations, origins, droop: float = 0.15, n_teeth: int = 7,
                  width_ratio: float = 0.72) -> trimesh.Trimesh:
    """Many serrated ovate leaflets at once, both sides, merged (one template, batched numpy).

    Each leaflet: base at its origin (3,), blade along its local +x, normal +z, rotated by its
    rotation (3, 3); length metres; ``curl`` folds the blade along the midrib (radians, cupped up);
    ``droop`` bends it down along its length (radians at the tip). 96 triangles a leaflet.
    """
    V0, F0, uv0 = _leaflet_template(n_teeth, width_ratio)
    L = len(lengths)
    lengths = np.asarray(lengths, float).reshape(L, 1)
    V = np.repeat(V0[None], L, axis=0) * lengths[..., None]  # (L, V, 3)
    V[..., 2] += np.abs(V[..., 1]) * np.tan(np.asarray(curls, float))[:, None]
    ang = droop * V0[None, :, 0] ** 2  # same for every leaflet
    xr = V[..., 0] * np.cos(ang) + V[..., 2] * np.sin(ang)
    zr = -V[..., 0] * np.sin(ang) + V[..., 2] * np.cos(ang)
    V[..., 0], V[..., 2] = xr, zr
    V = np.einsum("lij,lvj->lvi", np.asarray(rotations, float), V) + np.asarray(origins, float)[:, None, :]
    nv = len(V0)
    offsets = (np.arange(L) * nv)[:, None, None]
    faces = (F0[None] + offsets).reshape(-1, 3)
    verts = V.reshape(-1, 3)
    uv = np.tile(uv0, (L, 1))
    top = _mesh(verts, faces, _region_uv("leaf_top", uv[:, 0], uv[:, 1]))
    bottom = _mesh(verts, faces[:, ::-1], _region_uv("leaf_bottom", uv[:, 0], uv[:, 1]))
    return merge([top, bottom])


def leaflet_mesh(length: float, width_ratio: float = 0.72, n_teeth: int = 7, curl: float = 0.3,
                 droop: float = 0.15) -> trimesh.Trimesh:
    """One serrated ovate leaflet, both sides, base at the origin, blade along +x, normal +z."""
    return leaflets_mesh([length], [curl], [np.eye(3)], [np.zeros(3)], droop, n_teeth, width_ratio)


def tubes_mesh(paths, radius: float, sides: int = 5, region="stem") -> trimesh.Trimesh:
    """Tubes of ``radius`` metres along polylines ``paths`` (T, M, 3) of equal length, open ends, merged.

    The cross-section frame is carried along each curve by parallel transport (batched over T).
    """
    P = np.asarray(paths, float)
    if P.ndim == 2:
        P = P[None]
    T, M, _ = P.shape
    tan = np.gradient(P, axis=1)
    tan /= np.linalg.norm(tan, axis=2, keepdims=True) + 1e-12
    ref = np.where(np.abs(tan[:, :1, 2:3]) < 0.9, np.array([[[0.0, 0.0, 1.0]]]), np.array([[[1.0, 0.0, 0.0]]]))[:, 0]
    n1 = np.cross(tan[:, 0], ref)
    ang = 2 * math.pi * np.arange(sides + 1) / sides
    rings = np.empty((T, M, sides + 1, 3))
    for i in range(M):
        if i:
            n1 = np.cross(tan[:, i], np.cross(n1, tan[:, i]))  # parallel transport
        n1 /= np.linalg.norm(n1, axis=1, keepdims=True) + 1e-12
        n2 = np.cross(tan[:, i], n1)
        rings[:, i] = P[:, i, None, :] + radius * (np.cos(ang)[None, :, None] * n1[:, None, :]
                                                    + np.sin(ang)[None, :, None] * n2[:, None, :])
    w = sides + 1
    i, k = np.meshgrid(np.arange(M - 1), np.arange(sides), indexing="ij")
    a0, a1 = i * w + k, i * w + k + 1
    b0, b1 = a0 + w, a1 + w
    # (n2 = t x n1 turns counter-clockwise about the tangent: these windings face outward)
    F0 = np.concatenate([np.stack([a0, a1, b1], -1).reshape(-1, 3), np.stack([a0, b1, b0], -1).reshape(-1, 3)])
    nv = M * w
    faces = (F0[None] + (np.arange(T) * nv)[:, None, None]).reshape(-1, 3)
    uu, vv = np.meshgrid(np.arange(w) / sides, np.arange(M) / max(1, M - 1))
    uv = np.tile(np.stack([uu.ravel(), vv.ravel()], 1), (T, 1))
    return _mesh(rings.reshape(-1, 3), faces, _region_uv(region, uv[:, 0], uv[:, 1]))


def tube_mesh(path: np.ndarray, radius: float, sides: int = 5, region="stem") -> trimesh.Trimesh:
    """A tube of ``radius`` metres along a polyline ``path`` (M, 3), open ends."""
    return tubes_mesh(np.asarray(path, float)[None], radius, sides, region)


def crown_mesh(height: float, radius: float = 0.022, sides: int = 10) -> trimesh.Trimesh:
    """The crown: a squat cone from the bed to ``height`` metres."""
    path = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.5 * height], [0.0, 0.0, height]])
    m = tube_mesh(path, radius, sides, region="crown")
    V = m.vertices.copy()
    V[:, :2] *= (1.0 - 0.55 * (V[:, 2:3] / height))  # taper
    top = np.array([[0.0, 0.0, height * 1.05]])
    ring = np.arange(2 * (sides + 1), 3 * (sides + 1))
    cap_f = [[len(V), ring[k], ring[k + 1]] for k in range(sides)]
    V = np.vstack([V, top])
    uv = np.vstack([m.visual.uv, _region_uv("crown", [0.5], [0.5])])
    return _mesh(V, np.vstack([m.faces, cap_f]), uv)


def _leaflet_rotation(yaw: float, pitch: float, roll: float) -> np.ndarray:
    cy, sy = math.cos(yaw), math.sin(yaw)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cr, sr = math.cos(roll), math.sin(roll)
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return Rz @ Ry @ Rx


def plant_static_mesh(plant: Plant, leaflet_size: float, look: int | None = None) -> trimesh.Trimesh | None:
    """Everything of the plant but the berries, merged into one mesh (world metres, plant atlas); with
    ``look`` (``plant.LEAF_LOOKS``), only the leaf stems of that look, and for look 0 the crowns, the
    berries' stems and the runners besides (None: no leaf of that look)."""
    stems = plant.leaf_stems if look is None else [s for s in plant.leaf_stems if s.look == look]
    if look and not stems:
        return None
    parts = []
    if not look:
        crown = crown_mesh(plant.crown_height)
        parts = [crown if (x, y) == (0.0, 0.0) else transformed(crown, np.eye(3), (x, y, 0.0)) for x, y in plant.crowns]
    lengths, curls, rots, origins = [], [], [], []
    for stem in stems:
        for (yaw, pitch, roll, scale), curl in zip(stem.leaflets, stem.curl):
            lengths.append(leaflet_size * scale)
            curls.append(curl)
            rots.append(_leaflet_rotation(yaw, pitch, roll))
            origins.append(stem.path[-1])
    for group, radius, sides in (([s.path for s in stems], 0.0018, 5), ([b.stem for b in plant.berries] if not look else [], 0.0012, 4),
                                 (list(plant.runners) if not look else [], 0.0016, 5)):
        by_len: dict[int, list] = {}
        for path in group:
            by_len.setdefault(len(path), []).append(path)
        for paths in by_len.values():
            parts.append(tubes_mesh(np.stack(paths), radius, sides))
    if lengths:
        parts.append(leaflets_mesh(lengths, curls, rots, origins))
    return merge(parts)


# ---------------------------------------------------------------------------------------------
# world
# ---------------------------------------------------------------------------------------------
def quad_mesh(size_x: float, size_y: float, z: float, uv_repeat: float = 1.0) -> trimesh.Trimesh:
    """A horizontal rectangle centred on the origin at height z, facing +z."""
    hx, hy = size_x / 2, size_y / 2
    V = [[-hx, -hy, z], [hx, -hy, z], [hx, hy, z], [-hx, hy, z]]
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float) * uv_repeat
    return _mesh(V, [[0, 1, 2], [0, 2, 3]], uv)


def disc_mesh(radius: float, z: float, sides: int = 16, uv_scale: float = 1.0) -> trimesh.Trimesh:
    """A horizontal disc of ``radius`` metres at height z, facing +z."""
    a = np.linspace(0.0, 2 * math.pi, sides, endpoint=False)
    V = np.vstack([[0.0, 0.0, z], np.stack([radius * np.cos(a), radius * np.sin(a), np.full(sides, z)], 1)])
    F = [[0, 1 + k, 1 + (k + 1) % sides] for k in range(sides)]
    uv = 0.5 + 0.5 * uv_scale * V[:, :2] / radius
    return _mesh(V, F, uv)


def box_mesh(size_x: float, size_y: float, top: float, bottom: float, slope: float,
             with_top: bool = True) -> trimesh.Trimesh:
    """A raised bed: flat top at ``top`` (left out with ``with_top=False``), sides sloping out by ``slope``
    metres down to ``bottom``."""
    hx, hy = size_x / 2, size_y / 2
    V = [[-hx, -hy, top], [hx, -hy, top], [hx, hy, top], [-hx, hy, top],
         [-hx, -hy - slope, bottom], [hx, -hy - slope, bottom], [hx, hy + slope, bottom], [-hx, hy + slope, bottom]]
    F = [[0, 1, 2], [0, 2, 3],  # top
         [4, 5, 1], [4, 1, 0],  # -y side
         [3, 2, 6], [3, 6, 7]]  # +y side
    uv = [[0, 0.3], [4, 0.3], [4, 0.7], [0, 0.7], [0, 0], [4, 0], [4, 1], [0, 1]]
    return _mesh(V, F if with_top else F[2:], uv)


# ---------------------------------------------------------------------------------------------
# textures (v-up arrays)
# ---------------------------------------------------------------------------------------------
def _noise(rng, shape, scale: int) -> np.ndarray:
    """Smooth value noise in [-1, 1] (H, W): random grid upsampled bilinearly."""
    import cv2

    h, w = shape
    g = rng.uniform(-1, 1, size=(max(2, h // scale), max(2, w // scale))).astype(np.float32)
    return cv2.resize(g, (w, h), interpolation=cv2.INTER_CUBIC)


#: How each of ``plant.LEAF_LOOKS`` recolours the plant atlas's leaves and petioles, in OpenCV HSV
#: units (hue 0-180): a shift of hue and gains of saturation and value; an old leaf's turns (by patches
#: of smooth noise) towards its colour, a hue, saturation and value (ours, from late-season photographs).
LEAF_LOOK_SHIFTS = {"plant_light": (6.0, 0.85, 1.2), "plant_dark": (-5.0, 1.0, 0.72)}
LEAF_LOOK_TURNS = {"plant_old_red": (5.0, 0.58, 0.46), "plant_old_yellow": (22.0, 0.55, 0.7)}


def leaf_look_texture(plant_tex: np.ndarray, look: str, rng: np.random.Generator) -> np.ndarray:
    """The plant atlas (``plant_texture``) with its leaf and stem quadrants recoloured to ``look``
    (``LEAF_LOOK_SHIFTS`` or ``LEAF_LOOK_TURNS``); the crown's quadrant as it was."""
    import cv2

    H, W = plant_tex.shape[:2]
    hsv = cv2.cvtColor(plant_tex, cv2.COLOR_RGB2HSV).astype(np.float32)
    h, sat, val = hsv[..., 0], hsv[..., 1] / 255.0, hsv[..., 2] / 255.0
    if look in LEAF_LOOK_SHIFTS:
        dh, gs, gv = LEAF_LOOK_SHIFTS[look]
        h, sat, val = (h + dh) % 180.0, sat * gs, val * gv
    else:
        th, ts, tv = LEAF_LOOK_TURNS[look]
        m = np.clip(0.75 + 0.5 * _noise(rng, (H, W), 64), 0.0, 1.0)  # how far each texel has turned
        h, sat, val = h + (th - h) * m, sat + (ts - sat) * m, val + (tv - val) * m
    out = cv2.merge([np.clip(h, 0, 179.0), np.clip(sat, 0, 1) * 255.0, np.clip(val, 0, 1) * 255.0])
    out = cv2.cvtColor(np.round(out).astype(np.uint8), cv2.COLOR_HSV2RGB)
    u0, v0, _, _ = PLANT_REGIONS["crown"]
    r0, c0 = int(v0 * H), int(u0 * W)
    out[r0:, c0:] = plant_tex[r0:, c0:]
    return out


#: The "sunlit" look of ripe berries (ours, from field photographs): a brighter, more orange red, and
#: achenes that barely stand out of the flesh. Other stages look as in the paper's.
SUNLIT_RIPE_RGB = {"red_1": (226, 58, 38), "red_2": (204, 34, 28)}


def berry_texture(stage: int, rng: np.random.Generator, size: int = 128, style: str = "paper") -> np.ndarray:
    """Berry atlas (size, size, 3) uint8 for a stage: flesh with achenes (v < 0.8), calyx above.
    ``style`` "sunlit": ``SUNLIT_RIPE_RGB`` for the ripe stages, achenes of the flesh's colour."""
    import cv2

    st = STAGES[stage]
    H = W = size
    sunlit = style == "sunlit" and st.name in SUNLIT_RIPE_RGB
    base = np.asarray(SUNLIT_RIPE_RGB[st.name] if sunlit else st.rgb, np.float32)
    tex = np.empty((H, W, 3), np.float32)
    v = (np.arange(H)[:, None] + 0.5) / H  # v-up: row i is v = i / H
    s = np.clip((BERRY_FLESH_V[1] - v) / (BERRY_FLESH_V[1] - BERRY_FLESH_V[0]), 0, 1)  # 0 top, 1 tip
    tex[:] = base
    if st.label == "ripe":
        shade = 1.0 - 0.12 * (1 - s) ** 3  # slightly darker shoulders
        tex *= shade[..., None]
    elif st.name.startswith("pink"):
        # berries colour from the tip: paler towards the calyx
        pale = np.array([232, 222, 196], np.float32)
        mix = np.clip(1.0 - 1.3 * s, 0, 1)[..., None] * 0.55
        tex = tex * (1 - mix) + pale * mix
    tex += 10.0 * _noise(rng, (H, W), 16)[..., None]
    # achenes: a staggered lattice of small seeds, each a dimple with a yellowish seed
    seed_col = np.array([205, 170, 60], np.float32) if st.label == "ripe" else np.array([190, 185, 120], np.float32)
    if sunlit:
        seed_col = 0.6 * base + 0.4 * seed_col
    n_cols, n_rows = 14, 12
    for r in range(n_rows):
        vv = BERRY_FLESH_V[0] + (BERRY_FLESH_V[1] - BERRY_FLESH_V[0]) * (r + 0.5) / n_rows
        for c in range(n_cols):
            uu = (c + 0.5 * (r % 2) + 0.5) / n_cols + rng.normal(0, 0.008)
            cx, cy = int(uu * W) % W, int(vv * H + rng.normal(0, 1.0))
            cv2.ellipse(tex, (cx, cy), (2, 3), 0, 0, 360, (tex[cy % H, cx] * 0.72).tolist(), -1)
            cv2.ellipse(tex, (cx, cy), (1, 1), 0, 0, 360, seed_col.tolist(), -1)
    # calyx green
    calyx = v[:, 0] >= BERRY_CALYX_V[0] - 0.02
    tex[calyx] = np.array([62, 112, 40], np.float32) + 12.0 * _noise(rng, (H, W), 8)[calyx][..., None]
    return np.clip(tex, 0, 255).astype(np.uint8)


def plant_texture(rng: np.random.Generator, size: int = 512) -> np.ndarray:
    """Plant atlas (size, size, 3) uint8: leaf top, leaf underside, stem and crown quadrants."""
    import cv2

    H = W = size
    tex = np.zeros((H, W, 3), np.float32)
    h2, w2 = H // 2, W // 2
    # leaf quadrants: u along the leaflet, v across (0.5 = midrib)
    u = (np.arange(w2)[None, :] + 0.5) / w2
    v = (np.arange(h2)[:, None] + 0.5) / h2
    across = np.abs(v - 0.5) * 2  # 0 at the midrib, 1 at the edge
    # lateral veins run from the midrib towards the tip at ~45 deg, about 9 per side
    vein_phase = (u * 9 - across * 4.5) % 1.0
    vein = np.exp(-((vein_phase - 0.5) / 0.05) ** 2) * (across < 0.95)
    midrib = np.exp(-(across / 0.03) ** 2)
    for (name, col, vein_col) in (("leaf_top", (46, 92, 34), (88, 132, 58)),
                                  ("leaf_bottom", (98, 134, 78), (140, 170, 115))):
        u0, v0, _, _ = PLANT_REGIONS[name]
        r0, c0 = int(v0 * H), int(u0 * W)
        q = np.empty((h2, w2, 3), np.float32)
        q[:] = col
        q *= (1.0 + 0.08 * _noise(rng, (h2, w2), 24))[..., None]
        q *= (1.0 - 0.12 * across ** 2)[..., None] * np.ones_like(u)[..., None]
        k = np.clip(0.6 * vein + midrib, 0, 1)[..., None]
        q = q * (1 - k) + np.asarray(vein_col, np.float32) * k
        tex[r0:r0 + h2, c0:c0 + w2] = q
    # stem: pale green with reddish tint and fine stripes
    u0, v0, _, _ = PLANT_REGIONS["stem"]
    r0, c0 = int(v0 * H), int(u0 * W)
    q = np.empty((h2, w2, 3), np.float32)
    q[:] = (104, 128, 62)
    q += 8 * np.sin(np.arange(w2)[None, :] * 0.9)[..., None]
    q += 8 * _noise(rng, (h2, w2), 16)[..., None]
    tex[r0:r0 + h2, c0:c0 + w2] = q
    # crown: brownish green, rough
    u0, v0, _, _ = PLANT_REGIONS["crown"]
    r0, c0 = int(v0 * H), int(u0 * W)
    q = np.empty((h2, w2, 3), np.float32)
    q[:] = (92, 82, 48)
    q += 18 * _noise(rng, (h2, w2), 8)[..., None]
    tex[r0:r0 + h2, c0:c0 + w2] = q
    del cv2
    return np.clip(tex, 0, 255).astype(np.uint8)


def dirt_texture(rng: np.random.Generator, size: int = 512, base=(120, 96, 70)) -> np.ndarray:
    """Dry field dirt (size, size, 3) uint8: brown with clods and pebbles (``base``: its mean RGB;
    (178, 150, 114) is the pale sandy soil between the beds of many field photographs)."""
    import cv2

    base = np.array(base, np.float32)
    n = 0.5 * _noise(rng, (size, size), 64) + 0.3 * _noise(rng, (size, size), 16) + 0.2 * _noise(rng, (size, size), 4)
    tex = base * (1.0 + 0.22 * n)[..., None]
    for _ in range(300):
        c = (int(rng.integers(0, size)), int(rng.integers(0, size)))
        r = int(rng.integers(1, 4))
        shade = float(rng.uniform(0.6, 1.3))
        cv2.circle(tex, c, r, (base * shade).tolist(), -1)
    return np.clip(tex, 0, 255).astype(np.uint8)


#: Plastic mulch tones: grey level of the film, of its wrinkles' sheen, and the blue tint.
MULCH_TONES = {"black": (28.0, 18.0, 1.05), "silver": (150.0, 45.0, 1.03), "white": (212.0, 30.0, 1.0)}


def mulch_texture(rng: np.random.Generator, size: int = 256, tone: str = "black") -> np.ndarray:
    """Plastic mulch (size, size, 3) uint8 of a ``MULCH_TONES`` tone, with faint wrinkles and dust."""
    grey, sheen, blue = MULCH_TONES[tone]
    n = _noise(rng, (size, size), 32)
    wrinkles = np.sin(np.linspace(0, 40 * math.pi, size)[None, :] + 6 * n) * 0.5 + 0.5
    g = grey + sheen * wrinkles ** 4 + 8 * _noise(rng, (size, size), 4)
    tex = np.stack([g, g, g * blue], -1)
    dust = _noise(rng, (size, size), 48) > 0.55
    tex[dust] = tex[dust] * 0.6 + np.array([120, 100, 80]) * 0.4
    return np.clip(tex, 0, 255).astype(np.uint8)
