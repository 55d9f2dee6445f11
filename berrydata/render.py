"""Algorithm 1 for one plant: generate it, then for each view sample a viewpoint uniformly in the
workspace J, render, annotate (``annotate.annotate_view``), take the camera's photograph of the
render (``photo``: the recipe's exposure, white balance, blur, noise and JPEG quality; by default
nothing) and encode it, in memory.

``render_views`` yields each view's render and annotations (also used by ``calibrate``);
``render_plant`` turns them into the plant's ``output.PlantResult`` (COCO records built by ``coco``)
and its encoded images; ``PlantRenderer`` owns one ``scene.Scene`` (a pybullet client or a GL
context) and renders and stores whole plants, one per process. Every draw comes from the seeding
scheme of ``berrydata.seeds``, so a plant renders the same in any process and any order.
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2

from .annotate import annotate_view
from .bed import BedLook, sample_bed
from .camera import Camera
from .coco import annotation_record, image_name, image_record
from .output import PlantResult, store_plant
from .plant import Plant, generate_plant
from .recipe import Recipe
from .scene import Lighting
from .photo import apply_photo, sample_photo
from .seeds import camera_rng, photo_rng, plant_rng, view_rng

__all__ = ["plant_world", "view_camera", "render_views", "render_plant", "PlantRenderer"]


def plant_world(recipe: Recipe, plant_id: int, cull: bool = True) -> tuple[Plant, BedLook]:
    """Plant ``plant_id`` of the recipe with its row (and the other beds' rows) around it, as one
    ``Plant``, and its bed's look. With ``cull``, only the neighbours that one of the plant's views
    (``view_camera`` and the sun ``scene.Scene.render`` draws for it) can see or be shadowed by
    (``bed.sample_bed``): the same images as with every neighbour, for what building those costs."""
    ds = recipe.dataset
    plant = generate_plant(recipe.plant, plant_rng(ds.seed, plant_id), plant_id)
    views = None
    if cull and not recipe.bed.is_paper:
        views = []
        for view_id in range(ds.num_views):
            rng = view_rng(ds.seed, plant_id, view_id)  # the draws of render_views, in its order
            cam = view_camera(recipe, plant_id, view_id, rng)
            views.append((cam, Lighting.sample(recipe.scene, rng).direction))
    return sample_bed(recipe.bed, recipe.plant, ds.seed, plant, views, -recipe.scene.bed_height)


def view_camera(recipe: Recipe, plant_id: int, view_id: int, rng) -> Camera:
    """The camera of view ``view_id``: its viewpoint drawn from ``rng`` (``view_rng``, first), its distance,
    look-at point and aspect from ``camera_rng`` where the recipe's camera varies them."""
    theta, phi = recipe.workspace.sample(rng, 1)[0]
    extra = camera_rng(recipe.dataset.seed, plant_id, view_id) if recipe.camera.varies else None
    return recipe.camera.view(theta, phi, extra)


def render_views(recipe: Recipe, scene, plant_id: int):
    """Algorithm 1 for one plant, without writing: yields (plant, view_id, camera, render, annotations).

    ``scene`` is a ``scene.Scene``; the plant (with its row, ``plant_world``) is put into it first. Every
    view's randomness comes from ``view_rng(seed, plant_id, view_id)`` (and ``camera_rng``) alone.
    """
    ds = recipe.dataset
    plant, look = plant_world(recipe, plant_id)
    scene.set_plant(plant, look)
    for view_id in range(ds.num_views):
        rng = view_rng(ds.seed, plant_id, view_id)
        cam = view_camera(recipe, plant_id, view_id, rng)
        render = scene.render(cam, rng)
        anns = annotate_view(plant, cam, render.rgb, render.berry_mask, scene.berry_meshes, recipe.annotate)
        yield plant, view_id, cam, render, anns


def render_plant(recipe: Recipe, scene, plant_id: int, split: str) -> tuple[PlantResult, dict[str, bytes]]:
    """One plant of Algorithm 1, in memory: its result and its encoded images by path in the dataset."""
    ds = recipe.dataset
    res = PlantResult(plant_id, split)
    files: dict[str, bytes] = {}
    row = not recipe.bed.is_paper
    for plant, view_id, cam, render, anns in render_views(recipe, scene, plant_id):
        res.berries, res.dropped_berries = len(plant.berries), plant.dropped_berries
        name = image_name(plant_id, view_id, ds.image_format)
        photo = sample_photo(recipe.photo, photo_rng(ds.seed, plant_id, view_id))  # {} for the identity
        rgb = apply_photo(render.rgb, photo)
        quality = photo.get("jpeg_quality") or ds.jpeg_quality
        params = [cv2.IMWRITE_JPEG_QUALITY, quality] if ds.image_format == "jpg" else []
        ok, buf = cv2.imencode("." + ds.image_format, rgb[..., ::-1], params)
        if not ok:  # pragma: no cover - OpenCV failure
            raise RuntimeError(f"could not encode {name}")
        files[f"images/{split}/{name}"] = buf.tobytes()
        res.images.append(image_record(plant_id, view_id, ds.num_views, name, cam, render.lighting))
        if photo:
            res.images[-1]["photo"] = photo
        if row:
            res.images[-1]["bed"] = {**scene.look.to_json(), "plants": len(plant.crowns)}
        kept = [a for a in anns if a.keep or recipe.annotate.rejected == "ignore"]
        res.annotations.append([annotation_record(a, plant.berries[a.berry_id], recipe.annotate.bbox) for a in kept])
    return res, files


class PlantRenderer:
    """Renders whole plants of one recipe into an output folder; one per process (owns a Scene)."""

    def __init__(self, recipe: Recipe, out: str | os.PathLike | None, splits: list[str]):
        from .scene import Scene  # pybullet is imported in the rendering process only

        self.recipe = recipe
        self.out = None if out is None else Path(out)
        self.splits = splits
        self.scene = Scene(recipe.scene, leaflet_size=recipe.plant.leaflet_size)

    def render(self, plant_id: int) -> tuple[PlantResult, dict[str, bytes]]:
        return render_plant(self.recipe, self.scene, plant_id, self.splits[plant_id])

    def __call__(self, plant_id: int) -> PlantResult:
        res, files = self.render(plant_id)
        store_plant(self.out, res, files)
        return res

    def close(self):
        self.scene.close()
