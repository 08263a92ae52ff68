"""Training a custom YOLO detector: dataset conversion, splitting, ``data.yaml`` and an offline trainer.

The dataset format is Ultralytics': one text file per image (same stem, ``labels/`` beside ``images/``),
one line per box ``class cx cy w h``, all four normalized by the image's width and height to [0, 1],
``(cx, cy)`` the box centre. Pixel boxes follow the library convention (see
:mod:`robosight.detect.detections`): ``(0, 0)`` is the top-left *corner* of the top-left pixel, so a box
over pixel columns 10..19 is ``x1 = 10, x2 = 20``.

Typical flow::

    report = voc_to_yolo("annotations/", "dataset_raw/labels")         # or coco_to_yolo(...)
    split = split_dataset("photos/", "dataset_raw/labels", "dataset", val_fraction=0.2, seed=0)
    data_yaml = write_data_yaml("dataset", report.class_names)
    best_pt = train_yolo(data_yaml, model="yolo11n.yaml", epochs=50, imgsz=640)

Nothing here touches the network: :func:`train_yolo` imports ultralytics lazily, switches its online
features off, and refuses a weights name that is not a local file instead of downloading it.

The code lives in :mod:`robosight.detect.datasets` (VOC, COCO, the split) and
:mod:`robosight.detect.train`; this module keeps the names it has always had.
"""

from robosight.detect import datasets
from robosight.detect.datasets import *  # noqa: F403
from robosight.detect.train import export_onnx as export_onnx
from robosight.detect.train import train_yolo

# The package's names (one list, kept there) and the trainer.
__all__ = ["train_yolo"]
__all__ += datasets.__all__
