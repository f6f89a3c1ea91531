"""The interactive 3-D view of rides: plotly figures that turn, zoom, play and scrub.

    traj = unicycle.simulate(unicycle.Pattern2())
    traj.show()                          # inline in Jupyter
    traj.to_html("pattern2.html")        # one self-contained file, works offline
    unicycle.view.to_html("both.html", p1, p2)   # several rides side by side

Why plotly (`pip install "unicycle[view]"`): its `Scatter3d` scenes rotate and zoom with the
mouse, its animation frames and slider give play, pause and a time slider with no server and
no kernel behind them, and `write_html(include_plotlyjs=True)` puts plotly.js itself into the
file, so the page opens offline and can be mailed (Brax's export loads its viewer from a CDN;
meshcat and viser need a running server for anything but their static exports; pythreejs and
k3d need their Jupyter widget extensions). It is well kept, pip-installable with no compiled
parts, and renders in JupyterLab, classic Jupyter, VS Code and nbconvert's HTML alike.

The bodies are `unicycle.render.geometry` (the polylines `rgb_array` projects), drawn in
`Renderer.STYLE`'s colours, so this view and the envs' frames agree; the wheel's ground track
(and a planned or commanded path, when given) lies on the floor. By default the scene follows
the wheel (a 1.4 m box around its contact point, updated with each frame); `follow=False`
fixes the axes to the whole ride. A URL fragment `#frame=K` opens the exported page at frame
K (and a changed fragment moves it there), which the browser test uses.
"""

from __future__ import annotations

import json
import sys

import numpy as np

from .render import Renderer, geometry

#: the box the following scene shows around the contact point (m): x, y half-widths, z height
FOLLOW_HALF = 0.7
FOLLOW_HEIGHT = 1.4
BODIES = tuple(Renderer.STYLE)  # rim, spoke, cranks, right_leg, left_leg, body, turntable, arms
TRACK_COLOR = "#7f8c8d"
PATH_COLOR = "#8e44ad"

# opens the page at #frame=K (and follows a changed fragment): plotly's own animate call
_POST_SCRIPT = """
var gd = document.getElementById('{plot_id}');
function unicycleGoToFragment() {
  var m = window.location.hash.match(/frame=(\\d+)/);
  if (!m) { document.title = 'unicycle view: ready'; return; }
  Plotly.animate(gd, [m[1]], {mode: 'immediate', frame: {duration: 0, redraw: true},
                              transition: {duration: 0}})
    .then(function () { document.title = 'unicycle view: frame ' + m[1]; });
}
unicycleGoToFragment();
window.addEventListener('hashchange', unicycleGoToFragment);
"""


def _plotly():
    try:
        import plotly.graph_objects as go
        from plotly.subplots import make_subplots
    except ImportError:
        raise ImportError('the 3-D view needs plotly: pip install "unicycle[view]"') from None
    return go, make_subplots


def frame_times(trajs, fps=25.0, max_frames=300):
    """The common times (s) of the animation: 0 to the longest ride's end, at `fps` frames per
    second of simulated time, at most `max_frames` (then evenly spread)."""
    if fps <= 0 or max_frames < 2:
        raise ValueError(f"fps: expected > 0 and max_frames >= 2, got {fps}, {max_frames}")
    t_end = max(float(tr.t[-1]) for tr in trajs)
    n = int(min(max_frames, np.floor(t_end * fps + 1e-9) + 1))
    return np.linspace(0.0, t_end, max(n, 2))


def state_at(traj, t):
    """The recorded state (22,) of `traj` nearest to time `t` (its last after it ended)."""
    k = int(np.clip(np.searchsorted(traj.t, t - 1e-12), 0, len(traj.t) - 1))
    if k > 0 and abs(traj.t[k - 1] - t) <= abs(traj.t[k] - t):
        k -= 1
    return np.concatenate([traj.q[k], traj.qd[k]])


def _body_traces(g, scene):
    """One line per body as a plain trace dict (hover names it; the legend keeps to the track
    and path). Plain dicts: plotly's per-property validation of ~2000 trace objects would
    take most of the time of a 10-s ride's figure."""
    out = []
    for name in BODIES:
        color, width = Renderer.STYLE[name]
        p = np.round(g[name], 4)  # 0.1 mm: a third of the file of full doubles
        out.append({"type": "scatter3d", "x": p[:, 0], "y": p[:, 1], "z": p[:, 2],
                    "mode": "lines", "name": name, "scene": scene, "showlegend": False,
                    "line": {"color": color, "width": 2.5 * width}, "hoverinfo": "name"})
    c = np.round(g["contact"], 4)
    out.append({"type": "scatter3d", "x": [c[0]], "y": [c[1]], "z": [c[2]], "mode": "markers",
                "name": "contact", "scene": scene, "showlegend": False,
                "marker": {"color": "#000000", "size": 3}, "hoverinfo": "name"})
    return out


def _follow_ranges(c):
    return {"xaxis": {"range": [c[0] - FOLLOW_HALF, c[0] + FOLLOW_HALF]},
            "yaxis": {"range": [c[1] - FOLLOW_HALF, c[1] + FOLLOW_HALF]},
            "zaxis": {"range": [0.0, FOLLOW_HEIGHT]}}


def _fixed_ranges(trajs_geoms, paths):
    pts = [np.vstack([np.atleast_2d(v) for v in g.values()]) for g in trajs_geoms]
    pts += [np.column_stack([p[:, :2], np.zeros(len(p))]) for p in paths if p is not None]
    pts = np.vstack(pts)
    lo, hi = pts.min(0), pts.max(0)
    lo[2], hi[2] = 0.0, max(hi[2], FOLLOW_HEIGHT / 2)
    pad = 0.1 * (hi - lo).max()
    lo[:2], hi[:2] = lo[:2] - pad, hi[:2] + pad
    hi[2] += pad
    span = hi - lo
    ranges = {ax: {"range": [float(lo[i]), float(hi[i])]}
              for i, ax in enumerate(("xaxis", "yaxis", "zaxis"))}
    ratio = {ax: float(s / span.max()) for ax, s in zip("xyz", span)}
    return ranges, ratio


def figure_dict(*trajs, paths=None, titles=None, fps=25.0, max_frames=300, follow=True,
                camera=None, height=560):
    """`figure`'s content as a plain dict (data, layout, frames), unvalidated: what `to_html`
    and `show` hand to plotly directly. Same arguments as `figure`."""
    _, make_subplots = _plotly()
    if not trajs:
        raise ValueError("figure: expected at least one Trajectory")
    from .trajectory import Trajectory

    for i, tr in enumerate(trajs):
        if not isinstance(tr, Trajectory):
            raise TypeError(f"trajs[{i}]: expected a Trajectory, got {type(tr).__name__}")
        if len(tr.t) == 0:
            raise ValueError(f"trajs[{i}]: expected a Trajectory with at least one sample, got "
                             "an empty one")
    n = len(trajs)
    paths = [None] * n if paths is None else list(paths)
    if len(paths) != n:
        raise ValueError(f"paths: expected one entry per trajectory ({n}), got {len(paths)}")
    paths = [None if p is None else np.asarray(p, dtype=float) for p in paths]
    for i, p in enumerate(paths):
        if p is not None and (p.ndim != 2 or p.shape[1] < 2 or not np.isfinite(p).all()):
            raise ValueError(f"paths[{i}]: expected an (m, 2) array of finite ground points (m),"
                             f" got shape {p.shape}")
    if titles is None:
        titles = [f"{tr.label or tr.actuation} ({tr.status}, {tr.t[-1]:.2f} s)" for tr in trajs]
    times = frame_times(trajs, fps, max_frames)
    geoms = [[geometry(tr.params, state_at(tr, t)) for t in times] for tr in trajs]

    # the scenes' domains and titles from plotly's own subplot layout (no data: cheap)
    layout = make_subplots(rows=1, cols=n, specs=[[{"type": "scene"}] * n],
                           subplot_titles=list(titles),
                           horizontal_spacing=0.02).to_dict()["layout"]
    scenes = ["scene" if i == 0 else f"scene{i + 1}" for i in range(n)]
    data, moving = [], []  # moving: indices of the traces the frames replace
    for i, (tr, scene) in enumerate(zip(trajs, scenes)):
        track = np.round(tr.q[:, :2], 4)
        data.append({"type": "scatter3d", "x": track[:, 0], "y": track[:, 1],
                     "z": np.zeros(len(track)), "mode": "lines", "name": "ground track",
                     "scene": scene, "line": {"color": TRACK_COLOR, "width": 3},
                     "legendgroup": "track", "showlegend": i == 0, "hoverinfo": "name"})
        if paths[i] is not None:
            p = paths[i]
            data.append({"type": "scatter3d", "x": p[:, 0], "y": p[:, 1],
                         "z": np.zeros(len(p)), "mode": "lines", "name": "path",
                         "scene": scene, "legendgroup": "path", "showlegend": True,
                         "line": {"color": PATH_COLOR, "width": 4, "dash": "dash"},
                         "hoverinfo": "name"})
        start = len(data)
        data += _body_traces(geoms[i][0], scene)
        moving += list(range(start, len(data)))

    fixed = None if follow else _fixed_ranges([g for gs in geoms for g in gs], paths)
    for i, scene in enumerate(scenes):
        if follow:
            ranges = _follow_ranges(geoms[i][0]["contact"])
            ratio = {"x": 1, "y": 1, "z": FOLLOW_HEIGHT / (2 * FOLLOW_HALF)}
        else:
            ranges, ratio = fixed
        lay = layout.setdefault(scene, {})
        for ax, label in (("xaxis", "x (m)"), ("yaxis", "y (m)"), ("zaxis", "z (m)")):
            lay[ax] = {"title": {"text": label}, **ranges[ax]}
        lay.update(aspectmode="manual", aspectratio=ratio,
                   camera=camera or {"eye": {"x": 1.45, "y": -1.45, "z": 0.7}})

    frames = []
    for k in range(len(times)):
        fr = {"name": str(k), "traces": moving,
              "data": [tr for i in range(n) for tr in _body_traces(geoms[i][k], scenes[i])]}
        if follow:
            fr["layout"] = {scenes[i]: _follow_ranges(geoms[i][k]["contact"]) for i in range(n)}
        frames.append(fr)

    play = {"frame": {"duration": 1000.0 / fps, "redraw": True}, "fromcurrent": True,
            "transition": {"duration": 0}, "mode": "immediate"}
    still = {"frame": {"duration": 0, "redraw": True}, "transition": {"duration": 0},
             "mode": "immediate"}
    layout.update(
        height=height, margin={"l": 0, "r": 0, "t": 60, "b": 70},
        legend={"orientation": "h", "y": 1.0, "x": 0.0, "yanchor": "bottom"},
        updatemenus=[{"type": "buttons", "direction": "left", "x": 0.0, "y": 0.0,
                      "xanchor": "left", "yanchor": "top", "pad": {"t": 10, "r": 10},
                      "buttons": [{"label": "play", "method": "animate", "args": [None, play]},
                                  {"label": "pause", "method": "animate",
                                   "args": [[None], still]}]}],
        sliders=[{"active": 0, "x": 0.16, "len": 0.84, "y": 0.0, "yanchor": "top",
                  "pad": {"t": 10}, "ticklen": 2, "font": {"color": "rgba(0,0,0,0)"},
                  "currentvalue": {"prefix": "t = ", "suffix": " s",
                                   "font": {"color": "#2a3f5f"}},
                  "steps": [{"label": f"{t:.2f}", "method": "animate",
                             "args": [[str(k)], still]} for k, t in enumerate(times)]}],
    )
    return {"data": data, "layout": layout, "frames": frames}


def figure(*trajs, **kw):
    """A plotly `Figure` of one or more `Trajectory`s side by side, one 3-D scene each, with
    play/pause buttons and a time slider over `frame_times(trajs, fps, max_frames)`.

    Options: paths (None, or one entry per trajectory: None or an (m, 2+) array of ground
    points in m, e.g. a planned path or a commanded route, drawn dashed on the floor), titles
    (one string per trajectory; default its label and status), fps (25) and max_frames (300),
    follow (True: the scene follows each wheel; False: the whole ride), camera (a plotly scene
    camera dict for every scene), height (px). The Figure is validated by plotly, which takes a
    few seconds for a long ride; `to_html` and `show` skip that."""
    go, _ = _plotly()
    return go.Figure(figure_dict(*trajs, **kw))


def to_html(path, *trajs, **kw):
    """Writes the view of `trajs` (`figure`'s options) to `path` as one self-contained HTML
    file: plotly.js is inside (no CDN, no network), and `#frame=K` in the URL opens it at
    frame K."""
    write_html(figure_dict(*trajs, **kw), path)


def write_html(fig, path):
    """Writes a `figure` or `figure_dict` (e.g. with traces of your own added) as `to_html`
    does: one file with plotly.js inside and the `#frame=K` handler."""
    import plotly.io as pio

    _plotly()
    pio.write_html(fig, str(path), validate=not isinstance(fig, dict), include_plotlyjs=True,
                   full_html=True, auto_play=False, post_script=_POST_SCRIPT)


def mimebundle(*trajs, **kw):
    """The view of `trajs` as a Jupyter display bundle: plotly's own JSON (JupyterLab, VS
    Code) and a self-contained HTML fallback (plotly.js inside: classic Jupyter and
    nbconvert's HTML, which cannot draw plotly's JSON), with a one-line text/plain."""
    import plotly.io as pio

    _plotly()
    fig = figure_dict(*trajs, **kw)
    html = pio.to_html(fig, validate=False, include_plotlyjs=True, full_html=False,
                       auto_play=False)
    return {"application/vnd.plotly.v1+json": json.loads(pio.to_json(fig, validate=False)),
            "text/html": html, "text/plain": ", ".join(repr(tr) for tr in trajs)}


def show(*trajs, renderer=None, **kw):
    """Displays the view of `trajs`: under a Jupyter kernel (renderer None) `mimebundle`'s
    bundle, which nbconvert's HTML keeps; elsewhere plotly's `renderer`. Returns None, so a
    notebook cell does not show it twice; `figure()` returns the Figure."""
    import plotly.io as pio

    _plotly()
    if renderer is None and _in_kernel():
        from IPython.display import display

        display(mimebundle(*trajs, **kw), raw=True)
        return
    pio.show(figure_dict(*trajs, **kw), renderer=renderer, validate=False)


def _in_kernel():
    ip = sys.modules.get("IPython")
    shell = ip.get_ipython() if ip is not None else None
    return shell is not None and getattr(shell, "kernel", None) is not None
