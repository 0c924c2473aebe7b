"""Perception: per-point, vehicle-specific traversability from LiDAR/stereo clouds and camera images.

The method of "Safety through Perception: Multi-modal Traversability Analysis in rough outdoor
environments" (voxelisation with Point-Update-States, layer recognition, edges and step height, slope
by PCA, ground types from images, final assessment), see ``docs/method.md``. Scans arrive as
:class:`perception.io.Frame` (files, bags, the simulator) and go through one loop,
:func:`fuse_frames`; :meth:`TraversabilityAnalyser.save` / ``load`` keep the whole state in a map.
"""

from ._analyse_files import analyse_bag, analyse_files
from ._analyse_frames import AnalyseOptions, analyse_frames
from ._analyser import TraversabilityAnalyser
from ._assess import assess
from ._atomic import (
    atomic_dir,
    atomic_outputs,
    atomic_path,
    atomic_paths,
    check_outputs,
    write_bytes_atomic,
    write_json_atomic,
    write_text_atomic,
)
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
from ._colors import UNKNOWN_COLOR, class_colors, traversability_colors
from ._errors import ConfigError, InputError, ModelError, TravStackError
from ._labels import (
    ClassVotes,
    ProjectionParams,
    apply_camera_labels,
    fuse_votes,
    project_labels,
    visible_pixels,
)
from ._limits import MAX_ARRAY_BYTES, MAX_IMAGE_PIXELS, MAX_POINTS
from ._mapfile import MAP_FORMAT, MAP_VERSION
from ._params import VOXEL_RANGE_M, AnalysisParams
from ._pipeline import CLASS_SOURCES, ScanReport, fuse_frames
from ._results import ScanStats, UpdateResult
from ._segmentation import (
    MODEL_FORMAT,
    ModelInfo,
    Segmentation,
    Segmenter,
    overlay,
    read_image,
    segment_file,
    shipped_model_path,
)
from ._support import UNCONFIRMED_LAYER
from ._vehicle import DRIVES, Vehicle, load_vehicle, preset_names, vehicle_from_mapping
from ._vehicle import LIMITS as VEHICLE_LIMITS

__all__ = [
    "CLASS_COLORS",
    "CLASS_NAMES",
    "CLASS_SOURCES",
    "DRIVES",
    "FIELDS",
    "MAP_FORMAT",
    "MAP_VERSION",
    "MAX_ARRAY_BYTES",
    "MAX_IMAGE_PIXELS",
    "MAX_POINTS",
    "MODEL_FORMAT",
    "NUM_CLASSES",
    "UNCONFIRMED_LAYER",
    "UNKNOWN_CLASS",
    "UNKNOWN_COLOR",
    "VEHICLE_LIMITS",
    "VOXEL_RANGE_M",
    "AnalyseOptions",
    "AnalysedCloud",
    "AnalysisParams",
    "CameraModel",
    "ClassVotes",
    "ConfigError",
    "InputError",
    "ModelError",
    "ModelInfo",
    "ProjectionParams",
    "ScanReport",
    "ScanStats",
    "Segmentation",
    "Segmenter",
    "TravStackError",
    "TraversabilityAnalyser",
    "UpdateResult",
    "Vehicle",
    "analyse_bag",
    "analyse_files",
    "analyse_frames",
    "apply_camera_labels",
    "assess",
    "atomic_dir",
    "atomic_outputs",
    "atomic_path",
    "atomic_paths",
    "check_outputs",
    "class_colors",
    "class_id",
    "colors_to_ids",
    "fuse_frames",
    "fuse_votes",
    "ids_to_colors",
    "load_analysed",
    "load_vehicle",
    "overlay",
    "preset_names",
    "project_labels",
    "read_colormap",
    "read_image",
    "save_analysed",
    "segment_file",
    "shipped_model_path",
    "traversability_colors",
    "vehicle_from_mapping",
    "visible_pixels",
    "write_bytes_atomic",
    "write_json_atomic",
    "write_text_atomic",
]
