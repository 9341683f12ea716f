"""The 3D scene of ``hsc teleop``'s page: the cell's bodies, the TCP frame, the master station
and the sphere models, built once and moved to each snapshot.

Frames: the scene is the world frame (z up, metres); the master station (the gizmo, the device
workspace sphere, the device handle and the cue arrow) is drawn at :data:`STATION_POSITION`, the
device workspace enlarged ``mapping.station_scale`` times.

Arm A's joints at a limit (``Snapshot.blocks``) are shown on the arm: the link a joint moves is
drawn red (:data:`~hsc.teleop.geometry.BLOCKED_RGB`) while the joint blocks a commanded direction,
yellow (:data:`~hsc.teleop.geometry.YIELDED_RGB`) while the autonomy yields to it, and in its
model colour again once the joint leaves the limit.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import viser

from hsc.geometry import so3_exp
from hsc.teleop.geometry import block_colours, geom_poses, joint_link_geoms, proximity_colours, scene_geoms
from hsc.teleop.mapping import matrix_to_quaternion
from hsc.teleop.session import TeleopSession
from hsc.teleop.snapshot import Snapshot

__all__ = ["CAMERA_LOOK_AT", "CAMERA_POSITION", "CUE_SCALE", "STATION_POSITION", "TORQUE_SCALE", "SceneView"]

STATION_POSITION = np.array([0.45, -1.00, 0.25])  # [m] world: rest pose of the gizmo (identity rotation)
CAMERA_POSITION = (1.05, -2.0, 1.15)  # [m] initial view of every tab
CAMERA_LOOK_AT = (0.1, -0.4, 0.3)
CUE_SCALE = 0.02  # [m/N] length of the cue arrow per newton
TORQUE_SCALE = 0.2  # [m/(N m)]


class SceneView:
    """The scene of all tabs (module docstring): built at construction, moved by :meth:`push`."""

    def __init__(self, server: viser.ViserServer, session: TeleopSession) -> None:
        self.server = server
        self.session = session
        scene = server.scene
        scene.add_grid("/floor", width=4.0, height=4.0, cell_size=0.25, plane="xy", position=(0.0, 0.0, 0.0))
        model = session.model
        self._geoms = [g for g in scene_geoms(model) if g.kind != "plane"]
        self._geom_ids = np.array([g.geom for g in self._geoms], dtype=np.intp)
        data = session.copy_plant_data()
        positions, quats = geom_poses(data, self._geom_ids)
        self._geom_handles = []
        for spec, p, q in zip(self._geoms, positions, quats, strict=True):
            name = "/scene/" + spec.name.replace("/", "_")
            h: Any
            if spec.kind == "box":
                h = scene.add_box(name, dimensions=tuple(2 * spec.size), color=spec.rgb, position=p, wxyz=q)
            elif spec.kind == "cylinder":
                h = scene.add_cylinder(name, radius=float(spec.size[0]), height=float(2 * spec.size[1]),
                                       color=spec.rgb, position=p, wxyz=q)
            elif spec.kind == "capsule":
                h = scene.add_cylinder(name, radius=float(spec.size[0]),
                                       height=float(2 * (spec.size[1] + spec.size[0])), color=spec.rgb,
                                       position=p, wxyz=q)
            else:
                h = scene.add_icosphere(name, radius=float(spec.size[0]), color=spec.rgb, position=p, wxyz=q)
            self._geom_handles.append(h)
        # arm A's joints: the handles (indices into _geom_handles) of the link each joint moves
        position_of = {int(g): i for i, g in enumerate(self._geom_ids)}
        self._joint_links = tuple(tuple(position_of[int(g)] for g in geoms if int(g) in position_of)
                                  for geoms in joint_link_geoms(model, session.plant.scene.arm_a.qpos))
        self._colours: list[tuple[int, int, int]] = [spec.rgb for spec in self._geoms]  # as last sent
        self._tcp = scene.add_frame("/tcp", axes_length=0.08, axes_radius=0.004)
        # master station
        profile = session.profile
        scale = session.mapping.station_scale
        scene.add_icosphere("/station/workspace", radius=profile.workspace_radius * scale, color=(120, 160, 255),
                            opacity=0.12, position=STATION_POSITION)
        scene.add_label("/station/label", "master (drag the gizmo)", position=STATION_POSITION + [0, 0, 0.25])
        self._device_marker = scene.add_frame("/station/device", axes_length=0.07, axes_radius=0.005,
                                              position=STATION_POSITION)
        scene.add_icosphere("/station/device/ball", radius=0.018, color=(250, 250, 250))
        self._hand_marker = scene.add_frame("/station/hand", axes_length=0.05, axes_radius=0.002,
                                            position=STATION_POSITION)
        self._cue = scene.add_arrows("/station/cue", points=np.zeros((2, 2, 3)), colors=np.array(
            [[255, 60, 30], [200, 60, 220]]), shaft_radius=0.006, head_radius=0.016, head_length=0.03)
        # sphere models (hidden until asked)
        import trimesh

        ball = trimesh.creation.icosphere(subdivisions=1, radius=1.0)
        self._ball = (np.asarray(ball.vertices, dtype=np.float32), np.asarray(ball.faces, dtype=np.uint32))
        self._sphere_handles: dict[str, Any] = {}

    def push(self, snap: Snapshot) -> None:
        """Move everything to the state of ``snap`` (one atomic update of all tabs)."""
        mats = snap.geom_xmat[self._geom_ids]
        positions = snap.geom_xpos[self._geom_ids]
        scale = self.session.mapping.station_scale
        with self.server.atomic():
            for spec, handle, p, m in zip(self._geoms, self._geom_handles, positions, mats, strict=True):
                if spec.moving:
                    handle.position = p
                    handle.wxyz = matrix_to_quaternion(m.reshape(3, 3))
            self._tcp.position = snap.T_world_tcp[:3, 3]
            self._tcp.wxyz = matrix_to_quaternion(snap.T_world_tcp[:3, :3])
            p_dev = STATION_POSITION + scale * snap.device.position
            self._device_marker.position = p_dev
            self._device_marker.wxyz = matrix_to_quaternion(so3_exp(snap.device.rotation))
            self._hand_marker.position = STATION_POSITION + scale * snap.setpoint.position
            self._hand_marker.wxyz = matrix_to_quaternion(so3_exp(snap.setpoint.rotation))
            cue = snap.f_m
            points = np.array([[p_dev, p_dev + CUE_SCALE * cue[:3]], [p_dev, p_dev + TORQUE_SCALE * cue[3:]]])
            self._cue.points = points.astype(np.float32)
            if snap.spheres_a is not None:
                self._show_spheres(snap)
            self._colour_blocks(snap)

    def link_colours(self, joint: int) -> list[tuple[int, int, int]]:
        """The colours of the scene handles of arm A's link moved by ``joint`` (0-based), as the
        handles hold them (what the tabs are sent)."""
        colours = [self._geom_handles[i].color for i in self._joint_links[joint]]
        return [(int(c[0]), int(c[1]), int(c[2])) for c in colours]

    def _colour_blocks(self, snap: Snapshot) -> None:
        """Colour the links of the joints at a limit, and put back the model colour of the others
        (a colour is sent only when it changes)."""
        wanted = block_colours(snap.blocks)
        for joint, links in enumerate(self._joint_links):
            for i in links:
                rgb = wanted.get(joint, self._geoms[i].rgb)
                if self._colours[i] != rgb:
                    self._geom_handles[i].color = rgb
                    self._colours[i] = rgb

    def hide_spheres(self) -> None:
        for handle in self._sphere_handles.values():
            handle.visible = False

    def _show_spheres(self, snap: Snapshot) -> None:
        for side, spheres in (("a", snap.spheres_a), ("b", snap.spheres_b)):
            if spheres is None:
                continue
            centres, radii, clearance = spheres
            colours = proximity_colours(clearance)
            handle = self._sphere_handles.get(side)
            if handle is None or len(handle.batched_positions) != len(centres):
                if handle is not None:
                    handle.remove()
                self._sphere_handles[side] = self.server.scene.add_batched_meshes_simple(
                    f"/spheres/{side}", self._ball[0], self._ball[1],
                    batched_wxyzs=np.tile([1.0, 0.0, 0.0, 0.0], (len(centres), 1)),
                    batched_positions=centres, batched_scales=radii, batched_colors=colours, opacity=0.45,
                    lod="off", cast_shadow=False, receive_shadow=False)
            else:
                handle.batched_positions = centres
                handle.batched_colors = colours
                handle.visible = True
