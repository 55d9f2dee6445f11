"""The learning curve on the field photos: the default detector (config berry) fine-tuned on
N real training photos of the field set, from its synthetic pre-training (--init) or from scratch, at
one budget of images seen; each chosen on the validation photos, scored on the test photos once.

    python -m research.field_learning_curve DATA INIT OUT [--sizes 0,10,30,100,302] [--budget 600 --epochs 5]
        [--starts synthetic,scratch]

DATA is `berrydata import` of the field set (datasets/field), INIT the synthetic detector's best.pt,
OUT a folder for the subsets and the runs. Each subset's train split is N photos drawn by seed 0 from
DATA's train split, listed ceil(BUDGET / N) times (so one epoch shows about BUDGET images, augmented
afresh each time); val and test are DATA's. N = 0 is INIT itself, evaluated as it is (synthetic only).
Prints one row per run and writes OUT/curve.json and OUT/curve.png (AP50 and recall on the test photos
against the number of real training photos, from synthetic pre-training and from scratch).
"""
import argparse
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

BUDGET, EPOCHS = 600, 5  # images per epoch, epochs: 3000 images seen by every run


def subset(data: Path, out: Path, n: int, budget: int = BUDGET) -> Path:
    d = out / f"field-{n}"
    if (d / "dataset.json").exists():
        return d
    (d / "annotations").mkdir(parents=True, exist_ok=True)
    (d / "images").mkdir(exist_ok=True)
    for split in ("val", "test"):
        shutil.copy(data / "annotations" / f"instances_{split}.json", d / "annotations")
        (d / "images" / split).symlink_to((data / "images" / split).resolve())
    (d / "images" / "train").symlink_to((data / "images" / "train").resolve())
    doc = json.loads((data / "annotations" / "instances_train.json").read_text())
    pick = sorted(np.random.default_rng(0).permutation(len(doc["images"]))[:n].tolist())
    chosen = [doc["images"][k] for k in pick]
    reps = math.ceil(budget / n)
    images, anns = [], []
    by_image = {}
    for a in doc["annotations"]:
        by_image.setdefault(a["image_id"], []).append(a)
    for r in range(reps):
        for img in chosen:
            new = {**img, "id": len(images) + 1}
            images.append(new)
            for a in by_image.get(img["id"], []):
                anns.append({**a, "id": len(anns) + 1, "image_id": new["id"]})
    (d / "annotations" / "instances_train.json").write_text(json.dumps({**doc, "images": images, "annotations": anns}))
    m = json.loads((data / "dataset.json").read_text())
    m["counts"]["train"] = {"images": len(images), "annotations": len(anns), "ignored": 0}
    m["name"], m["subset"] = f"field-{n}", {"photos": n, "repeats": reps, "seed": 0}
    (d / "dataset.json").write_text(json.dumps(m, indent=2))
    return d


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6))
    for ax, key, title in zip(axes, ("AP50", "recall"), ("ripe AP50 against the labels (a lower bound)",
                                                          "recall of the labelled berries at 0.6, IoU 0.5")):
        for start, style in (("synthetic", "o-"), ("scratch", "s--")):
            pts = sorted((r["photos"], r["test"][key]) for r in rows if r["start"] == start)
            if pts:
                ax.plot([x for x, _ in pts], [y for _, y in pts], style,
                        label="synthetic pre-training" if start == "synthetic" else "from scratch")
        ax.set_xscale("symlog", linthresh=10)
        ax.set_xticks([0, 10, 30, 100, 302])
        ax.set_xticklabels(["0", "10", "30", "100", "302"])
        ax.set_xlabel("real training photos")
        ax.set_title(title, fontsize=9)
        ax.set_ylim(0, 1)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="lower right")
    fig.suptitle("58 field test photos: the default detector fine-tuned on N real photos", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run(*args):
    print("$", " ".join(map(str, args)), flush=True)
    subprocess.run([sys.executable, "-m", *map(str, args)], check=True)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("data", type=Path)
    ap.add_argument("init", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--sizes", default="0,10,30,100,302")
    ap.add_argument("--budget", type=int, default=BUDGET, help="images per epoch")
    ap.add_argument("--epochs", type=int, default=EPOCHS)
    ap.add_argument("--starts", default="synthetic,scratch", help="which starts to run (the rows of curve.json "
                    "are the runs found in OUT)")
    a = ap.parse_args()
    starts = a.starts.split(",")
    # both starts train INIT's model (the default config's other fields): pre-trained and scratch alike
    from berrydet.checkpoint import head_of, load_checkpoint
    from berrydet.config import cells_of

    ck = load_checkpoint(a.init)
    model = ["--model", ck["model"], "--width", f"{ck['width']:g}", "--cells", str(cells_of(ck.get("xy_scale", 1.0))),
             "--head", head_of(ck)]
    rows = []
    for n in [int(s) for s in a.sizes.split(",")]:
        d = subset(a.data, a.out, n, a.budget) if n else a.data
        for start in ("synthetic", "scratch") if n else ("synthetic",):
            r = a.out / f"{start}-{n}"
            ckpt = r / "best.pt" if n else a.init
            if start not in starts and not (r / "eval-test" / "metrics.json").exists():
                continue
            if not ckpt.exists():
                init = ["--init", a.init] if start == "synthetic" else []
                run("berrydet", "train", d, "--out", r, "--epochs", a.epochs, "--quiet", "--no-tensorboard", *model,
                    *init)
            for split in ("val", "test"):
                if not (r / f"eval-{split}" / "metrics.json").exists():
                    run("berrydet", "eval", ckpt, d, "--split", split, "--out", r / f"eval-{split}")
            row = {"photos": n, "start": start, "budget": a.budget, "epochs": a.epochs}
            for split in ("val", "test"):
                m = json.loads((r / f"eval-{split}" / "metrics.json").read_text())
                row[split] = {"recall": m["operating_point"]["recall"], "precision": m["operating_point"]["precision"],
                              "AP50": m["per_class"]["ripe"]["AP50"]}
            rows.append(row)
            print(json.dumps(row), flush=True)
    (a.out / "curve.json").write_text(json.dumps(rows, indent=2))
    plot(rows, a.out / "curve.png")


if __name__ == "__main__":
    main()
