"""Looking at one play: its video, the side-by-side video, the 3D replay and the traces figure.

:func:`look_at_play` replays a policy's episode with recorders attached
(:func:`hoapcom.sim.trace.record_episode`), checks that it is the episode that was evaluated,
bit for bit, and writes what :class:`LookRequest` asks for into the evaluation's folder.
``python -m hoapcom.evaluate --video --versus hold --html --traces`` is its command line.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hoapcom.errors import HoapcomError

if TYPE_CHECKING:
    from hoapcom.app.checkpoints import SeedCheckpoint
    from hoapcom.app.config import RunConfig
    from hoapcom.sim.episode import PunchEnv
    from hoapcom.sim.trace import RecordedEpisode

__all__ = ["GIF_EVERY", "GIF_SCALE", "LookError", "LookRequest", "look_at_play", "policy_label"]

#: the GIF keeps every third frame (10 per second at 30 fps) at 3/4 size: a few hundred kB
GIF_EVERY = 3
GIF_SCALE = 0.75


class LookError(HoapcomError):
    """A look at a play cannot be made (bad frame rate, a replay that differs)."""


@dataclass(frozen=True)
class LookRequest:
    """What to write about one play (``--video``, ``--versus``, ``--html``, ``--traces``)."""

    video: bool = False
    versus: str | None = None  # another policy's play on the left of the video
    html: bool = False
    traces: bool = False
    fps: float = 30.0

    def any(self) -> bool:
        return self.video or self.html or self.traces

    def check(self) -> None:
        """:class:`LookError` for a frame rate outside 1-100 frames per second."""
        if not (isinstance(self.fps, (int, float)) and math.isfinite(self.fps)):
            raise LookError(f"--fps must be a number of frames per second, got {self.fps!r}")
        from hoapcom.sim.video import MAX_FPS

        if not 1.0 <= self.fps <= MAX_FPS:
            raise LookError(
                f"--fps {self.fps:g}: give 1-{MAX_FPS:g} frames per second (the robot is "
                "measured every 10 ms)"
            )


def policy_label(spec: str, ckpt: SeedCheckpoint | None) -> str:
    """A short name of a policy for a frame's label: ``hold``, ``constant 0.05 m/s ...`` or the
    run folder, seed and checkpoint of a learned one."""
    if ckpt is None:
        if spec == "hold":
            return "hold (the CoM held)"
        return spec.replace("constant:", "constant ").replace("@", " m/s, ") + (
            "" if "@" in spec else " m/s"
        )
    path = Path(spec)
    run = path.parent.parent.name or "run"
    return f"{run}, seed {ckpt.seed} ({path.stem}, episode {ckpt.episode})"


def _same_episode(first: dict[str, list[Any]], recorded: RecordedEpisode) -> bool:
    """The replay's transitions equal the evaluated episode's trajectory, bit for bit."""
    tr = recorded.transitions
    return (
        [float(x.t) for x in tr] == first["t"]
        and [float(x.com_x) for x in tr] == first["com_x_m"]
        and [None if x.action is None else float(x.action) for x in tr] == first["action"]
        and [float(x.reward) for x in tr] == first["reward"]
    )


def _replay(
    env: PunchEnv, policy: Any, trajectory: dict[str, list[Any]] | None, recorders: tuple
) -> RecordedEpisode:
    from hoapcom.sim.trace import record_episode

    recorded = record_episode(env, policy, recorders)
    if trajectory is not None and not _same_episode(trajectory, recorded):
        raise LookError(
            "the replay with recorders differs from the evaluated episode: please report this "
            "(a recorder must only read the simulation)"
        )
    return recorded


def look_at_play(
    env: PunchEnv,
    policy: Any,
    trajectory: dict[str, list[Any]],
    out: Path,
    request: LookRequest,
    config: RunConfig,
    label: str = "",
) -> dict[str, Any]:
    """Replay ``policy`` in ``env`` with recorders and write the looks into ``out``.

    ``trajectory`` is the evaluated episode's (:func:`hoapcom.app.rollouts.play`); the replay
    must equal it. Returns, for the evaluation's summary, the written files' names by kind
    (``video``, ``versus``, ``replay``, ``traces``) and the videos' frame counts and rates
    (``video_frames``, ``video_fps``, ...).
    """
    request.check()
    written: dict[str, Any] = {}
    grabber = None
    if request.video:
        from hoapcom.sim.video import FrameGrabber

        grabber = FrameGrabber(fps=request.fps, label=label, ball_mass=config.world.ball_mass)
    recorded = _replay(env, policy, trajectory, (grabber,) if grabber else ())
    if grabber is not None:
        from hoapcom.sim.video import side_by_side, write_gif, write_video

        frames, stem = grabber.frames, "video"
        if request.versus is not None:
            other, other_label = _versus_policy(request.versus, config)
            left = FrameGrabber(
                fps=request.fps, label=other_label, ball_mass=config.world.ball_mass
            )
            _replay(env, other, None, (left,))
            frames, stem = side_by_side(left.frames, grabber.frames), "versus"
        mp4 = write_video(frames, out / f"{stem}.mp4", request.fps)
        gif = write_gif(frames, out / f"{stem}.gif", request.fps, every=GIF_EVERY, scale=GIF_SCALE)
        written[stem] = [mp4.name, gif.name]
        written[f"{stem}_frames"] = len(frames)
        written[f"{stem}_fps"] = float(request.fps)
    if request.html:
        from hoapcom.sim.replay import replay_html

        html = replay_html(
            recorded,
            env.robot,
            out / "replay.html",
            fps=request.fps,
            ball_radius=config.world.ball_radius,
            title=label or "hoapcom replay",
        )
        written["replay"] = [html.name]
    if request.traces:
        from hoapcom.app.trace_figure import plot_traces

        pdf, png = plot_traces(recorded, out / "traces", title=label)
        written["traces"] = [pdf.name, png.name]
    return written


def _versus_policy(spec: str, config: RunConfig) -> tuple[Any, str]:
    """The ``--versus`` policy, played in the evaluated policy's world (``config``)."""
    from hoapcom.sim.policies import parse_policy

    if spec == "hold" or spec.startswith("constant:"):
        return parse_policy(spec), policy_label(spec, None)
    from hoapcom.app.adapters import LearnedPolicy, make_scaler
    from hoapcom.app.checkpoints import read_seed_checkpoint

    ckpt = read_seed_checkpoint(spec)
    return LearnedPolicy(ckpt.policy(), make_scaler(ckpt.config)), policy_label(spec, ckpt)
