"""berrydata: procedural strawberry plants rendered in pybullet, annotated as COCO datasets.

The pipeline is Algorithm 1 of Sather & Zhang: for each plant, for each view sampled uniformly in
the workspace J, render the image, project each berry's bounding sphere to a box and keep the boxes
of berries that are not occluded.
"""

__version__ = "0.1.0"
