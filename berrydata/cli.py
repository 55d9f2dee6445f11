"""The ``berrydata`` command line: thin over the library; user errors are one line and exit status 2."""

from __future__ import annotations

import sys
import time

import click

from . import __version__
from .errors import OneLineGroup, one_line_errors


def usable_cores() -> int:
    import os

    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


@click.group(cls=OneLineGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="berrydata")
def main():
    """Procedural strawberry plants rendered in pybullet, annotated as COCO datasets.

    Start with `berrydata collect --out datasets/demo` (the embedded demo recipe, 200 images).
    """


@main.command()
@click.option("--recipe", "recipe_path", type=click.Path(dir_okay=False), default=None,
              help="TOML recipe file, or the name of a recipe shipped with berrydata (paper: the paper's 7000 "
                   "images, as datasets/paper.toml) [default: the embedded demo recipe, as datasets/demo.toml].")
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Output folder of the dataset.")
@click.option("--plants", type=int, default=None, help="Override dataset.num_plants.")
@click.option("--views", type=int, default=None, help="Override dataset.num_views (images per plant).")
@click.option("--seed", type=int, default=None, help="Override dataset.seed.")
@click.option("--image-size", type=int, default=None, help="Override camera.image_size (pixels, square).")
@click.option("--filter", "filter_", type=click.Choice(["visible", "hue"]), default=None,
              help="Override annotate.filter: exact visibility or the paper's hue heuristic.")
@click.option("--format", "image_format", type=click.Choice(["jpg", "png"]), default=None,
              help="Override dataset.image_format.")
@click.option("--workers", type=int, default=None,
              help="Rendering processes (default: the usable cores). The output does not depend on it.")
@click.option("--backend", type=click.Choice(["process", "ray"]), default="process", show_default=True,
              help="Local processes, or one Ray task per plant (pip install -e '.[ray]').")
@click.option("--ray-address", default=None,
              help="Ray cluster to use (default: $RAY_ADDRESS, else a local instance of --workers CPUs).")
@click.option("--shard", default=None, metavar="I/N",
              help="Render only the plants p with p mod N = I (merge the shards with `berrydata merge`).")
@click.option("--renderer", type=click.Choice(["auto", "gl", "tiny"]), default=None,
              help="Override scene.renderer: gl (OpenGL, headless EGL), tiny (pybullet TinyRenderer) or auto "
                   "(gl where a context can be made) [recipe default: auto].")
@click.option("--gl-device", type=click.IntRange(min=-1), default=None,
              help="Override scene.gl_device: the CUDA device gl renders on (-1: EGL's first device).")
@click.option("--gpus-per-worker", type=click.FloatRange(min=0), default=0.0, show_default=True,
              help="With --backend ray: GPUs Ray gives each task (1 = a GPU per gl worker).")
@click.option("--overwrite", is_flag=True, help="Replace a dataset (complete or not) already in --out.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
@one_line_errors
def collect(recipe_path, out, plants, views, seed, image_size, filter_, image_format, workers, backend, ray_address,
            shard, renderer, gl_device, gpus_per_worker, overwrite, quiet):
    """Collect a dataset (Algorithm 1): render plants from random viewpoints and write COCO.

    Flags override the recipe; the resolved recipe is saved in DIR/dataset.json. An interrupted
    collection (Ctrl-C, kill) continues where it stopped when the same command is run again.
    """
    from tqdm import tqdm

    from .collect import collect as run
    from .output import parse_shard, shard_plants
    from .recipe import Recipe, load_recipe
    from .scene import describe_renderer

    recipe = load_recipe(recipe_path) if recipe_path else Recipe()
    recipe = recipe.override(**{
        "dataset.num_plants": plants, "dataset.num_views": views, "dataset.seed": seed,
        "camera.image_size": image_size, "annotate.filter": filter_, "dataset.image_format": image_format,
        "scene.renderer": renderer, "scene.gl_device": gl_device,
    })
    ds = recipe.dataset
    shard_ = parse_shard(shard) if shard else None
    if workers is None:
        workers = usable_cores()
    n_plants = len(shard_plants(ds.num_plants, shard_))
    t0 = time.perf_counter()
    bar = tqdm(total=n_plants * ds.num_views, unit="view", desc=f"collect {ds.name}", disable=quiet, dynamic_ncols=True)
    rendered = [0]

    def progress(res):
        rendered[0] += len(res.images)
        bar.update(len(res.images))

    try:
        manifest = run(recipe, out, workers=workers, overwrite=overwrite, shard=shard_, progress=progress,
                       backend=backend, ray_address=ray_address, gpus_per_worker=gpus_per_worker,
                       on_renderer=lambda info: click.echo(f"renderer: {describe_renderer(info)}", err=True))
    except KeyboardInterrupt:
        bar.close()
        click.echo(f"interrupted: run the same command again to continue {out}", err=True)
        sys.exit(130)
    finally:
        bar.close()
    dt = time.perf_counter() - t0
    c = manifest["counts"]
    parts = ", ".join(f"{s} {v['images']} images / {v['annotations']} boxes" for s, v in c.items())
    click.echo(f"wrote {out}: {manifest['num_images']} images ({parts}) in {dt:.1f} s "
               f"({rendered[0] / dt:.1f} views/s rendered now)")


@main.command()
@click.argument("out", type=click.Path(file_okay=False))
@click.argument("shards", nargs=-1, required=True, type=click.Path(file_okay=False))
@click.option("--overwrite", is_flag=True, help="Replace a dataset already in OUT.")
@one_line_errors
def merge(out, shards, overwrite):
    """Merge complete shards (collect --shard I/N) into OUT, identical to a single run."""
    from .output import merge as run

    m = run(out, list(shards), overwrite=overwrite)
    click.echo(f"wrote {out}: {m['num_images']} images from {len(shards)} shards")


@main.command()
@click.argument("dataset", type=click.Path(file_okay=False))
@click.option("--out", required=True, type=click.Path(dir_okay=False), help="PNG file to write.")
@click.option("--split", default="train", show_default=True, help="Split to show.")
@click.option("--n", "n", type=int, default=12, show_default=True, help="Number of images.")
@click.option("--cols", type=int, default=4, show_default=True, help="Images per row.")
@one_line_errors
def show(dataset, out, split, n, cols):
    """Write a contact sheet of DATASET's images with boxes drawn.

    Ripe boxes red, unripe yellow, ignore regions (iscrowd) dashed, visible fraction written.
    """
    from .errors import RecipeError
    from .show import contact_sheet

    if n < 1 or cols < 1:
        raise RecipeError("--n and --cols must be >= 1")
    click.echo(f"wrote {contact_sheet(dataset, out, split=split, n=n, cols=cols)}")


@main.command()
@click.argument("dataset", type=click.Path(file_okay=False))
@click.option("--json", "as_json", is_flag=True, help="Print the statistics as JSON.")
@one_line_errors
def stats(dataset, as_json):
    """Images and boxes per split and class, boxes per image, box-size and visible-fraction histograms."""
    import json

    from .stats import dataset_stats, format_stats

    st = dataset_stats(dataset)
    click.echo(json.dumps(st, indent=2) if as_json else format_stats(st))


@main.command()
@click.argument("dataset", type=click.Path(file_okay=False))
@click.option("--no-images", is_flag=True, help="Skip opening the image files (faster).")
def validate(dataset, no_images):
    """Check DATASET: COCO schema, files present, image sizes, boxes inside images, unique ids.

    Exit status 0 when it is sound, 1 listing each problem.
    """
    from .coco import check_dataset

    problems = check_dataset(dataset, images=not no_images)
    if problems:
        for p in problems:
            click.echo(p)
        click.echo(f"{len(problems)} problem(s) in {dataset}", err=True)
        sys.exit(1)
    click.echo(f"ok: {dataset}")


@main.command()
@click.argument("dataset", type=click.Path(file_okay=False))
@click.option("--format", "fmt", type=click.Choice(["yolo"]), required=True, help="Target format.")
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Output folder.")
@click.option("--overwrite", is_flag=True, help="Replace a previous export in --out.")
@one_line_errors
def export(dataset, fmt, out, overwrite):
    """Export DATASET for other tools: YOLO/darknet labels (class cx cy w h, normalised) and data.yaml."""
    from .export import export_yolo

    counts = export_yolo(dataset, out, overwrite=overwrite)
    parts = ", ".join(f"{s} {v['images']} images / {v['labels']} labels" for s, v in counts.items())
    click.echo(f"wrote {out}: {parts}")


@main.command("import")
@click.argument("source", type=click.Path(exists=True))
@click.option("--format", "fmt", type=click.Choice(["yolo", "coco"]), required=True,
              help="yolo: a YOLO/Roboflow folder (data.yaml, images/, labels/); coco: a COCO file, or a folder of "
                   "split folders with _annotations.coco.json.")
@click.option("--out", required=True, type=click.Path(file_okay=False), help="The dataset folder to write.")
@click.option("--map", "class_map", default=None,
              help="Class names: SOURCE=NAME pairs, source class id or name (e.g. 0=ripe) [default: the source's].")
@click.option("--splits", default=None,
              help="Draw the splits afresh by --seed, e.g. train=0.7,val=0.15,test=0.15 [default: the source's].")
@click.option("--seed", default=0, show_default=True, type=int, help="Seed of the drawn splits.")
@click.option("--partial-labels", is_flag=True,
              help="Some objects are not labelled: berrydet eval reports recall as the headline, precision as a "
                   "lower bound.")
@click.option("--missing-labels", type=click.Choice(["refuse", "empty"]), default="refuse", show_default=True,
              help="An image without a label file: refused, or an image without objects.")
@click.option("--images", type=click.Path(file_okay=False, exists=True), default=None,
              help="coco: the folder its file names are relative to [default: the file's folder].")
@click.option("--name", default=None, help="The dataset's name [default: the source's].")
@click.option("--overwrite", is_flag=True, help="Replace a dataset already in --out.")
@one_line_errors
def import_cmd(source, fmt, out, class_map, splits, seed, partial_labels, missing_labels, images, name, overwrite):
    """Import real photographs (a YOLO/Roboflow folder or a COCO file) as a berrydata dataset in OUT.

    Images are copied as they are; splits and classes are the source's unless --splits and --map say
    otherwise; `validate`, `stats`, `show` and berrydet read the result unchanged. A bad source (a
    missing label, a box outside its image, an unknown class id, a label file without an image) is
    refused in one line, and nothing is written.
    """
    from .importer import import_dataset, parse_class_map, parse_splits

    fractions = parse_splits(splits)
    m = import_dataset(source, out, fmt, parse_class_map(class_map), fractions, seed, partial_labels, missing_labels,
                       images, name, overwrite)
    parts = ", ".join(f"{s} {c['images']} images / {c['annotations']} boxes" for s, c in m["counts"].items())
    click.echo(f"wrote {out}: {parts}" + (" (partially labelled)" if partial_labels else ""))


@main.command("compare-renderers")
@click.option("--recipe", "recipe_path", type=click.Path(dir_okay=False), default=None,
              help="TOML recipe (default: the embedded demo recipe).")
@click.option("--views", type=click.IntRange(1, 64), default=4, show_default=True,
              help="The recipe's first views (collect's poses, lighting and noise).")
@click.option("--out", required=True, type=click.Path(dir_okay=False), help="PNG file to write.")
@one_line_errors
def compare_renderers_cmd(recipe_path, views, out):
    """Render the same views with both backends (tiny and gl) side by side, with their difference."""
    from .recipe import Recipe, load_recipe
    from .show import compare_renderers

    recipe = load_recipe(recipe_path) if recipe_path else Recipe()
    for s in compare_renderers(recipe, out, views):
        click.echo(f"plant {s['plant_id']} view {s['view_id']}: mean |gl - tiny| {s['mean_abs_rgb_difference']:.2f} "
                   f"grey levels, ids agree on {100 * s['id_agreement']:.2f} % of pixels, kept berries "
                   f"tiny {s['kept_tiny']} / gl {s['kept_gl']}")
    click.echo(f"wrote {out}")


@main.command("calibrate-hue")
@click.option("--recipe", "recipe_path", type=click.Path(dir_okay=False), default=None,
              help="TOML recipe (default: the embedded demo recipe).")
@click.option("--plants", type=int, default=40, show_default=True, help="Plants to render.")
@click.option("--views", type=int, default=None, help="Views per plant (default: the recipe's).")
@click.option("--renderer", type=click.Choice(["auto", "gl", "tiny"]), default=None,
              help="Override scene.renderer [recipe default: auto].")
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON.")
@one_line_errors
def calibrate_hue_cmd(recipe_path, plants, views, renderer, as_json):
    """Measure the hue heuristic's HSV ranges per stage and its best threshold against exact visibility.

    Nothing is written; paste the ranges into berrydata/annotate.py's HUE_RANGES to adopt them.
    """
    import json

    from tqdm import tqdm

    from .calibrate import calibrate_hue
    from .errors import RecipeError
    from .recipe import Recipe, load_recipe

    if plants < 1:
        raise RecipeError(f"--plants must be >= 1, got {plants}")
    recipe = load_recipe(recipe_path) if recipe_path else Recipe()
    recipe = recipe.override(**{"dataset.num_views": views, "scene.renderer": renderer})
    with tqdm(total=plants, unit="plant", desc="calibrate", disable=as_json) as bar:
        res = calibrate_hue(recipe, plants, progress=lambda _: bar.update(1))
    if as_json:
        click.echo(json.dumps(res, indent=2))
        return
    click.echo(f"{res['berries']} in-frame berries; HSV ranges (hue_low_deg, hue_high_deg, sat_low, sat_high):")
    for name, r in res["ranges"].items():
        click.echo(f"    {name!r}: {r},   # {res['unoccluded_pixels'][name]} unoccluded pixels")
    b = res["best"]
    click.echo(f"best min_hue against visible_fraction >= {res['min_visible']}: {b['min_hue']} "
               f"(precision {b['precision']}, recall {b['recall']}, F1 {b['f1']})")


if __name__ == "__main__":  # pragma: no cover
    main()
