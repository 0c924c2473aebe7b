"""The run's rerun recording (``run.rrd``): the only module that imports rerun.

Entities (world frame, metres, z up):

* ``world/scan`` -- each scan's points, on the ``scan`` timeline (sequence) and ``sim_time``
  (duration, the scan's stamp); ``world/sensor`` the base pose of that scan; ``camera/<name>``
  the rendered image and, with ``labels = "model"``, ``camera/<name>/segmentation`` the UNet's classes.
* ``world/terrain/traversability`` and ``world/terrain/class`` -- the final analysed cloud coloured
  by T (red 0 -> green 1, grey unknown, not a driving surface) and by RUGD class (static).
* ``world/cost_grid`` -- the cost grid as an ``rr.GridMap`` (RGBA: log-scaled cost, black lethal,
  grey unknown), under the terrain; ``world/path`` the path as a line strip on the true ground;
  ``world/violations`` truly lethal cells under the footprint, if any (static).
* ``world/vehicle`` -- the vehicle driving the planned profile on the ``drive`` timeline (duration,
  10 Hz), a box of its length, width and height; ``speed/v``, ``speed/v_limit`` and
  ``speed/v_limit_true`` (the true terrain's limit) as ``rr.Scalars`` on the same timeline.

The stream is created with :meth:`RecordingStream.save` (a file sink, to a temporary file that
replaces ``run.rrd`` when the run ends) before anything is logged; with ``view`` a viewer is spawned
and gets the same stream (``set_sinks(FileSink, GrpcSink)``), never otherwise.
"""

from __future__ import annotations

import contextlib
import math
from pathlib import Path
from typing import Any

import numpy as np

from perception import CLASS_COLORS, CLASS_NAMES, Vehicle, atomic_path

from ._report import cost_rgba, t_colors
from .sim._scenario import Scenario

__all__ = ["RunRecorder"]

_DRIVE_HZ = 10.0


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
        rec = rr.RecordingStream("trav-stack", recording_id=f"{scenario.name}-{vehicle.name}-{scenario.seed}")
        if view:
            rr.spawn(connect=False, recording=rec)
            rec.set_sinks(rr.FileSink(str(tmp)), rr.GrpcSink())
        else:
            rec.save(tmp)
        self.rec = rec
        self.vehicle = vehicle
        rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log(
            "camera",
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
            name = shot.camera.name
            rec.log(f"camera/{name}", rr.Image(shot.image))
            if segmentations is not None and k < len(segmentations):
                rec.log(f"camera/{name}/segmentation", rr.SegmentationImage(segmentations[k].class_id))

    def log_result(self, result: Any) -> None:
        """Log the final terrain, the cost grid, the path and the drive along the speed profile."""
        rr, rec = self._rr, self.rec
        cloud, grid, truth, pl = result.cloud, result.grid, result.truth, result.plan
        rec.reset_time()
        z_floor = float(np.nanpercentile(cloud.xyz[:, 2], 1)) - 0.05 if len(cloud.xyz) else 0.0
        if len(cloud.xyz):
            rec.log(
                "world/terrain/traversability",
                rr.Points3D(cloud.xyz, colors=t_colors(cloud.traversability), radii=0.03),
                static=True,
            )
            ids = np.asarray(cloud.class_id, dtype=np.int64)
            colors = np.where(ids[:, None] >= 0, np.asarray(CLASS_COLORS)[np.clip(ids, 0, None)], 128).astype(
                np.uint8
            )
            rec.log("world/terrain/class", rr.Points3D(cloud.xyz, colors=colors, radii=0.03), static=True)
        rgba = cost_rgba(grid)
        h, w = grid.shape
        rec.log(
            "world/cost_grid",
            rr.GridMap(
                data=np.ascontiguousarray(rgba).tobytes(),
                format=rr.components.ImageFormat(
                    width=w, height=h, color_model="RGBA", channel_datatype="U8"
                ),
                cell_size=grid.resolution_m,
                translation=[float(grid.origin_xy_m[0]), float(grid.origin_xy_m[1]), z_floor],
                opacity=0.8,
            ),
            static=True,
        )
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
