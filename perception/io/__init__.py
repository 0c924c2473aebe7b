"""Readers for what real robots record: point clouds (and, with later modules, calibration, poses, bags)."""

from ._clouds import CLOUD_SUFFIXES, read_cloud

__all__ = ["CLOUD_SUFFIXES", "read_cloud"]
