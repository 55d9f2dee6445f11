"""The camera's effects alone (``berrydata.photo.apply_photo``) on the recipe field's draws: the first
60 views' draws (``sample_photo`` from ``photo_rng``), each applied to a 416 x 416 render of noise, timed
call by call; the median ms. Run with the checkout to time on PYTHONPATH, one process each.

    PYTHONPATH=CHECKOUT python photo_ab.py
"""

import statistics
import time

import numpy as np

from berrydata.photo import apply_photo, sample_photo
from berrydata.recipe import load_recipe
from berrydata.seeds import photo_rng

r = load_recipe("field")
draws = [sample_photo(r.photo, photo_rng(r.dataset.seed, p, v)) for p in range(3) for v in range(20)]
img = np.random.default_rng(0).integers(0, 256, (416, 416, 3), dtype=np.uint8)
for p in draws[:5]:
    apply_photo(img, p)  # warm-up
ts = []
for _ in range(3):
    for p in draws:
        t = time.perf_counter()
        apply_photo(img, p)
        ts.append(time.perf_counter() - t)
noisy = sum(p["sensor_noise"] > 0 for p in draws)
print(f"apply_photo: median {1000 * statistics.median(ts):.2f} ms, mean {1000 * statistics.mean(ts):.2f} ms a view "
      f"({len(draws)} draws x 3, {noisy} with sensor noise)")
