"""How many of a recipe's neighbours ``collect`` builds for each plant's views (``render.plant_world``
with and without ``cull``), for its first 8 plants:

    python built.py RECIPE.toml
"""

import statistics
import sys

from berrydata.recipe import load_recipe
from berrydata.render import plant_world

r = load_recipe(sys.argv[1])
built, every = [], []
for pid in range(8):
    built.append(len(plant_world(r, pid)[0].crowns))
    every.append(len(plant_world(r, pid, cull=False)[0].crowns))
print(f"{r.dataset.name}: {r.dataset.num_views} views a plant; plants built per plant {built} of {every}; "
      f"median {statistics.median(built)} of {statistics.median(every)}")
