"""berrydet: a YOLOv2-style ripe/unripe strawberry detector (PyTorch, torchvision ops, pycocotools).

Trains on any COCO detection set (berrydata's first); ``berrydet.Detector`` is the reward oracle.
"""

__version__ = "0.1.0"


def __getattr__(name):  # lazy: importing berrydet does not import torch until needed
    if name == "Detector":
        from .detector import Detector

        return Detector
    raise AttributeError(name)
