
import numpy as np
import pytest

from berrydata import mesh
from berrydata.plant import STAGES, PlantConfig, generate_plant


def test_stages_follow_the_original():
    assert [s.label for s in STAGES].count("ripe") == 2
    assert [s.name for s in STAGES if s.label == "unripe"] == ["pink_1", "pink_2", "pink_3", "pink_4", "green"]
    assert STAGES[0].rgb == (186, 81, 67) and STAGES[1].rgb == (170, 40, 27)


def test_plants_are_seeded_and_varied():
    a = generate_plant(PlantConfig(), np.random.default_rng(1))
    b = generate_plant(PlantConfig(), np.random.default_rng(1))
    c = generate_plant(PlantConfig(), np.random.default_rng(2))
    assert [x.center for x in a.berries] == [x.center for x in b.berries]
    assert [x.center for x in a.berries] != [x.center for x in c.berries]


def test_berries_never_interpenetrate_and_rest_near_the_bed():
    cfg = PlantConfig(ripe_count=(8.0, 1.0), unripe_count=(6.0, 1.0))
    for seed in range(30):
        p = generate_plant(cfg, np.random.default_rng(seed))
        c = np.array([b.center for b in p.berries])
        r = np.array([b.radius for b in p.berries])
        d = np.linalg.norm(c[:, None] - c[None], axis=-1)
        np.fill_diagonal(d, np.inf)
        assert (d >= r[:, None] + r[None] - 1e-12).all()
        lowest = c[:, 2] - r
        assert (lowest >= -1e-12).all() and (lowest <= 0.0101).all()


def test_distributions_match_the_original_means():
    cfg = PlantConfig()
    plants = [generate_plant(cfg, np.random.default_rng(s)) for s in range(300)]
    ripe = np.mean([sum(b.label == "ripe" for b in p.berries) + 0 for p in plants])
    leaves = np.mean([len(p.leaf_stems) for p in plants])
    assert ripe == pytest.approx(4.0, abs=0.25)
    assert leaves == pytest.approx(40.0, abs=1.0)
    radii = np.array([b.radius for p in plants for b in p.berries if b.label == "ripe"])
    assert 0.012 < np.median(radii) < 0.02  # ripe radius ~1.2-2.0 cm
    assert all(len(s.leaflets) == 3 for p in plants[:10] for s in p.leaf_stems)


def test_canopy_density_knob():
    sparse = generate_plant(PlantConfig(leaf_stems=(5.0, 0.0)), np.random.default_rng(0))
    assert len(sparse.leaf_stems) == 5


@pytest.mark.parametrize("radius", [0.005, 0.016, 0.02])
def test_berry_mesh_bounding_sphere_is_exact(radius):
    m = mesh.berry_mesh(radius, elongation=1.25, shoulder=0.3)
    d = np.linalg.norm(m.vertices, axis=1)
    assert d.max() == pytest.approx(radius, rel=1e-9)
    # conical: longer along the axis than across, tip down
    assert np.ptp(m.vertices[:, 2]) > np.ptp(m.vertices[:, 0])
    assert len(m.faces) < 600
    assert m.visual.uv.shape == (len(m.vertices), 2)


def test_leaflet_is_double_sided_and_serrated():
    m = mesh.leaflet_mesh(0.06)
    n = len(m.faces) // 2
    top, bottom = m.faces[:n], m.faces[n:]
    assert np.allclose(m.vertices[top[:, ::-1]], m.vertices[bottom])  # same triangles, reversed
    normals = np.cross(m.vertices[top[:, 1]] - m.vertices[top[:, 0]], m.vertices[top[:, 2]] - m.vertices[top[:, 0]])
    assert (normals[:, 2] > 0).mean() > 0.9  # the top side faces up
    edge = np.abs(m.vertices[:, 1])
    assert len(np.unique(np.round(edge / edge.max(), 2))) > 5  # teeth and notches


def test_plant_static_mesh_budget():
    p = generate_plant(PlantConfig(), np.random.default_rng(0))
    m = mesh.plant_static_mesh(p, 0.11)
    assert len(m.faces) < 25000
    assert np.isfinite(m.vertices).all()


def test_the_fast_paths_give_the_numbers_of_the_slow_ones():
    """Building a world is faster than it was and builds the same numbers: the vertex normals are
    trimesh's (angle-weighted), a berry's sphere centre is the ternary search's over every vertex, a
    bud is trimesh's icosphere."""
    import trimesh

    from berrydata.flowers import _sphere
    from berrydata.recipe import load_recipe
    from berrydata.render import plant_world
    from berrydata.scene import scene_bodies

    r = load_recipe("field")
    plant, look = plant_world(r, 0)
    for b in scene_bodies(plant, r.plant.leaflet_size, r.scene, look):
        assert np.array_equal(mesh.vertex_normals(b.mesh), b.mesh.vertex_normals), b.texture
    tri = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0]], [[0, 1, 2], [0, 1, 3]], process=False)
    assert np.array_equal(mesh.vertex_normals(tri), tri.vertex_normals)  # a degenerate face left out alike

    def every_vertex(V):  # the search as it was: every vertex at every step
        rr = V[:, 0] ** 2 + V[:, 1] ** 2
        lo, hi = V[:, 2].min(), V[:, 2].max()
        for _ in range(60):
            m1, m2 = lo + (hi - lo) / 3, hi - (hi - lo) / 3
            if (rr + (V[:, 2] - m1) ** 2).max() < (rr + (V[:, 2] - m2) ** 2).max():
                hi = m2
            else:
                lo = m1
        return 0.5 * (lo + hi)

    rng = np.random.default_rng(0)
    for _ in range(150):
        e, s = rng.uniform(1.0, 1.7), rng.uniform(0.2, 0.45)
        m = mesh.berry_mesh(0.02, e, s)
        V, _, _ = mesh._berry_arrays(1.0, e, s, 16, 12, 8)  # a berry's vertices, shifted up a little
        V = V + np.array([0.0, 0.0, rng.uniform(0.0, 0.3)])
        assert mesh._sphere_centre(V) == every_vertex(V)
        assert abs(np.linalg.norm(m.vertices, axis=1).max() - 0.02) < 1e-12
    cloud = rng.normal(size=(300, 3))  # any cloud of points, not only a berry's
    assert mesh._sphere_centre(cloud) == every_vertex(cloud)
    # side by side, as a world's berries are searched: each the search of every vertex, bit for bit
    many = [mesh._berry_shape(rng.uniform(1.0, 1.7), rng.uniform(0.2, 0.45), 16, 12, 8)[0] for _ in range(60)] + [cloud]
    assert mesh._sphere_centres(many) == [every_vertex(V) for V in many]
    from berrydata.plant import quat_to_matrix

    berries = [b for i in range(3) for b in plant_world(r, i)[0].berries]  # field rows: ~80 berries a row
    for b, m in zip(berries, mesh.berry_world_meshes(berries), strict=True):
        V, F, uv = mesh._berry_shape(b.shape[0], b.shape[1], 16, 12, 8)
        V = mesh._berry_sized(V, every_vertex(V), b.radius) @ np.asarray(quat_to_matrix(b.orientation)).T + np.asarray(b.center)
        assert np.array_equal(m.vertices, V) and np.array_equal(m.faces, F) and np.array_equal(m.visual.uv, uv)
    for radius in (0.004, 0.0061, 0.008):
        ico = trimesh.creation.icosphere(subdivisions=1, radius=radius)
        v, f = _sphere(radius)
        assert np.array_equal(v, ico.vertices) and np.array_equal(f, ico.faces)
