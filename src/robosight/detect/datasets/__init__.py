"""Datasets for training a YOLO detector: conversion of Pascal VOC (:mod:`~.voc`) and COCO
(:mod:`~.coco`) annotations to YOLO labels (:mod:`~.yolo`), the train/val split with its
``data.yaml`` (:mod:`~.split`), and all three at once, all or nothing (:mod:`~.prepare`). Training
itself is :mod:`robosight.detect.train`.

The dataset format is Ultralytics': one text file per image (same stem, ``labels/`` beside ``images/``),
one line per box ``class cx cy w h``, all four normalized by the image's width and height to [0, 1],
``(cx, cy)`` the box centre. Pixel boxes follow the library convention (see
:mod:`robosight.detect.detections`): ``(0, 0)`` is the top-left *corner* of the top-left pixel, so a box
over pixel columns 10..19 is ``x1 = 10, x2 = 20``.
"""

from robosight.detect.datasets.coco import coco_to_yolo
from robosight.detect.datasets.prepare import DATASET_ENTRIES, PrepareReport, prepare_dataset
from robosight.detect.datasets.split import (
    IMAGE_SUFFIXES,
    SplitReport,
    check_images,
    find_images,
    split_dataset,
    write_data_yaml,
)
from robosight.detect.datasets.voc import voc_to_yolo
from robosight.detect.datasets.yolo import (
    ConversionReport,
    read_yolo_labels,
    xyxy_to_yolo,
    yolo_to_xyxy,
)

__all__ = [
    "DATASET_ENTRIES",
    "IMAGE_SUFFIXES",
    "ConversionReport",
    "PrepareReport",
    "SplitReport",
    "check_images",
    "coco_to_yolo",
    "find_images",
    "prepare_dataset",
    "read_yolo_labels",
    "split_dataset",
    "voc_to_yolo",
    "write_data_yaml",
    "xyxy_to_yolo",
    "yolo_to_xyxy",
]
