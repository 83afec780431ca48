"""``analyze BAG --html OUT.html``: one self-contained page that opens offline in any browser.

The page holds:

- the robot replaying the motion in 3D (meshcat's three.js viewer, the scene recorded by
  :mod:`task_recognition.scene3d`), with a play button and a time slider; the detected tasks drawn on it
  (:mod:`task_recognition.markers`), one colour per task, the colours of the figures;
- the verdict (``explained``, the share left unexplained), the warnings, ε, the regularisation accounted for;
- the result table (gain, target, share, subsumed tasks) and, for a recording with several segments, the
  table of segments;
- the figures of :mod:`task_recognition.plots`: Fig. 6, Fig. 7/9 for every candidate, the segment timeline.

Everything is inlined (viewer script, scene, PNG figures): no network access, no other file. The 3D pane
keeps the window's height (meshcat sizes its canvas to ``window.innerHeight``) and the tables scroll beside
it. ``window.reportReady`` is set once the scene is loaded, ``window.reportSeek(t)`` shows time t (for tests
and for links).
"""

from __future__ import annotations

import base64
import html
import io
import json
from pathlib import Path

import numpy as np

from .configuration import Configuration
from .errors import TaskRecognitionError
from .markers import Marker, result_markers, support_marker, task_label
from .palette import hex_colour, task_colours
from .plots import DPI, _pyplot, result_figures
from .pool import TaskPool
from .results import AT_REST_NOTE, DetectedTask, RecognitionResult
from .scene3d import MarkerTrack, animation_frames, record_scene
from .trajectory import JointTrajectory, to_configurations

CSS = """
body { margin: 0; font: 14px/1.4 system-ui, sans-serif; display: flex; overflow: hidden; color: #222; }
#left { position: relative; width: 50vw; height: 100vh; }
#meshcat-pane { width: 100%; height: 100vh; overflow: hidden; }
#controls { position: absolute; left: 12px; right: 12px; bottom: 12px; display: flex; gap: 10px; align-items: center;
  background: rgba(255,255,255,0.85); border-radius: 6px; padding: 6px 10px; }
#controls input[type=range] { flex: 1; }
#time { font-variant-numeric: tabular-nums; min-width: 7em; text-align: right; }
#legend { position: absolute; left: 12px; top: 12px; background: rgba(255,255,255,0.85); border-radius: 6px;
  padding: 6px 10px; }
.swatch { display: inline-block; width: 0.9em; height: 0.9em; border-radius: 50%; margin-right: 0.4em;
  vertical-align: -0.1em; }
#right { width: 50vw; height: 100vh; overflow-y: auto; padding: 0 18px; box-sizing: border-box; }
table { border-collapse: collapse; margin: 6px 0 14px; }
td, th { border-bottom: 1px solid #ddd; padding: 3px 8px; text-align: left; vertical-align: top; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
.verdict { padding: 6px 10px; border-radius: 6px; margin: 10px 0; }
.ok { background: #e6f4ea; } .bad { background: #fde7e9; } .warn { background: #fff4ce; }
figure { margin: 8px 0 16px; } figure img { max-width: 100%; }
code { font-size: 12px; } td.target code { white-space: nowrap; font-size: 11px; }
"""

SCRIPT = """
const viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
for (const packed of SCENE) {
  const bytes = Uint8Array.from(atob(packed), (c) => c.charCodeAt(0));
  viewer.handle_command_bytearray(bytes);
}
viewer.animator.play();  // schedules every track (three.js mixes only scheduled actions, also when seeking) ...
viewer.animator.pause();  // ... and waits at t = 0
viewer.controls.target.set(CAMERA_TARGET[0], CAMERA_TARGET[2], -CAMERA_TARGET[1]);  // world (x, y, z) in three.js
viewer.controls.update();
const slider = document.getElementById("slider");
const label = document.getElementById("time");
const button = document.getElementById("play");
function show(t) { label.textContent = `t = ${Number(t).toFixed(3)} s`; }
function seek(t) {
  viewer.animator.pause();
  button.textContent = "\\u25B6 play";
  viewer.animator.seek(t);
  viewer.animator.display_progress(t);
  slider.value = t;
  show(t);
}
slider.addEventListener("input", () => seek(parseFloat(slider.value)));
button.addEventListener("click", () => {
  if (viewer.animator.playing) { seek(viewer.animator.time); return; }
  if (viewer.animator.time >= DURATION - 1e-6) { viewer.animator.reset(); }
  viewer.animator.play();
  button.textContent = "\\u23F8 pause";
});
function follow() {
  if (viewer.animator.playing) { slider.value = viewer.animator.time; show(viewer.animator.time); }
  else if (button.textContent !== "\\u25B6 play") { button.textContent = "\\u25B6 play"; }
  requestAnimationFrame(follow);
}
requestAnimationFrame(follow);
seek(0);
window.reportSeek = seek;
window.reportReady = true;
"""


def _viewer_script() -> str:
    """meshcat's bundled three.js viewer (the script of its static HTML export)."""
    import meshcat

    return (Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js").read_text(encoding="utf-8")


def _png(fig) -> str:
    """A figure as a base64 PNG, quantised to a 64-colour palette (a third of the size, no visible loss)."""
    from PIL import Image

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=DPI)
    _pyplot().close(fig)
    image = Image.open(buffer).convert("RGB").quantize(colors=64)
    buffer = io.BytesIO()
    image.save(buffer, format="png", optimize=True)
    return base64.b64encode(buffer.getvalue()).decode("ascii")


def _marker_tracks(result: RecognitionResult, pool: TaskPool, confs: list[Configuration], times: np.ndarray) -> list[MarkerTrack]:
    """One track per marker: the support foot over the whole motion, each segment's tasks over its time."""
    parts = [(f"segment{k}", s.start_s, s.end_s, s.result) for k, s in enumerate(result.segments)]
    if not parts:
        parts = [("result", float(times[0]), float(times[-1]), result)]
    tracks = [MarkerTrack("support", float(times[0]), float(times[-1]), [support_marker(pool, c) for c in confs])]
    for group, start, end, part in parts:
        per_frame = [[m for m in result_markers(part, pool, c) if m.task != "support"] for c in confs]
        keys = list(dict.fromkeys(m.key for frame in per_frame for m in frame))
        for key in keys:
            frames: list[Marker] = []
            for frame in per_frame:
                found = [m for m in frame if m.key == key]
                frames.append(found[0] if found else (frames[-1] if frames else None))
            first = next(m for m in frames if m is not None)
            frames = [m if m is not None else first for m in frames]
            tracks.append(MarkerTrack(group, start, end, frames))
    return tracks


def _framing(conf: Configuration, tracks: list[MarkerTrack]) -> tuple[np.ndarray, float]:
    """Where the camera looks (the middle of the robot's CoM and every marker) and from how far (so that they
    all fit in the view)."""
    points = np.array([conf.com(), *(track.frames[0].position for track in tracks)])
    low, high = points.min(axis=0), points.max(axis=0)
    centre = (low + high) / 2.0
    return np.array([centre[0], centre[1], 0.75 * conf.com()[2]]), 0.9 + 1.0 * float(np.max(high - low))


def _fmt(value: float | None, digits: int = 3) -> str:
    return "—" if value is None else f"{value:.{digits}g}"


def _target_html(task: DetectedTask) -> str:
    """The target, one line per part: a position [m], a quaternion (x, y, z, w), the gazed point [m]."""
    def vector(values) -> str:
        return "[" + ", ".join(f"{v:.3f}" for v in values) + "]"

    if task.gazed_point is not None:
        lines = [f"gazed point {vector(task.gazed_point)}"]
    elif len(task.target) == 7:
        lines = [f"p {vector(task.target[:3])}", f"q {vector(task.target[3:])}"]
    elif len(task.target) == 4:
        lines = [f"q {vector(task.target)}"]
    else:
        lines = [vector(task.target)]
    return "<br>".join(f"<code>{html.escape(line)}</code>" for line in lines)


def _tasks_table(tasks: list[DetectedTask], colours: dict) -> str:
    rows = []
    for task in tasks:
        swatch = f'<span class="swatch" style="background:{hex_colour(colours[task.name])}"></span>'
        rows.append(
            "<tr>"
            f"<td class=num>{task.order}</td><td>{swatch}{html.escape(task.name)}</td>"
            f"<td class=num>{'hold' if task.hold or task.gain is None else _fmt(task.gain, 4)}</td>"
            f"<td class=target>{_target_html(task)}</td>"
            f"<td class=num>{'—' if task.share is None else f'{100 * task.share:.1f} %'}</td>"
            f"<td>{html.escape(', '.join(task.subsumes)) or '—'}</td>"
            f"<td class=num>{_fmt(task.score)}</td>"
            "</tr>"
        )
    head = "<tr><th>#</th><th>task</th><th>gain λ [1/s]</th><th>target</th><th>share</th><th>subsumes</th><th>score</th></tr>"
    return f"<table class=tasks>{head}{''.join(rows)}</table>"


def _verdict(result: RecognitionResult) -> str:
    if result.at_rest:
        return f'<div class="verdict ok" id="verdict">{html.escape(AT_REST_NOTE)}</div>'
    if result.explained and result.ambiguous:
        text = (f"motion explained by the pool ({100 * result.unexplained_share:.2g} % left, below ε), but ambiguously: "
                "other task sets explain it as well (see the warnings)")
        return f'<div class="verdict bad" id="verdict">{html.escape(text)}</div>'
    if result.explained:
        text = f"motion explained by the pool ({100 * result.unexplained_share:.2g} % left, below ε)"
        return f'<div class="verdict ok" id="verdict">{html.escape(text)}</div>'
    text = f"motion not explained by the pool ({100 * result.unexplained_share:.1f} % left)"
    return f'<div class="verdict bad" id="verdict">{html.escape(text)}</div>'


def _segments_table(result: RecognitionResult) -> str:
    if not result.segments:
        return ""
    rows = "".join(
        f"<tr><td class=num>{k}</td><td class=num>{s.start_s:.3f}</td><td class=num>{s.end_s:.3f}</td>"
        f"<td>{html.escape(', '.join(task_label(t) for t in s.result.tasks)) or '—'}</td>"
        f"<td>{_segment_verdict(s.result)}</td></tr>"
        for k, s in enumerate(result.segments)
    )
    return (
        "<h2>Segments</h2><table id=segments><tr><th>#</th><th>start [s]</th><th>end [s]</th><th>tasks</th>"
        f"<th>explained</th></tr>{rows}</table>"
    )


def _segment_verdict(result: RecognitionResult) -> str:
    """The "explained" cell of a segment: at rest, yes, or no with the share left."""
    if result.at_rest:
        return "at rest"
    verdict = "yes" if result.explained else "no (%.1f %% left)" % (100 * result.unexplained_share)
    return verdict + (", ambiguous" if result.ambiguous else "")


def render_report(
    trajectory: JointTrajectory,
    result: RecognitionResult,
    pool: TaskPool,
    truth: dict | None = None,
    title: str = "",
) -> str:
    """The HTML page (a string) of ``result`` recognised on ``trajectory`` with ``pool``."""
    scene_json, duration, camera_target = _scene(trajectory, result, pool)
    title = title or trajectory.source
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>Task recognition: {html.escape(title)}</title>
<style>{CSS}</style></head>
<body>{_body(result, pool, truth, title, duration)}
<script>{_viewer_script()}</script>
<script>const SCENE = {scene_json};
const DURATION = {duration:.6f};
const CAMERA_TARGET = {json.dumps([float(x) for x in camera_target])};
{SCRIPT}</script>
</body></html>
"""


def _scene(trajectory: JointTrajectory, result: RecognitionResult, pool: TaskPool) -> tuple[str, float, np.ndarray]:
    """The recorded 3D scene (JSON of base64 meshcat commands), its duration [s] and the camera target."""
    robot = pool.robot
    qs = to_configurations(trajectory, robot, pool.support.frame_id)
    times = trajectory.times_s - trajectory.times_s[0]
    frames = animation_frames(times)
    confs = [Configuration(robot, qs[k]) for k in frames]
    tracks = _marker_tracks(result, pool, confs, times[frames])
    camera_target, camera_distance = _framing(confs[0], tracks)
    commands = record_scene(robot, times[frames], qs[frames], tracks, camera_target, camera_distance)
    scene_json = json.dumps([base64.b64encode(c).decode("ascii") for c in commands])
    return scene_json, float(times[frames][-1]), camera_target


def _body(result: RecognitionResult, pool: TaskPool, truth: dict | None, title: str, duration: float) -> str:
    """The page's body: the 3D pane with its legend and controls, the verdict, tables and figures."""
    colours = task_colours(pool.names)
    detected = {t.name for t in result.tasks}
    legend = "".join(
        f'<div><span class="swatch" style="background:{hex_colour(colours[t.name])}"></span>{html.escape(task_label(t))}</div>'
        for t in result.tasks
    )
    legend += '<div><span class="swatch" style="background:#595959"></span>support foot</div>'
    figures = []
    for name, fig in result_figures(result, pool.names):
        figures.append(f'<figure id="fig-{html.escape(name)}"><img alt="{html.escape(name)}" src="data:image/png;base64,{_png(fig)}"></figure>')
    warnings = "".join(f"<li>{html.escape(w)}</li>" for w in result.warnings)
    reference = ""
    if truth:
        ref_names = [t["name"] for t in sorted(truth.get("tasks", []), key=lambda t: t.get("order", 0))]
        same = sorted(ref_names) == sorted(detected)
        reference = (
            f"<p id=reference>reference (ground truth): {html.escape(', '.join(ref_names))} — "
            f"<b>{'set matches the reference' if same else 'set DIFFERS from the reference'}</b></p>"
        )
    regularisation = (
        f"<p>regularisation accounted for: <code>{html.escape(json.dumps(result.regularisation))}</code></p>" if result.regularisation else ""
    )
    residuals = ", ".join(f"{r:.3g}" for r in result.residual_norms)
    return f"""
<div id="left">
  <div id="meshcat-pane"></div>
  <div id="legend">{legend}</div>
  <div id="controls"><button id="play">&#9654; play</button>
    <input id="slider" type="range" min="0" max="{duration:.6f}" step="0.001" value="0"><span id="time"></span></div>
</div>
<div id="right">
  <h1>Task recognition: {html.escape(title)}</h1>
  <p>method <b>{result.method.value}</b>: {result.samples} samples, {result.duration_s:.3f} s,
     ε = {result.epsilon:.3g}, ∫‖q̇‖² dt = {result.motion_norm:.4g}, residual after each projection: {residuals or '—'}</p>
  {_verdict(result)}
  {f'<div class="verdict warn" id="warnings"><b>warnings</b><ul>{warnings}</ul></div>' if warnings else ''}
  {reference}
  <h2>Detected tasks</h2>
  {_tasks_table(result.tasks, colours)}
  {regularisation}
  {_segments_table(result)}
  <h2>Figures</h2>
  {''.join(figures)}
  <p><small>3D view: meshcat (three.js); drag to orbit, scroll to zoom; the panel at its top right toggles
  objects. Targets: spheres (grab, CoM, gazed point), axes (screw, head, chest, two feet), the gaze ray, the
  support foot (nominal outline).</small></p>
</div>"""


def write_report(path: Path, trajectory: JointTrajectory, result: RecognitionResult, pool: TaskPool, truth: dict | None = None, title: str = "") -> int:
    """Write the page to ``path``; returns its size in bytes."""
    page = render_report(trajectory, result, pool, truth, title).encode("utf-8")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(page)
    except OSError as err:
        msg = f"cannot write the HTML report {path}: {err.strerror or err}"
        raise TaskRecognitionError(msg) from err
    return len(page)
