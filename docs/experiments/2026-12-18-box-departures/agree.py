"""The oracle's reward decisions (ripe confidence >= 0.6) in fp32 and under bf16 autocast on the validation
images of a berrydata dataset. Usage: python agree.py CKPT DATA"""
import json, sys
import cv2, numpy as np
from pathlib import Path
from berrydet.detector import Detector
ck, data = sys.argv[1], Path(sys.argv[2])
doc = json.loads((data / "annotations/instances_val.json").read_text())
frames = [cv2.cvtColor(cv2.imread(str(data / "images/val" / im["file_name"])), cv2.COLOR_BGR2RGB) for im in doc["images"]]
a = np.concatenate([Detector.load(ck).max_confidence(frames[i:i + 16]) for i in range(0, len(frames), 16)])
b = np.concatenate([Detector.load(ck, precision="bf16").max_confidence(frames[i:i + 16]) for i in range(0, len(frames), 16)])
print(json.dumps({"images": len(a), "rewards_fp32": int((a >= 0.6).sum()), "rewards_bf16": int((b >= 0.6).sum()),
                  "decisions_differing": int(((a >= 0.6) != (b >= 0.6)).sum()),
                  "max_abs_diff": float(np.abs(a - b).max()), "median_abs_diff": float(np.median(np.abs(a - b)))}))
