"""A 3D replay of a played episode in the browser: one self-contained HTML file.

:func:`replay_html` takes a :class:`~hoapcom.sim.trace.RecordedEpisode` (the measured joint
angles, the base pose and the ball at every monitoring tick), poses the robot's Pinocchio model
with Pinocchio's ``MeshcatVisualizer`` at ``fps`` frames per second of the episode, adds the ball
and the support polygon, and writes meshcat's static HTML: the viewer's JavaScript, the scene and
the animation in one file that opens offline, with no server (drag to turn, scroll to zoom; the
animation panel at the top right plays, pauses and scrubs).

Needs the ``meshcat`` package (``pip install "hoapcom[viewer]"``). A meshcat server runs on
this machine (localhost) only while the file is written.
"""

from __future__ import annotations

import contextlib
import io
import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin
from hoapcom.sim.errors import SimError

from hoapcom.files import atomic_path

if TYPE_CHECKING:
    from hoapcom.sim.trace import RecordedEpisode

    from hoapcom.robot import Robot

__all__ = ["ReplayError", "replay_html", "replay_poses"]

VIEWER_EXTRA = 'pip install "hoapcom[viewer]"'
BALL_COLOUR = 0xFF7310
POLYGON_COLOUR = 0x2E8B57


class ReplayError(SimError):
    """A replay cannot be written: nothing recorded, a bad frame rate or meshcat missing."""


def replay_poses(
    recorded: RecordedEpisode, fps: float
) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """(t [s], Pinocchio configuration (nq,), ball centre (3,) m) every ``1 / fps`` s of the
    episode: the first monitoring tick at or after each frame time, as a video takes them."""
    if not (math.isfinite(fps) and 1.0 <= fps <= 100.0):
        raise ReplayError(f"fps must be between 1 and 100 frames per second, got {fps!r}")
    mons = recorded.trace.monitors
    if not mons:
        raise ReplayError("the episode has no monitoring ticks recorded: play it with a trace")
    out: list[tuple[float, np.ndarray, np.ndarray]] = []
    t0 = mons[0].t
    for m in mons:
        if m.t >= t0 + len(out) / fps - 1e-6:
            q = np.concatenate([m.base_position, m.base_quaternion, m.q])
            out.append((m.t, q, m.ball.copy()))
    return out


def replay_html(
    recorded: RecordedEpisode,
    robot: Robot,
    path: str | Path,
    *,
    fps: float = 30.0,
    ball_radius: float = 0.04,
    title: str = "",
) -> Path:
    """Write the episode's replay as one static HTML file (meshcat) at ``path``; returns it.

    ``robot`` is the model the episode played (its URDF gives the shapes); ``ball_radius`` [m]
    the world's ball. The animation has one keyframe per ``1 / fps`` s of the episode and loops.
    """
    try:
        import meshcat
        import meshcat.geometry as g
        import meshcat.transformations as tf
        from meshcat.animation import Animation
        from pinocchio.visualize import MeshcatVisualizer
    except ImportError:
        raise ReplayError(f"a 3D replay needs the meshcat package: {VIEWER_EXTRA}") from None
    poses = replay_poses(recorded, fps)
    model = robot.model
    nq = model.nq
    if poses[0][1].shape != (nq,):
        raise ReplayError(
            f"the trace's configuration has {poses[0][1].shape[0]} numbers, the robot's model "
            f"{nq}: replay it with the robot the episode played"
        )
    visual = pin.buildGeomFromUrdf(model, str(robot.urdf_path), pin.GeometryType.VISUAL)
    with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints its URL
        vis = meshcat.Visualizer()
    try:
        viz = MeshcatVisualizer(model, visual, visual)
        viz.initViewer(viewer=vis)
        viz.loadViewerModel(rootNodeName="hoap2")
        vis["ball"].set_object(
            g.Sphere(ball_radius), g.MeshLambertMaterial(color=BALL_COLOUR, reflectivity=0.4)
        )
        poly = np.asarray(recorded.polygon, dtype=float)
        ring = np.vstack([poly, poly[:1]])
        pts = np.vstack([ring[:, 0], ring[:, 1], np.full(len(ring), 0.001)])
        vis["support_polygon"].set_object(
            g.Line(g.PointsGeometry(pts), g.LineBasicMaterial(color=POLYGON_COLOUR, linewidth=3))
        )
        # the camera from the robot's right and front (meshcat's camera frame is y-up), looking
        # at the robot's waist between the robot and the ball
        vis["/Cameras/default"].set_transform(tf.translation_matrix([0.06, 0.0, 0.2]))
        vis["/Cameras/default/rotated/<object>"].set_property("position", [0.5, 0.35, 0.85])
        anim = Animation(default_framerate=fps)
        for k, (_, q, ball) in enumerate(poses):
            with anim.at_frame(vis, k) as frame:
                viz.viewer = frame
                viz.display(q)
                frame["ball"].set_transform(tf.translation_matrix(ball))
        viz.viewer = vis
        viz.display(poses[0][1])
        vis["ball"].set_transform(tf.translation_matrix(poses[0][2]))
        vis.set_animation(anim, play=True, repetitions=1)
        html = vis.static_html()
        if title:
            from html import escape

            html = html.replace("<title>MeshCat</title>", f"<title>{escape(title)}</title>", 1)
    finally:
        sock = getattr(vis.window, "zmq_socket", None)
        if sock is not None:
            sock.close(linger=0)  # nothing pending: the scene is in ``html`` already
        proc = getattr(vis.window, "server_proc", None)
        if proc is not None:
            proc.kill()
            proc.wait()
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(html, encoding="utf-8")
    return path
