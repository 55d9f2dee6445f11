"""berrydet: YOLOv2-style ripe/unripe strawberry detector (see the berrydet issue)."""
