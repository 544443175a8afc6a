"""The names acgpr's layers share, defined once: pipe materials and fills, the classifier's
classes, the real-B-scan detector's classes, image file suffixes and the Gymnasium id.

A name list here is the order of every array indexed by it (class indices of labels, columns
of probability vectors, confusion-matrix rows). The ground layer: imports nothing.
"""

from __future__ import annotations

__all__ = ["MATERIALS", "FILLS", "UTILITY_FILLS", "CLASSES", "DETECTOR_CLASSES", "IMAGE_SUFFIXES", "ENV_ID"]

#: Pipe materials of the soil scenes, also the material classifier's classes (in this order).
MATERIALS: tuple[str, ...] = ("metal", "pvc", "concrete")
#: What fills a pipe's bore ("solid": no bore).
FILLS: tuple[str, ...] = ("solid", "air", "water")
#: What fills a pipe's bore in the utilities world (and the pipe-physics probe): air, water, or
#: water part-way up the bore ("partial", a free surface at the scene's fill level). Its pipes
#: are labelled with :data:`MATERIALS` (steel and ductile iron are metal; a concrete pipe with
#: a rebar cage is concrete).
UTILITY_FILLS: tuple[str, ...] = ("air", "water", "partial")
#: The material classifier's classes: index k of a label or a probability vector is CLASSES[k].
CLASSES: tuple[str, ...] = MATERIALS
#: The real-B-scan detector's classes (P-GPR's YOLO ids 0 and 1: rebar and other pipes).
DETECTOR_CLASSES: tuple[str, ...] = ("steel", "pipe")
#: Image files read as B-scans (lower-case suffixes).
IMAGE_SUFFIXES: tuple[str, ...] = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
#: The survey environment's Gymnasium id.
ENV_ID = "acgpr/Survey-v0"
