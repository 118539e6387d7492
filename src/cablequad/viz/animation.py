"""An animation of a run: ``<path>.gif`` always (Pillow), ``<path>.mp4`` when an ffmpeg binary is found.

Frames are drawn off-screen on one Agg canvas whose artists are updated in place (no figure per frame), then
written by Pillow (GIF, adaptive 64-colour palette) and piped as raw RGB to ffmpeg (H.264, yuv420p). ffmpeg is
looked up as ``imageio_ffmpeg.get_ffmpeg_exe()`` (the ``imageio-ffmpeg`` wheel ships a static binary; it also
honours ``IMAGEIO_FFMPEG_EXE``), else ``ffmpeg`` on the PATH; without one the MP4 is skipped with a logged reason.
"""

from __future__ import annotations

import logging
import shutil
import subprocess
from pathlib import Path

import numpy as np

from ..simulation.io import atomic_path
from .snapshots import DISPLAY, TRACE, Artists, Geometry, _params, setup_axes

log = logging.getLogger(__name__)

MAX_FRAMES = 150  # default cap on the number of frames (the trajectory is subsampled to fit)


def find_ffmpeg() -> tuple[str | None, str]:
    """``(executable, '')`` or ``(None, reason)``."""
    reasons = []
    try:
        import imageio_ffmpeg
        try:
            return imageio_ffmpeg.get_ffmpeg_exe(), ""
        except RuntimeError as exc:  # no bundled binary for this platform and none configured
            reasons.append(f"imageio-ffmpeg has no binary ({exc})")
    except ImportError:
        reasons.append("imageio-ffmpeg is not installed")
    exe = shutil.which("ffmpeg")
    if exe:
        return exe, ""
    reasons.append("no 'ffmpeg' on the PATH")
    return None, "; ".join(reasons)


def frame_indices(t, fps: float, duration: float | None = None, max_frames: int | None = MAX_FRAMES) -> np.ndarray:
    """Sample indices of the frames, evenly spaced in time over the whole run (nearest samples).

    ``duration`` is the length of the video (s), so ``duration * fps`` frames; by default real time, capped at
    ``max_frames`` frames (a 10 s run at 30 fps: 150 frames, played in 5 s, twice real time). Never more frames
    than samples.
    """
    t = np.asarray(t, dtype=float)
    if len(t) < 2:
        return np.zeros(len(t), dtype=int)
    span = float(t[-1] - t[0])
    n_frames = int(round((span if duration is None else float(duration)) * fps))
    if duration is None and max_frames is not None:
        n_frames = min(n_frames, int(max_frames))
    n_frames = max(2, min(n_frames, len(t)))
    times = np.linspace(t[0], t[-1], n_frames)
    right = np.clip(np.searchsorted(t, times), 1, len(t) - 1)
    nearest = np.where(np.abs(t[right - 1] - times) <= np.abs(t[right] - times), right - 1, right)
    return np.unique(nearest)


def _render(traj, params, idx, size_px, dpi, arm_length, x_desired, title, speed, view="auto"):
    import matplotlib
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from .plots import RC

    g = Geometry(traj, params, arm_length).choose(view)
    lo, hi = g.limits()
    with matplotlib.rc_context({**RC, "savefig.dpi": dpi}):
        fig = Figure(figsize=(size_px[0] / dpi, size_px[1] / dpi), dpi=dpi)
        canvas = FigureCanvasAgg(fig)
        ax = fig.add_axes((0.04, 0.02, 0.84, 0.92), projection="3d", computed_zorder=False)
        setup_axes(ax, lo, hi, ticks=True, zoom=0.95, relative=g.relative)
        if not g.relative:  # the paths of the quadrotor and the payload, faint
            ax.plot(g.x[:, 0], g.x[:, 1], g.x[:, 2], color=TRACE, lw=0.6, alpha=0.6, zorder=1)
            payload_path = g.cable[:, -1]
            ax.plot(payload_path[:, 0], payload_path[:, 1], payload_path[:, 2], color="#d98200", lw=0.5,
                    alpha=0.35, zorder=1)
        if x_desired is not None and not g.relative:
            xd = np.asarray(x_desired, dtype=float).reshape(-1, 3)[0] * DISPLAY
            ax.plot([xd[0]], [xd[1]], [xd[2]], ls="none", marker="+", ms=8, color="0.3", mew=1.0, zorder=2)
        art = Artists(ax, traj.n)
        moving = art.update(g, int(idx[0]))
        stamp = fig.text(0.03, 0.97, "", ha="left", va="top", fontsize=10, family="monospace")
        for a in moving + [stamp]:
            a.set_clip_on(False)
            a.set_animated(True)  # left out of the background, drawn per frame (blitting)
        if title:
            fig.text(0.97, 0.97, title, ha="right", va="top", fontsize=8)
        note = f"{speed:.2g}× real time" if abs(speed - 1.0) > 1e-3 else "real time"
        if g.relative:
            note += "; axes move with the quadrotor"
        fig.text(0.03, 0.925, note, ha="left", va="top", fontsize=8, color="0.35")
        # The view never changes: draw the axes, panes, ticks and paths once, then per frame restore that
        # background and draw only the moving artists (about 10x faster than redrawing the 3-D axes).
        canvas.draw()
        background = canvas.copy_from_bbox(fig.bbox)
        frames = []
        for i in idx:
            art.update(g, int(i))
            stamp.set_text(f"t = {traj.t[int(i)]:6.2f} s")
            canvas.restore_region(background)
            for a in moving:
                ax.draw_artist(a)
            fig.draw_artist(stamp)
            frames.append(np.asarray(canvas.buffer_rgba())[:, :, :3].copy())
    return frames


def _write_gif(frames, path: Path, fps: float):
    from PIL import Image

    # one palette for all frames (from a few of them), so colours do not flicker and encoding is quick
    sample = np.concatenate([frames[k] for k in np.linspace(0, len(frames) - 1, min(4, len(frames))).astype(int)])
    palette = Image.fromarray(sample).quantize(colors=64, method=Image.Quantize.MEDIANCUT)
    images = [Image.fromarray(f).quantize(palette=palette, dither=Image.Dither.NONE) for f in frames]
    with atomic_path(path) as tmp:
        images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:],
                       duration=int(round(1000.0 / fps)), loop=0, optimize=False, disposal=1)


def _write_mp4(frames, path: Path, fps: float, exe: str):
    h, w = frames[0].shape[:2]
    cmd = [exe, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{w}x{h}",
           "-r", f"{fps:g}", "-i", "-", "-an", "-vcodec", "libx264", "-pix_fmt", "yuv420p", "-preset", "fast",
           "-crf", "23", "-movflags", "+faststart",
           "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2:color=white"]
    raw = b"".join(np.ascontiguousarray(f).tobytes() for f in frames)
    with atomic_path(path) as tmp:  # the suffix of tmp (.mp4) picks ffmpeg's container
        proc = subprocess.run([*cmd, str(tmp)], input=raw, capture_output=True, check=False)
        if proc.returncode != 0:
            raise RuntimeError(proc.stderr.decode(errors="replace").strip() or f"ffmpeg exited {proc.returncode}")


def animate(traj, path, fps=30, duration=None, mp4=True, *, params=None, size_px=(480, 480), dpi=100,
            max_frames=MAX_FRAMES, arm_length=None, x_desired=None, title=None, view="auto") -> list[Path]:
    """Animate ``traj`` into ``path.gif`` and, when ``mp4`` and an ffmpeg is found, ``path.mp4``.

    ``path`` is a stem (a ``.gif``/``.mp4`` suffix is dropped). ``fps`` frames per second of the video;
    ``duration`` its length in s, i.e. ``duration * fps`` frames (default: real time capped at ``max_frames``
    frames, so long runs play faster than real time; the speed-up is printed on the frames). Fixed axis limits
    cover the whole motion, with the quadrotor's and payload's paths drawn faint; ``view="follow"`` puts the axes
    on the quadrotor instead, and "auto" (default) does so when the motion dwarfs the vehicle (a runaway run), as
    in :func:`.snapshots.snapshot_figure`. The MP4 is skipped, with a logged reason, when no ffmpeg is found
    or it fails. Returns the files written.
    """
    p = _params(traj, params)
    stem = Path(path)
    if stem.suffix.lower() in (".gif", ".mp4"):
        stem = stem.with_suffix("")
    stem.parent.mkdir(parents=True, exist_ok=True)
    idx = frame_indices(traj.t, fps, duration, max_frames)
    t = np.asarray(traj.t, dtype=float)
    speed = (t[idx[-1]] - t[idx[0]]) / (len(idx) - 1) * fps if len(idx) > 1 else 1.0  # sim s per video s
    frames = _render(traj, p, idx, size_px, dpi, arm_length, x_desired, title, speed, view)
    out = []
    gif = stem.parent / (stem.name + ".gif")
    _write_gif(frames, gif, fps)
    out.append(gif)
    if mp4:
        exe, reason = find_ffmpeg()
        if exe is None:
            log.info("MP4 skipped: %s (pip install imageio-ffmpeg)", reason)
        else:
            mp4_path = stem.parent / (stem.name + ".mp4")
            try:
                _write_mp4(frames, mp4_path, fps, exe)
                out.append(mp4_path)
            except (OSError, RuntimeError) as exc:
                log.warning("MP4 skipped: ffmpeg (%s) failed: %s", exe, exc)
                mp4_path.unlink(missing_ok=True)
    return out
