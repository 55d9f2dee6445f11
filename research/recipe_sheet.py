"""A sheet of rendered views of embedded recipes above real photographs, as the docs show it.

    python -m research.recipe_sheet --recipes paper,field,tabletop --photos datasets/field-sample \
        --out docs/recipes.jpg [--n 4] [--tile 240]

Row per recipe: its first ``n`` plants' view 0 as ``collect`` renders them (the same seeds, photo effects
applied, no boxes); last row: ``n`` photographs from ``--photos`` (any folder of images, searched
recursively, in name order). A recipe may carry overrides after ``+``, each KEY=VALUE with a JSON value,
as a row of its own (``docs/appearance.jpg``):

    python -m research.recipe_sheet --photos datasets/field-sample --out docs/appearance.jpg --tile 200 \
        --recipes 'field,field+plant.leaf_variety=1+plant.old_leaves=0.3,field+scene.overcast=1,field+plant.ripeness_spread=0.9,field+plant.runner_count=[3,1]+plant.leaf_stems=[16,3],field+bed.beds=1+camera.distance=[1.2,1.5]+camera.fov=[70,75]'

Commas inside a list value ([3,1]) do not separate recipes.
"""
from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

import cv2
import numpy as np


def recipe_row(name: str, n: int, tile: int) -> list[np.ndarray]:
    from berrydata.photo import apply_photo, sample_photo
    from berrydata.recipe import load_recipe
    from berrydata.render import render_views
    from berrydata.scene import Scene
    from berrydata.seeds import photo_rng

    base, *sets = name.split("+")
    recipe = load_recipe(base).override(**{"dataset.num_views": 1,
                                           **{k: json.loads(v) for k, v in (x.split("=", 1) for x in sets)}})
    out = []
    with Scene(recipe.scene, leaflet_size=recipe.plant.leaflet_size) as scene:
        for pid in range(n):
            for _, vid, _, render, _ in render_views(recipe, scene, pid):
                rgb = apply_photo(render.rgb, sample_photo(recipe.photo, photo_rng(recipe.dataset.seed, pid, vid)))
                out.append(cv2.resize(np.ascontiguousarray(rgb[..., ::-1]), (tile, tile), interpolation=cv2.INTER_AREA))
    return out


def label(img: np.ndarray, text: str) -> np.ndarray:
    img = img.copy()
    size = 0.5 if len(text) <= 22 else 0.36
    cv2.putText(img, text, (6, img.shape[0] - 8), cv2.FONT_HERSHEY_SIMPLEX, size, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(img, text, (6, img.shape[0] - 8), cv2.FONT_HERSHEY_SIMPLEX, size, (255, 255, 255), 1, cv2.LINE_AA)
    return img


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--recipes", default="paper,field,tabletop")
    ap.add_argument("--photos", type=Path, required=True)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--n", type=int, default=4)
    ap.add_argument("--tile", type=int, default=240)
    a = ap.parse_args()
    rows = []
    for name in re.split(r",(?![^\[]*\])", a.recipes):  # commas outside [lists]
        sets = [x.split(".", 1)[1] for x in name.split("+")[1:]]
        text = " ".join(sets) if sets else f"--recipe {name}"
        rows.append(np.hstack([label(t, text) for t in recipe_row(name, a.n, a.tile)]))
    files = sorted(p for p in a.photos.rglob("*") if p.suffix.lower() in (".jpg", ".jpeg", ".png"))[: a.n]
    photos = [cv2.resize(cv2.imread(str(f)), (a.tile, a.tile), interpolation=cv2.INTER_AREA) for f in files]
    rows.append(np.hstack([label(t, "field photo") for t in photos]))
    a.out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(a.out), np.vstack(rows), [cv2.IMWRITE_JPEG_QUALITY, 85])
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
