"""The run's rerun recording (``run.rrd``): the only module that imports rerun.

Entities (world frame, metres, z up):

* ``world/scan`` -- each scan's points, on the ``scan`` timeline (sequence) and ``sim_time``
  (duration, the scan's stamp); ``world/sensor`` the base pose of that scan.
* ``world/camera/<name>`` -- each camera: its pose in the world (``Transform3D``, camera from world
  inverted), its ``Pinhole`` (K, resolution, RDF optical axes) and the rendered ``Image``, so the
  viewer places the picture in 3-D; with ``labels = "model"``, ``world/camera/<name>/segmentation``
  the segmentation model's classes in RUGD colours.
* ``world/terrain/traversability`` and ``world/terrain/class`` -- the final analysed cloud coloured
  by T (red 0 -> green 1, grey unknown, not a driving surface) and by RUGD class (static).
* ``world/cost_grid`` -- the cost grid's values as an ``rr.GridMap``: the Nav2 profile's occupancy
  (``costmap.occupancy_from_cost``: 0-98 graded, 99 inscribed, 100 lethal, 255 unknown; what the ROS
  map holds) in one U8 channel with rerun's ``Costmap`` colour map, under the terrain;
  ``grid/<layer>`` every layer of the grid as an ``rr.Tensor`` of its own values (row 0 = the
  highest y, as a picture); ``world/path`` the path as a line strip on the true ground;
  ``world/violations`` truly lethal cells under the footprint, if any (static).
* ``world/vehicle`` -- the vehicle driving the planned profile on the ``drive`` timeline (duration,
  10 Hz), a box of its length, width and height; ``speed/v``, ``speed/v_limit`` and
  ``speed/v_limit_true`` (the true terrain's limit) as ``rr.Scalars`` on the same timeline.

The stream is created with :meth:`RecordingStream.save` (a file sink, to a temporary file that
replaces ``run.rrd`` when the run ends) before anything is logged; with ``view`` a viewer is spawned
and gets the same stream (``set_sinks(FileSink, GrpcSink)``), never otherwise. Each run has its own
recording id (:func:`recording_id`: scenario, vehicle, seed, UTC time and a random suffix), kept in
``metrics.json``, so that two recordings open in one viewer stay apart.
"""

from __future__ import annotations

import contextlib
import math
import time
import uuid
from pathlib import Path
from typing import Any

import numpy as np

from costmap import occupancy_from_cost
from perception import CLASS_COLORS, CLASS_NAMES, Vehicle, atomic_path, class_colors, traversability_colors
from perception.io import invert_rigid

from .sim._scenario import Scenario

__all__ = ["RunRecorder", "recording_id"]

_DRIVE_HZ = 10.0


def recording_id(scenario: Scenario, vehicle: Vehicle) -> str:
    """A recording id of its own for each run: ``<scenario>-<vehicle>-<seed>-<UTC time>-<8 hex>``."""
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    return f"{scenario.name}-{vehicle.name}-{scenario.seed}-{stamp}-{uuid.uuid4().hex[:8]}"


class RunRecorder:
    """Writes one run's recording; :meth:`log_scan` per frame, :meth:`log_result` once, then :meth:`close`.

    Parameters
    ----------
    path : path
        The ``.rrd`` file (replaced atomically on :meth:`close`).
    scenario : Scenario
    vehicle : Vehicle
    view : bool
        Also stream to a spawned rerun viewer.
    """

    def __init__(self, path: str | Path, scenario: Scenario, vehicle: Vehicle, *, view: bool = False) -> None:
        import rerun as rr

        self._rr = rr
        self._stack = contextlib.ExitStack()
        tmp = self._stack.enter_context(atomic_path(path))
        self.recording_id = recording_id(scenario, vehicle)
        rec = rr.RecordingStream("trav-stack", recording_id=self.recording_id)
        if view:
            rr.spawn(connect=False, recording=rec)
            rec.set_sinks(rr.FileSink(str(tmp)), rr.GrpcSink())
        else:
            rec.save(tmp)
        self.rec = rec
        self.vehicle = vehicle
        rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log(
            "world/camera",
            rr.AnnotationContext(
                [(i, name, tuple(int(c) for c in CLASS_COLORS[i])) for i, name in enumerate(CLASS_NAMES)]
            ),
            static=True,
        )

    def log_scan(self, frame: Any, segmentations: list[Any] | None = None) -> None:
        """Log one frame: its scan, the base pose and the camera images (and their segmentation)."""
        rr, rec = self._rr, self.rec
        rec.set_time("scan", sequence=int(frame.index))
        rec.set_time("sim_time", duration=frame.stamp_s)
        rec.log("world/scan", rr.Points3D(frame.points, colors=(150, 150, 220), radii=0.02))
        T = np.asarray(frame.T_world_from_base)
        rec.log("world/sensor", rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]))
        for k, shot in enumerate(frame.images):
            cam = shot.camera
            path = f"world/camera/{cam.name}"
            world_from_cam = invert_rigid(cam.T_cam_from_ref)
            rec.log(path, rr.Transform3D(translation=world_from_cam[:3, 3], mat3x3=world_from_cam[:3, :3]))
            rec.log(
                path,
                rr.Pinhole(
                    image_from_camera=cam.K,
                    resolution=[cam.width, cam.height],
                    camera_xyz=rr.ViewCoordinates.RDF,
                ),
            )
            rec.log(path, rr.Image(shot.image))
            if segmentations is not None and k < len(segmentations):
                rec.log(f"{path}/segmentation", rr.SegmentationImage(segmentations[k].class_id))

    def log_result(self, result: Any) -> None:
        """Log the final terrain, the cost grid, the path and the drive along the speed profile."""
        rr, rec = self._rr, self.rec
        cloud, grid, truth, pl = result.cloud, result.grid, result.truth, result.plan
        rec.reset_time()
        z_floor = float(np.nanpercentile(cloud.xyz[:, 2], 1)) - 0.05 if len(cloud.xyz) else 0.0
        if len(cloud.xyz):
            rec.log(
                "world/terrain/traversability",
                rr.Points3D(cloud.xyz, colors=traversability_colors(cloud.traversability), radii=0.03),
                static=True,
            )
            colors = class_colors(cloud.class_id)
            rec.log("world/terrain/class", rr.Points3D(cloud.xyz, colors=colors, radii=0.03), static=True)
        self._log_grid(grid, z_floor)
        if not pl.ok:
            return
        z = np.nan_to_num(truth.sample("height", pl.poses[:, :2]), nan=z_floor) + 0.1
        rec.log(
            "world/path",
            rr.LineStrips3D([np.column_stack([pl.poses[:, :2], z])], colors=(30, 120, 255), radii=0.05),
            static=True,
        )
        safety = result.safety
        if safety is not None and len(safety.violation_xy_m):
            vz = np.nan_to_num(truth.sample("height", safety.violation_xy_m), nan=z_floor) + 0.15
            rec.log(
                "world/violations",
                rr.Points3D(np.column_stack([safety.violation_xy_m, vz]), colors=(255, 0, 0), radii=0.06),
                static=True,
            )
        v = self.vehicle
        rec.log(
            "world/vehicle/body",
            rr.Boxes3D(
                half_sizes=[[v.length / 2, v.width / 2, v.height_min / 2]],
                centers=[[0, 0, v.height_min / 2]],
                colors=(255, 160, 0),
            ),
            static=True,
        )
        prof = pl.profile
        seg = np.hypot(*np.diff(pl.poses[:, :2], axis=0).T)
        s_vert = np.concatenate([[0.0], np.cumsum(seg)])
        step = max(1, round(1.0 / (_DRIVE_HZ * float(np.median(np.diff(prof.t))))) if len(prof.t) > 1 else 1)
        idx = np.unique(np.append(np.arange(0, len(prof.t), step), len(prof.t) - 1))
        x = np.interp(prof.s[idx], s_vert, pl.poses[:, 0])
        y = np.interp(prof.s[idx], s_vert, pl.poses[:, 1])
        k = np.clip(np.searchsorted(s_vert, prof.s[idx], side="right") - 1, 0, len(pl.poses) - 1)
        yaw = pl.poses[k, 2]
        zz = np.nan_to_num(truth.sample("height", np.column_stack([x, y])), nan=z_floor)
        v_true = result.true_limit_mps
        for j, i in enumerate(idx):
            rec.set_time("drive", duration=float(prof.t[i]))
            rec.log(
                "world/vehicle",
                rr.Transform3D(
                    translation=[x[j], y[j], zz[j]],
                    rotation_axis_angle=rr.RotationAxisAngle(axis=[0, 0, 1], radians=float(yaw[j])),
                ),
            )
            rec.log("speed/v", rr.Scalars(float(prof.v[i])))
            rec.log("speed/v_limit", rr.Scalars(float(prof.v_limit[i])))
            if v_true is not None and math.isfinite(v_true[i]):
                rec.log("speed/v_limit_true", rr.Scalars(float(v_true[i])))

    def _log_grid(self, grid: Any, z_floor: float) -> None:
        """The cost grid's values: the Nav2 profile as a GridMap in the world, every layer as a tensor."""
        rr, rec = self._rr, self.rec
        occ = occupancy_from_cost(grid.cost, grid.layers.get("lethal")).view(np.uint8)  # -1 -> 255
        h, w = grid.shape
        rec.log(
            "world/cost_grid",
            rr.GridMap(
                data=np.ascontiguousarray(occ).tobytes(),  # row 0 = lowest y, as an OccupancyGrid
                format=rr.components.ImageFormat(width=w, height=h, color_model="L", channel_datatype="U8"),
                cell_size=grid.resolution_m,
                translation=[float(grid.origin_xy_m[0]), float(grid.origin_xy_m[1]), z_floor],
                colormap=rr.components.Colormap.Costmap,
                opacity=0.8,
            ),
            static=True,
        )
        for name, layer in grid.layers.items():
            rec.log(
                f"grid/{name}",
                rr.Tensor(np.ascontiguousarray(layer[::-1]), dim_names=["y", "x"]),
                static=True,
            )

    def close(self) -> None:
        """Flush the stream and move the file into place."""
        self.rec.flush()
        self.rec.disconnect()
        self._stack.close()

    def abort(self) -> None:
        """Stop the stream and remove the temporary file (on an error)."""
        with contextlib.suppress(Exception):
            self.rec.disconnect()
        self._stack.__exit__(RuntimeError, RuntimeError("run aborted"), None)
