"""Milliseconds a view of each recipe named on the command line spends in each stage, in one process (gl,
plants 0-2 after a warm-up plant; cProfile's cumulative times, so stages nest: render_plant is the whole):

    python per_view.py field paper tabletop
"""
import cProfile, pstats, sys
from berrydata.recipe import load_recipe
from berrydata.render import render_plant
from berrydata.scene import Scene
out = {}
for name in sys.argv[1:]:
    r = load_recipe(name).override(**{"scene.renderer": "gl"})
    sc = Scene(r.scene, leaflet_size=r.plant.leaflet_size)
    render_plant(r, sc, 99, "train")
    pr = cProfile.Profile()
    pr.enable()
    for p in range(3):
        render_plant(r, sc, p, "train")
    pr.disable()
    st = pstats.Stats(pr)
    tot = {}
    for (f, l, fn), (cc, nc, tt, ct, callers) in st.stats.items():
        tot[fn] = tot.get(fn, 0) + ct
    n = 3 * r.dataset.num_views
    keys = ["render_plant", "set_plant", "scene_bodies", "set_bodies", "plant_world", "draw", "_shadow_pass", "read", "annotate_view", "apply_photo", "imencode", "pixel_noise", "berry_world_mesh", "flowers_mesh", "plant_static_mesh", "vertex_normals", "_tiles"]
    print(name, " ".join(f"{k}={tot.get(k,0)/n*1e3:.1f}" for k in keys))
    sc.close()
