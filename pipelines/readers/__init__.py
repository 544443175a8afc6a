"""One reader layer for B-scans (docs/design.md section 1): every file a user or a stage hands
acgpr as a B-scan is read here, and the CLI, the stages and the benchmarks share it.

- :func:`load_bscan` (:mod:`.bscan`): ``acgpr simulate`` npz, dataset shards, gprMax .out /
  merged .h5, grayscale images -> (traces, samples) array, sample period, kind;
- :func:`read_field_file` (:mod:`pipelines.formats`): GSSI DZT, pulseEKKO DT1/HD, MALA
  rd3/rd7, SEG-Y, field npz, with their headers;
- :mod:`.pgpr`: P-GPR's gray images and YOLO label files, its splits and where it lies.
- :mod:`.picture`: a B-scan picture (gray, gray stored as RGB/RGBA, or a colour map read as its
  luminance with a warning) as one gray image; :mod:`.radargram`: where the radargram lies in a
  screenshot's or export's frame (axes, labels, margins and status bars around it).

The learned detector's own view of any of these (a gray image and its geometry) is
:func:`pipelines.detector.inputs.read_for_detector`, built on these readers.
"""

from pipelines.formats import detect_format, read_field_file

from .bscan import load_bscan
from .pgpr import default_pgpr_root, read_gray_image, read_yolo_rows

__all__ = ["load_bscan", "read_field_file", "detect_format", "read_gray_image", "read_yolo_rows", "default_pgpr_root"]
