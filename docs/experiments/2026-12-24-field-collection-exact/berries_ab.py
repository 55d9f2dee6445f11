"""A field row's berry meshes alone: the berries of the rows of plants 0-3 of the recipe field
(``render.plant_world``), built together where the checkout can (``mesh.berry_world_meshes``), else one
at a time (``mesh.berry_world_mesh``); five rounds, the median ms a berry. Run with the checkout to time
on PYTHONPATH, one process each.

    PYTHONPATH=CHECKOUT python berries_ab.py
"""

import statistics
import time

from berrydata import mesh
from berrydata.recipe import load_recipe
from berrydata.render import plant_world

r = load_recipe("field")
rows = [plant_world(r, i)[0] for i in range(4)]
together = hasattr(mesh, "berry_world_meshes")
ts = []
for _ in range(5):
    for row in rows:
        t = time.perf_counter()
        if together:
            mesh.berry_world_meshes(row.berries)
        else:
            [mesh.berry_world_mesh(b) for b in row.berries]
        ts.append((time.perf_counter() - t) / len(row.berries))
print(f"{'together' if together else 'one at a time'}: {sum(len(x.berries) for x in rows) / 4:.0f} berries a row, "
      f"median {1e3 * statistics.median(ts):.3f} ms a berry")
