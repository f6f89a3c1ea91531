"""The interactive 3-D view (unicycle/view.py): its frames are `render.geometry`, and the
exported HTML, opened by headless Chromium with no network at all (a new network namespace,
`unshare -n`; a dead proxy where that is not allowed), draws the robot where geometry puts it
and moves it when the frame changes (checked on the screenshot's pixels, not "not blank").

Chromium: Debian's `chromium` package (`make view-deps` installs it; the test is skipped by
name where it is missing). plotly: the `view` extra."""

import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT

import unicycle
from unicycle.render import Renderer, geometry

pytest.importorskip("plotly", reason="view tests: plotly is not installed")
from unicycle import view  # noqa: E402


@pytest.fixture(scope="module")
def ride():
    return unicycle.simulate(unicycle.Pattern2(), t_final=1.0, progress=False)


def test_frames_are_the_geometry_of_the_states_at_the_frame_times(ride):
    fig = view.figure(ride, fps=20)
    times = view.frame_times([ride], 20)
    assert len(fig.frames) == len(times) == 21 and times[-1] == pytest.approx(1.0)
    for k in (0, 7, 20):
        x = view.state_at(ride, times[k])
        g = geometry(ride.params, x)
        data = {tr.name: tr for tr in fig.frames[k].data}
        for body in Renderer.STYLE:
            got = np.column_stack([data[body].x, data[body].y, data[body].z])
            np.testing.assert_allclose(got, g[body], atol=5e-5)  # rounded to 0.1 mm
            assert data[body].line.color == Renderer.STYLE[body][0]  # the rgb_array colours
        # the scene follows the wheel: a box around the contact point of that frame
        rng = fig.frames[k].layout.scene.xaxis.range
        assert np.mean(rng) == pytest.approx(g["contact"][0])
    assert view.state_at(ride, 0.5)[0] == ride.q[500, 0]  # dt 1 ms: the state at 0.5 s
    assert fig.layout.sliders[0].steps[20].label == "1.00"


def test_side_by_side_paths_and_bad_input():
    p1 = unicycle.simulate(unicycle.Pattern1(), t_final=0.3, progress=False)
    p2 = unicycle.simulate(unicycle.Pattern2(), t_final=0.5, progress=False)
    path = np.column_stack([np.linspace(0, 1, 11), np.zeros(11)])
    fig = view.figure(p1, p2, paths=[None, path], fps=10)
    assert fig.layout.scene2 is not None and len(fig.frames) == 6  # 0..0.5 s, the longer ride
    assert [a.text for a in fig.layout.annotations] == ["pattern1 (ok, 0.30 s)",
                                                        "pattern2 (ok, 0.50 s)"]
    assert [tr.name for tr in fig.data].count("path") == 1
    # after its end, a ride holds its last state
    names = [tr.name for tr in fig.frames[5].data]
    rim1 = fig.frames[5].data[names.index("rim")]
    g = geometry(p1.params, np.concatenate([p1.q[-1], p1.qd[-1]]))
    np.testing.assert_allclose(np.column_stack([rim1.x, rim1.y, rim1.z]), g["rim"], atol=5e-5)
    with pytest.raises(ValueError, match=r"paths: expected one entry per trajectory \(2\)"):
        view.figure(p1, p2, paths=[path])
    with pytest.raises(ValueError, match=r"paths\[0\]: expected an \(m, 2\) array"):
        view.figure(p1, paths=[np.zeros(3)])
    with pytest.raises(ValueError, match="at least one Trajectory"):
        view.figure()


def test_import_unicycle_does_not_import_plotly():
    res = subprocess.run([sys.executable, "-c", "import sys, unicycle; t = unicycle.Trajectory; "
                          "print('plotly' in sys.modules, 'unicycle.view' in sys.modules)"],
                         capture_output=True, text=True)
    assert res.stdout.split() == ["False", "False"], res.stderr


def test_to_html_is_self_contained(ride, tmp_path):
    path = tmp_path / "ride.html"
    ride.to_html(path, fps=10)
    text = path.read_text()
    import re

    # every script is inline (plotly.js's own text names its CDN only as the default of
    # `topojsonURL`, for geo maps, which this figure has none of)
    assert re.findall(r"<script[^>]*>", text) == ["<script>"] * len(re.findall("<script", text))
    assert "<link" not in text and "Plotly.newPlot" in text and "#frame=" not in text[:1000]
    assert len(text) > 3e6  # plotly.js itself is inside


# ---- in a real browser -----------------------------------------------------------------------

def _screenshot_module():
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "view_screenshot", os.path.join(ROOT, "scripts", "view_screenshot.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


shots = _screenshot_module()  # the script that makes docs/figures/view_pattern2.png
CHROMIUM = shots.chromium()
MAGENTA, CYAN, GREEN = (255, 0, 255), (0, 255, 255), (0x1e, 0x84, 0x49)  # body: Renderer.STYLE


def screenshot(html, png, frame):
    assert shots.no_network_prefix(), "unshare -n is not allowed here: the page would be online"
    shots.screenshot(html, png, frame=frame, size=(900, 700))
    import matplotlib.image

    return (matplotlib.image.imread(png)[..., :3] * 255).round().astype(int)


def centroid(img, rgb, tol):
    mask = (np.abs(img - np.array(rgb)) <= tol).all(axis=-1)
    ys, xs = np.nonzero(mask)
    assert len(xs) > 20, f"colour {rgb} not found in the screenshot"
    return np.array([xs.mean(), ys.mean()]), len(xs)


def _polyline_centroid(p):
    """The length-weighted centroid of a polyline (where a drawn line's pixels average)."""
    seg = np.diff(p, axis=0)
    w = np.linalg.norm(seg, axis=1)
    mid = 0.5 * (p[1:] + p[:-1])
    return (mid * w[:, None]).sum(0) / w.sum()


@pytest.mark.skipif(CHROMIUM is None, reason="browser test: chromium is not installed "
                    "(make view-deps: apt-get install -y chromium)")
def test_exported_html_offline_in_chromium_puts_the_robot_where_geometry_does(ride, tmp_path):
    # a side view with an orthographic camera: screen x is world x, screen y is world z, so two
    # markers at known points calibrate the map and the body must be where geometry says
    cam = {"eye": {"x": 0, "y": -2.5, "z": 0}, "up": {"x": 0, "y": 0, "z": 1},
           "center": {"x": 0, "y": 0, "z": 0}, "projection": {"type": "orthographic"}}
    fig = view.figure_dict(ride, fps=10, follow=False, camera=cam)  # what to_html writes
    (xr, yr, zr) = (fig["layout"]["scene"][a]["range"] for a in ("xaxis", "yaxis", "zaxis"))
    ym = 0.5 * (yr[0] + yr[1])
    a = np.array([xr[0] + 0.1 * (xr[1] - xr[0]), ym, zr[0] + 0.15 * (zr[1] - zr[0])])
    b = np.array([xr[1] - 0.1 * (xr[1] - xr[0]), ym, zr[1] - 0.15 * (zr[1] - zr[0])])
    for p, rgb in ((a, MAGENTA), (b, CYAN)):
        fig["data"].append({"type": "scatter3d", "x": [p[0]], "y": [p[1]], "z": [p[2]],
                            "mode": "markers", "showlegend": False,
                            "marker": {"size": 9, "color": "rgb({},{},{})".format(*rgb),
                                       "symbol": "square", "line": {"width": 0}}})
    fig["layout"]["showlegend"] = False
    html = tmp_path / "ride.html"
    view.write_html(fig, html)
    times = view.frame_times([ride], 10)
    seen = {}
    for k in (0, len(times) - 1):
        img = screenshot(html, tmp_path / f"f{k}.png", k)
        pa, _ = centroid(img, MAGENTA, 40)
        pb, _ = centroid(img, CYAN, 40)
        scale = (pb - pa) / np.array([b[0] - a[0], b[2] - a[2]])  # px per m (y down: < 0)
        assert scale[0] > 0 and scale[1] < 0
        assert abs(abs(scale[1]) / scale[0] - 1) < 0.03  # equal scales: aspect ratio kept
        g = geometry(ride.params, view.state_at(ride, times[k]))
        body = _polyline_centroid(g["body"])
        expected = pa + scale * np.array([body[0] - a[0], body[2] - a[2]])
        got, count = centroid(img, GREEN, 30)
        height_px = abs(scale[1]) * (g["body"][-1, 2] - g["body"][0, 2])
        assert count > 0.3 * height_px * 5  # most of the body line is visible (>= 5 px wide)
        np.testing.assert_allclose(got, expected, atol=0.05 * height_px,
                                   err_msg=f"frame {k}: the body is not where geometry puts it")
        seen[k] = (got, expected)
    # the frame change moved it, by what geometry says (PATTERN 2 rides forward in 1 s)
    (g0, e0), (g1, e1) = seen.values()
    assert e1[0] - e0[0] > 40  # px
    assert abs((g1[0] - g0[0]) - (e1[0] - e0[0])) < 0.05 * abs(e1[0] - e0[0]) + 3
