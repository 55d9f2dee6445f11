"""The figures of RULE.txt: the test split's labels completed by the verdicts (set R: plus the groups judged
R; set RT: plus those judged R or T), each detector evaluated once on each set with `berrydet eval` at its
setting. Writes OUT/field-R and OUT/field-RT (the photos linked, not copied) and OUT/eval-NAME-SET.

    python score.py DATASET CANDIDATES INDEX VERDICTS OUT --detector NAME=CKPT:SIZE[:tta] ...
"""
import argparse
import json
import os
import shutil
import subprocess
from collections import Counter
from pathlib import Path

ap = argparse.ArgumentParser()
ap.add_argument("dataset")
ap.add_argument("candidates")
ap.add_argument("index")
ap.add_argument("verdicts")
ap.add_argument("out")
ap.add_argument("--detector", action="append", required=True)
a = ap.parse_args()
root, out = Path(a.dataset).resolve(), Path(a.out)
groups = {g["id"]: g for g in json.loads(Path(a.candidates).read_text())["candidates"]}
where = {(i["sheet"], i["index"]): i["group"] for i in json.loads(Path(a.index).read_text())}
verdict = {}
for line in Path(a.verdicts).read_text().splitlines():
    if not line.strip() or line.startswith("#"):
        continue
    sheet, *letters = line.split()
    for k, v in enumerate("".join(letters)):
        assert v in "RTN", line
        verdict[where[(int(sheet), k)]] = v
assert len(verdict) == len(where), "a verdict for every crop"
print("verdicts:", dict(Counter(verdict.values())), "of", len(verdict), "groups")
for v in "RTN":
    ids = [g for g, x in verdict.items() if x == v]
    by = Counter("+".join(sorted(groups[g]["members"])) for g in ids)
    print(f"  {v}: proposed by", dict(by))

coco = json.loads((root / "annotations" / "instances_test.json").read_text())
ripe = next(c["id"] for c in coco["categories"] if c["name"] == "ripe")
print("labels as they are:", len(coco["annotations"]))
for name, keep in (("R", "R"), ("RT", "RT")):
    d = out / f"field-{name}"
    if d.exists():
        shutil.rmtree(d)
    (d / "annotations").mkdir(parents=True)
    shutil.copy(root / "dataset.json", d / "dataset.json")
    for s in ("train", "val"):
        shutil.copy(root / "annotations" / f"instances_{s}.json", d / "annotations" / f"instances_{s}.json")
    os.symlink(root / "images", d / "images")
    c = json.loads(json.dumps(coco))
    nid = max(an["id"] for an in c["annotations"]) + 1
    for g, v in sorted(verdict.items()):
        if v in keep:
            x0, y0, x1, y1 = groups[g]["box"]
            c["annotations"].append({"id": nid, "image_id": groups[g]["image_id"], "category_id": ripe,
                                     "bbox": [x0, y0, x1 - x0, y1 - y0], "area": (x1 - x0) * (y1 - y0),
                                     "iscrowd": 0, "added": g})
            nid += 1
    (d / "annotations" / "instances_test.json").write_text(json.dumps(c))
    print(f"set {name}: {len(c['annotations'])} labels")

rows = []
for spec in a.detector:
    name, rest = spec.split("=", 1)
    ckpt, size, *tta = rest.split(":")
    for s in ("R", "RT"):
        e = out / f"eval-{name}-{s}"
        cmd = ["berrydet", "eval", ckpt, str(out / f"field-{s}"), "--split", "test", "--img", size, "--out", str(e)]
        if tta and tta[0] == "tta":
            cmd.append("--tta")
        print("$", " ".join(cmd), flush=True)
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        m = json.loads((e / "metrics.json").read_text())
        rows.append((name, s, m["pr_curve"]["num_gt"], m["AP50"], m["AP"], m["operating_point"]["recall"],
                     m["operating_point"]["precision"]))
print("| detector | labels | boxes | AP50 | AP | recall at 0.6 | precision at 0.6 |")
print("|---|---|---|---|---|---|---|")
for r in rows:
    print(f"| {r[0]} | {r[1]} | {r[2]} | {r[3]:.3f} | {r[4]:.3f} | {r[5]:.3f} | {r[6]:.3f} |")
