"""Figure 8 of the paper (``fig8_control.png``): the control signal and the head's path.

The control signal (−1 left, 0 straight, +1 right) over time, online and replayed
(:func:`command_steps`), and the head module's trajectory in the floor plane with the snake
at the start and end, the target pole and any look-alike poles (:func:`read_control`; the
poles from the recording's ``/scene``, parsed by :class:`eventkit.scene.model.Scene`, drawn where
they are at the end of the recording, with their paths if they move).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from eventkit.io.replayfile import first_group, read_dataset
from eventkit.io.schema import (
    CONTROL,
    GROUND_TRUTH,
    ROBOT,
    SCENE,
    SCENE_ATTR,
    h5path,
    online,
    rooted,
)
from eventkit.scene.model import Scene
from pipelines.fig_common import FigureSkippedWarning, Missing, empty, new_figure, xy_columns


def command_steps(t_us, command, *, initial: int = 0,
                  t_end_us: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Step-plot series of decisions: the command in force from each decision on.

    ``initial`` is in force from t = 0 until the first decision (the robot goes straight until
    it has decided); the last decision is held until ``t_end_us`` when given.

    Returns
    -------
    t_s : (K,) float ndarray
        Seconds, for ``drawstyle="steps-post"``.
    command : (K,) int ndarray
        −1, 0 or +1.

    Examples
    --------
    >>> t, c = command_steps([150_000, 200_000], [1, 0], t_end_us=1_000_000)
    >>> t.tolist(), c.tolist()
    ([0.0, 0.15, 0.2, 1.0], [0, 1, 0, 0])
    """
    t = np.asarray(t_us, np.int64)
    c = np.asarray(command, np.int64)
    if t.size == 0 or t[0] > 0:
        t = np.concatenate([[0], t])
        c = np.concatenate([[initial], c])
    if t_end_us is not None and t_end_us > t[-1]:
        t = np.concatenate([t, [t_end_us]])
        c = np.concatenate([c, c[-1:]])
    return t / 1e6, c


@dataclass(frozen=True, kw_only=True, eq=False)
class ControlTrack:
    """Control signals and the head's trajectory for Figure 8 (any part may be empty)."""

    online_t_us: np.ndarray
    """(N,) int64: times of the online decisions, µs."""
    online_command: np.ndarray
    """(N,) int8: −1 left, 0 straight, +1 right."""
    replay_t_us: np.ndarray
    """(M,) int64: times of the replay's decisions, µs (empty without a replay)."""
    replay_command: np.ndarray
    """(M,) int8."""
    initial_command: int
    """Command in force before the first decision (``/robot/command[0]``, else 0)."""
    t_end_us: int
    """End of the recording, µs (last ground-truth or robot sample, else last decision)."""
    traj_t_us: np.ndarray
    """(K,) int64: ground-truth times, µs."""
    traj_xy: np.ndarray
    """(K, 2) float64: the camera's (head module's) x, y in the world, m."""
    body_start_xy: np.ndarray
    """(16, 2) float32: the modules' x, y at the first ground-truth sample (or empty)."""
    body_end_xy: np.ndarray
    """(16, 2) float32: the modules' x, y at the last ground-truth sample (or empty)."""
    pole_xy: tuple[float, float] | None
    """The target pole's axis at the end (``t_end_us``), m (from the ``/scene`` JSON; a
    moving pole placed with :meth:`eventkit.scene.model.Pole.at`)."""
    pole_radius_m: float | None
    """Its radius, m."""
    pole_start_xy: tuple[float, float] | None = None
    """The target's axis at t = 0, m (differs from :attr:`pole_xy` if the pole moves)."""
    lookalikes: tuple[tuple[tuple[float, float], tuple[float, float], float], ...] = ()
    """The scene's look-alike poles: ``((x, y) at t = 0, (x, y) at the end, radius)``, m."""
    outcome: str
    """The recorder's outcome line parts (``reached`` ...), or ``""``."""


def read_control(rec_h5, replay_h5=None) -> ControlTrack:
    """Online and replayed decisions, the head's trajectory and the pole's position.

    Raises
    ------
    Missing
        No decisions (``/online/control/command``, replay ``/control/command``) and no
        ``/ground_truth/camera_pos``.
    """
    decided, _ = first_group([(rec_h5, online(CONTROL))], ("t", "command"))
    replay, _ = first_group([(replay_h5, CONTROL)], ("t", "command"))
    on_t, on_c = decided.get("t", empty(np.int64)), decided.get("command", empty(np.int8))
    re_t, re_c = replay.get("t", empty(np.int64)), replay.get("command", empty(np.int8))
    gt_t = read_dataset(rec_h5, h5path(GROUND_TRUTH, "t"))
    xy = xy_columns(rec_h5, h5path(GROUND_TRUTH, "camera_pos"))
    if gt_t is None or xy is None:
        gt_t, xy = empty(np.int64), np.empty((0, 2))
    n = min(len(gt_t), len(xy))
    gt_t, xy = gt_t[:n].astype(np.int64), xy[:n]
    if len(on_c) == 0 and len(re_c) == 0 and len(xy) == 0:
        raise Missing("no control signals (/online/control/command, /control/command in a "
                       "replay at --stage control) and no /ground_truth/camera_pos")
    body = read_dataset(rec_h5, h5path(GROUND_TRUTH, "body_pos"), ndim=3)
    if body is not None and len(body) and body.shape[2] >= 2:
        b0, b1 = body[0, :, :2], body[min(len(body), max(len(gt_t), 1)) - 1, :, :2]
    else:
        b0 = b1 = np.empty((0, 2), np.float32)
    rc = read_dataset(rec_h5, h5path(ROBOT, "command"))
    initial = int(rc[0]) if rc is not None and len(rc) else 0
    ends = [int(a[-1]) for a in (gt_t, read_dataset(rec_h5, h5path(ROBOT, "t")), on_t, re_t)
            if a is not None and len(a)]
    t_end_s = (max(ends) if ends else 0) * 1e-6
    pole_xy = start_xy = radius = None
    lookalikes = ()
    scene = rec_h5[SCENE].attrs.get(SCENE_ATTR) if SCENE in rec_h5 else None
    if scene is not None:
        try:
            parsed = Scene.from_json(scene if isinstance(scene, str) else scene.decode())
            pole, end = parsed.pole, parsed.pole.at(t_end_s)
            start_xy, pole_xy = (float(pole.x), float(pole.y)), (float(end.x), float(end.y))
            radius = float(pole.radius)
            lookalikes = tuple(((float(p.x), float(p.y)),
                                (float(p.at(t_end_s).x), float(p.at(t_end_s).y)),
                                float(p.radius)) for p in parsed.lookalikes)
        except (ValueError, KeyError, TypeError) as e:
            warnings.warn(f"/scene: cannot read the pole's position ({e}); Figure 8 shows no "
                          "pole", FigureSkippedWarning, stacklevel=3)
    outcome = rec_h5.attrs.get("outcome", "")
    return ControlTrack(
        online_t_us=on_t.astype(np.int64), online_command=on_c.astype(np.int8),
        replay_t_us=re_t.astype(np.int64), replay_command=re_c.astype(np.int8),
        initial_command=initial, t_end_us=max(ends) if ends else 0, traj_t_us=gt_t,
        traj_xy=xy, body_start_xy=b0, body_end_xy=b1, pole_xy=pole_xy, pole_radius_m=radius,
        pole_start_xy=start_xy, lookalikes=lookalikes, outcome=str(outcome))


def _command_summary(t_s: np.ndarray, c: np.ndarray) -> str:
    dur = np.diff(t_s)
    total = float(dur.sum())
    if total <= 0:
        return ""
    share = {k: float(dur[c[:-1] == k].sum()) / total for k in (-1, 0, 1)}
    switches = int(np.sum(np.diff(c) != 0))
    return (f"{switches} switches; left {share[-1]:.0%}, straight {share[0]:.0%}, "
            f"right {share[1]:.0%} of the time")


def plot_control(track: ControlTrack) -> Figure:
    """Figure 8: control signals over time (left), the head's trajectory (right)."""
    has_ctrl = track.online_command.size > 0 or track.replay_command.size > 0
    has_traj = len(track.traj_xy) > 0
    n = int(has_ctrl) + int(has_traj)
    fig = new_figure(13.0 if n == 2 else 7.0, 5.6)
    axes = list(fig.subplots(1, n, squeeze=False, width_ratios=[1.5, 1][:n])[0])
    if has_ctrl:
        ax = axes.pop(0)
        summary = ""
        if track.online_command.size:
            t, c = command_steps(track.online_t_us, track.online_command,
                                 initial=track.initial_command, t_end_us=track.t_end_us)
            ax.plot(t, c, drawstyle="steps-post", color="tab:blue", lw=1.2,
                    label="online (/online/control)")
            summary = _command_summary(t, c)
        if track.replay_command.size:
            same = (track.replay_command.size == track.online_command.size
                    and np.array_equal(track.replay_command, track.online_command)
                    and np.array_equal(track.replay_t_us, track.online_t_us))
            note = "identical to online" if same else "differs from online"
            if not track.online_command.size:
                note = "no online decisions in the recording"
            elif not same:
                k = min(track.replay_command.size, track.online_command.size)
                diff = int(np.sum(track.replay_command[:k] != track.online_command[:k]))
                note = f"{diff} of {k} decisions differ"
            t, c = command_steps(track.replay_t_us, track.replay_command,
                                 initial=track.initial_command, t_end_us=track.t_end_us)
            ax.plot(t, c, drawstyle="steps-post", color="tab:orange", lw=1.0, ls="--",
                    label=f"replay (/control, {note})")
            summary = summary or _command_summary(t, c)
        ax.set(xlabel="time (s)", ylabel="command", ylim=(-1.5, 1.6),
               yticks=[-1, 0, 1], yticklabels=["−1 left", "0 straight", "+1 right"],
               title="Control signals to the CPG")
        ax.legend(loc="upper right", fontsize=8, framealpha=0.9)
        ax.grid(alpha=0.3)
        if summary:
            ax.text(0.01, 0.02, summary, transform=ax.transAxes, fontsize=8, color="0.3")
    if has_traj:
        ax = axes.pop(0)
        xy = track.traj_xy
        if len(track.body_start_xy):
            ax.plot(*track.body_start_xy.T, "-", color="0.75", lw=3, solid_capstyle="round",
                    label="snake at start and end")
            ax.plot(*track.body_end_xy.T, "-", color="0.75", lw=3, solid_capstyle="round")
        ax.plot(xy[:, 0], xy[:, 1], color="tab:blue", lw=1.0, label="head module")
        ax.plot(*xy[0], "o", color="tab:green", ms=8,
                label=f"start ({xy[0, 0]:.2f}, {xy[0, 1]:.2f}) m")
        ax.plot(*xy[-1], "s", color="tab:red", ms=7,
                label=f"end, {track.traj_t_us[-1] * 1e-6:.1f} s "
                      f"({xy[-1, 0]:.2f}, {xy[-1, 1]:.2f}) m")
        title = "Trajectory of the head module"
        for i, (a, b, r) in enumerate(track.lookalikes):
            if a != b:
                ax.plot([a[0], b[0]], [a[1], b[1]], ":", color="0.5", lw=1)
            ax.add_patch(Circle(b, r, color="0.55", zorder=3))
            if i == 0:
                ax.plot([], [], "o", color="0.55", label="look-alike poles (at the end)")
        if track.pole_xy is not None:
            px, py = track.pole_xy
            r = track.pole_radius_m or 0.05
            start = track.pole_start_xy
            if start is not None and start != track.pole_xy:  # a moving pole: its path
                ax.plot([start[0], px], [start[1], py], "--", color="k", lw=1)
                ax.add_patch(Circle(start, r, fill=False, color="k", zorder=3))
                ax.plot([], [], "--", color="k",
                        label=f"pole's path from ({start[0]:.3f}, {start[1]:.3f}) m")
            ax.add_patch(Circle((px, py), r, color="k", zorder=3))
            dist = float(np.hypot(xy[-1, 0] - px, xy[-1, 1] - py))
            ax.plot([], [], "o", color="k", label=f"pole ({px:.3f}, {py:.3f}) m")
            title += f"\n{track.outcome or 'end'}: {dist:.2f} m from the pole's axis"
        ax.set(xlabel="x (m)", ylabel="y (m)", title=title)
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend(loc="lower right", fontsize=8, framealpha=0.9)
        ax.grid(alpha=0.3)
        ax.margins(0.12)
    return fig


def figure(rec_h5, replay_h5=None) -> tuple[Figure, dict]:
    """Figure 8 and the data it was drawn from."""
    track = read_control(rec_h5, replay_h5)
    return plot_control(track), {
        "online": rooted(online(CONTROL)) if track.online_command.size else "",
        "replay": rooted(CONTROL) if track.replay_command.size else "",
        "trajectory": rooted(h5path(GROUND_TRUTH, "camera_pos")) if len(track.traj_xy) else "",
        "pole": rooted(SCENE) if track.pole_xy is not None else ""}
