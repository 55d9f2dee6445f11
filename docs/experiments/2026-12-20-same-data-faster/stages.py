"""Milliseconds a view of each recipe named on the command line spends in named functions, in one process
(gl, plants 0-3 after a warm-up plant, 80 views), each function timed by a wrapper (no profiler: its
overhead would inflate the Python-heavy stages); stages nest (Scene.set_plant holds scene_bodies and
GLBackend.set_bodies, annotate_view holds silhouette_mask and encode_rle). Run with the checkout to time
on PYTHONPATH (STAGES_MORE="module:function,..." times more functions):

    PYTHONPATH=CHECKOUT python stages.py field paper
"""
import time, sys, importlib
from berrydata.recipe import load_recipe
from berrydata.scene import Scene
T = {}
def wrap(modname, fname, label=None):
    mod = importlib.import_module(modname)
    obj, attr = mod, fname
    if "." in fname:
        cls, attr = fname.split(".")
        obj = getattr(mod, cls)
    f = getattr(obj, attr)
    lab = label or fname
    def g(*a, **k):
        t = time.perf_counter()
        try: return f(*a, **k)
        finally: T[lab] = T.get(lab, 0) + time.perf_counter() - t
    setattr(obj, attr, g)
    return g
targets = [("berrydata.scene", "Scene.set_plant"), ("berrydata.scene", "Scene.render"), ("berrydata.render_gl", "vertex_normals_many"), ("berrydata.render_gl", "vertex_normals"), ("berrydata.render_gl", "GLBackend._shadow_pass"),
           ("berrydata.render_gl", "_tiles"), ("berrydata.render_gl", "GLBackend.set_bodies"), ("berrydata.render_gl", "GLBackend.draw"), ("berrydata.scene", "scene_bodies"),
           ("berrydata.mesh", "berry_world_mesh"), ("berrydata.scene", "flowers_mesh"), ("berrydata.mesh", "plant_static_mesh"),
           ("berrydata.render", "plant_world"), ("berrydata.render", "apply_photo"), ("berrydata.render", "annotate_view"),
           ("berrydata.annotate", "silhouette_mask"), ("berrydata.annotate", "encode_rle"), ("berrydata.scene", "pixel_noise")]
import os
# more functions to time, "module:function" comma-separated (later records; unset: this record's list)
targets += [tuple(x.split(":")) for x in os.environ.get("STAGES_MORE", "").split(",") if x]
for t in targets:
    if t is None: continue
    try: wrap(*t)
    except AttributeError:  # a function the checkout does not have
        pass
from berrydata.render import render_plant
for name in sys.argv[1:]:
    r = load_recipe(name).override(**{"scene.renderer": "gl"})
    sc = Scene(r.scene, leaflet_size=r.plant.leaflet_size)
    render_plant(r, sc, 99, "train")
    T.clear()
    t0 = time.perf_counter()
    for p in range(4): render_plant(r, sc, p, "train")
    tot = time.perf_counter() - t0
    n = 4 * r.dataset.num_views
    print(f"{name}: total {1000*tot/n:.1f} ms/view | " + " ".join(f"{k}={1000*v/n:.1f}" for k, v in T.items()))
    sc.close()
