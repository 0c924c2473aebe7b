"""Perception: per-point, vehicle-specific traversability from LiDAR/stereo clouds and camera images.

The method of "Safety through Perception: Multi-modal Traversability Analysis in rough outdoor
environments" (voxelisation with Point-Update-States, layer recognition, edges and step height, slope
by PCA, ground types from images, final assessment), see ``docs/method.md``.
"""

from ._atomic import atomic_path, write_bytes_atomic, write_json_atomic, write_text_atomic
from ._camera import CameraModel
from ._classes import (
    CLASS_COLORS,
    CLASS_NAMES,
    NUM_CLASSES,
    UNKNOWN_CLASS,
    class_id,
    colors_to_ids,
    ids_to_colors,
    read_colormap,
)
from ._cloud import FIELDS, AnalysedCloud, load_analysed, save_analysed
from ._errors import ConfigError, InputError, ModelError, TravStackError
from ._vehicle import DRIVES, Vehicle, load_vehicle, preset_names, vehicle_from_mapping

__all__ = [
    "CLASS_COLORS",
    "CLASS_NAMES",
    "DRIVES",
    "FIELDS",
    "NUM_CLASSES",
    "UNKNOWN_CLASS",
    "AnalysedCloud",
    "CameraModel",
    "ConfigError",
    "InputError",
    "ModelError",
    "TravStackError",
    "Vehicle",
    "atomic_path",
    "class_id",
    "colors_to_ids",
    "ids_to_colors",
    "load_analysed",
    "load_vehicle",
    "preset_names",
    "read_colormap",
    "save_analysed",
    "vehicle_from_mapping",
    "write_bytes_atomic",
    "write_json_atomic",
    "write_text_atomic",
]
