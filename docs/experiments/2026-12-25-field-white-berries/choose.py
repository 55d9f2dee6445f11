"""RULE.txt's choice on the validation photos: the candidate is better if its val AP50 (512 px, --tta) is
above the highest of the default's three seeds and its recall at the reward point not below the lowest."""
import json
import sys

DEFAULT_AP50 = (0.7079, 0.6758, 0.6911)  # seeds 0, 1, 2: metrics-field-val-512-tta.json
DEFAULT_RECALL = (0.8092, 0.7928, 0.8158)
m = json.load(open(sys.argv[1]))
assert m["split"] == "val" and m["img_size"] == 512 and m["tta"], "the rule's setting"
ap50, recall = m["AP50"], m["operating_point"]["recall"]
better = ap50 > max(DEFAULT_AP50) and recall >= min(DEFAULT_RECALL)
print(f"candidate val AP50 {ap50:.4f} (default's seeds {', '.join(map(str, DEFAULT_AP50))}), recall at 0.6 "
      f"{recall:.4f} (default's {', '.join(map(str, DEFAULT_RECALL))}): {'better' if better else 'not better'}")
