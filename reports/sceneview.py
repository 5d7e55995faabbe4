"""A view of the scene from outside: its objects, its lights (positions, directions,
spot cones) and the camera's frustum, so a reader sees what was rendered.

pyvista renders it off-screen. Where VTK cannot open a render window (no OSMesa,
EGL or X), a matplotlib 3-D plot of the same things is drawn instead and the
returned record says so, for the page to tell the reader.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from scenes import Scene


@dataclass
class SceneView:
    path: Path
    backend: str  # "pyvista" | "matplotlib"
    note: str = ""


def _frame(scene: Scene):
    """World-space things to draw: camera eye, the frustum's far corners, the lights."""
    from scenes.geometry import build

    geom = build(scene)
    lo, hi = geom.bounds()
    size = float(np.linalg.norm(hi - lo)) or 1.0
    cam = scene.camera
    world_from_eye = np.linalg.inv(cam.eye_from_world())
    eye = np.asarray(cam.eye, float)
    depth = float(np.linalg.norm(np.asarray(cam.target, float) - eye)) or size
    h = depth * math.tan(math.radians(cam.fov) / 2)
    w = h * cam.aspect
    corners = [(world_from_eye @ np.array([x, y, -depth, 1.0]))[:3] for x, y in ((-w, -h), (w, -h), (w, h), (-w, h))]
    lights = []
    for i, l in enumerate(scene.lights):
        if l.space == "camera":
            p = world_from_eye @ np.asarray(l.position, float)
            d = world_from_eye[:3, :3] @ np.asarray(l.spot_direction, float)
        else:
            p = np.asarray(l.position, float)
            d = np.asarray(l.spot_direction, float)
        colour = np.clip(np.asarray(l.diffuse, float) / max(max(l.diffuse), 1e-6), 0, 1)
        if l.directional:
            towards = p[:3] / (np.linalg.norm(p[:3]) or 1.0)
            centre = (lo + hi) / 2
            lights.append({"kind": "directional", "at": centre + towards * size * 0.75, "dir": -towards,
                           "colour": colour, "index": i})
        else:
            lights.append({"kind": "spot" if l.spot else "point", "at": p[:3] / p[3], "dir": d / (np.linalg.norm(d) or 1),
                           "cutoff": l.spot_cutoff, "radius": l.radius, "colour": colour, "index": i})
    return geom, size, eye, corners, lights


def render_view(scene: Scene, path: Path, *, size=(560, 420)) -> SceneView:
    """Write the view to `path` (PNG)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        import pyvista as pv

        # VTK tries X first and logs a warning before it falls back to off-screen EGL/OSMesa
        with pv.vtk_verbosity("off"):
            _pyvista(scene, path, size)
        return SceneView(path, "pyvista")
    except Exception as e:  # no render window here: draw it with matplotlib instead
        _matplotlib(scene, path, size)
        return SceneView(path, "matplotlib",
                         f"pyvista could not render off-screen here ({type(e).__name__}: {e}); "
                         "this is matplotlib's 3-D plot of the same scene")


def _pyvista(scene: Scene, path: Path, size) -> None:
    import pyvista as pv

    pv.OFF_SCREEN = True
    geom, extent, eye, corners, lights = _frame(scene)
    pl = pv.Plotter(off_screen=True, window_size=list(size))
    pl.set_background("white")
    for mesh in geom.meshes:
        faces = np.hstack([np.full((len(mesh.faces), 1), 3), mesh.faces]).astype(np.int64).ravel()
        poly = pv.PolyData(mesh.positions, faces)
        c = np.clip(np.asarray(mesh.material.diffuse) + np.asarray(mesh.material.emission), 0, 1)
        pl.add_mesh(poly, color=c, opacity=max(0.25, mesh.material.alpha), smooth_shading=True,
                    show_edges=len(mesh.faces) < 400, edge_color="#9aa0a6", line_width=0.5,
                    culling="back")  # walls facing inwards vanish: we look in from outside
    s = extent * 0.04
    for L in lights:
        c = L["colour"]
        if L["kind"] == "directional":
            pl.add_mesh(pv.Arrow(start=L["at"], direction=L["dir"], scale=extent * 0.3), color="#e6b800")
        else:
            pl.add_mesh(pv.Sphere(radius=max(L["radius"], s * 0.6), center=L["at"]), color="#ffcc00")
            if L["kind"] == "spot":
                length = extent * 0.35
                half = math.radians(min(L["cutoff"], 89.0))
                pl.add_mesh(pv.Cone(center=L["at"] + L["dir"] * length / 2, direction=-L["dir"], height=length,
                                    radius=length * math.tan(half), resolution=32, capping=False),
                            color="#ffcc00", opacity=0.25)
                pl.add_mesh(pv.Arrow(start=L["at"], direction=L["dir"], scale=length * 0.8), color="#e6b800")
        pl.add_point_labels([L["at"]], [f"light {L['index']}"], font_size=10, point_size=1, shape=None,
                            text_color="#5f4b00", always_visible=True)
        _ = c
    for c in corners:
        pl.add_mesh(pv.Line(eye, c), color="#2f6fb3", line_width=2)
    for a, b in zip(corners, corners[1:] + corners[:1]):
        pl.add_mesh(pv.Line(a, b), color="#2f6fb3", line_width=2)
    pl.add_mesh(pv.Sphere(radius=s * 0.5, center=eye), color="#2f6fb3")
    pl.add_point_labels([eye], ["camera"], font_size=10, point_size=1, shape=None, text_color="#2f6fb3",
                        always_visible=True)
    # look from outside: back and up from the camera, to one side
    everything = np.vstack([geom.positions, [eye], corners, [L["at"] for L in lights] or [eye]])
    lo, hi = everything.min(axis=0), everything.max(axis=0)
    centre = (lo + hi) / 2
    view = np.asarray(scene.camera.target, float) - eye
    view /= np.linalg.norm(view) or 1.0
    up = np.asarray(scene.camera.up, float)
    side = np.cross(view, up)
    side /= np.linalg.norm(side) or 1.0
    diag = float(np.linalg.norm(hi - lo)) or 1.0
    pos = centre - view * diag * 0.75 + side * diag * 0.75 + up * diag * 0.55
    pl.camera_position = [tuple(pos), tuple(centre), tuple(up)]
    pl.camera.view_angle = 35.0
    pl.screenshot(str(path), return_img=False)
    pl.close()


def _matplotlib(scene: Scene, path: Path, size) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    geom, extent, eye, corners, lights = _frame(scene)
    fig = plt.figure(figsize=(size[0] / 100, size[1] / 100), dpi=100)
    ax = fig.add_subplot(projection="3d")
    for mesh in geom.meshes:
        f = mesh.faces
        if len(f) > 3000:
            f = f[:: len(f) // 3000 + 1]
        c = np.clip(np.asarray(mesh.material.diffuse), 0, 1)
        ax.add_collection3d(Poly3DCollection(mesh.positions[f], facecolor=c, edgecolor="none", alpha=0.8))
    for c in corners:
        ax.plot(*np.c_[eye, c], color="#2f6fb3")
    for a, b in zip(corners, corners[1:] + corners[:1]):
        ax.plot(*np.c_[a, b], color="#2f6fb3")
    for L in lights:
        ax.scatter(*L["at"], color="#ffcc00", s=40, edgecolor="black")
        ax.quiver(*L["at"], *(L["dir"] * extent * 0.25), color="#e6b800")
        ax.text(*L["at"], f"light {L['index']}", fontsize=7)
    ax.text(*eye, "camera", fontsize=7, color="#2f6fb3")
    pts = np.vstack([geom.positions, [eye], corners])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    c, r = (lo + hi) / 2, (hi - lo).max() / 2
    ax.set_xlim(c[0] - r, c[0] + r)
    ax.set_ylim(c[1] - r, c[1] + r)
    ax.set_zlim(c[2] - r, c[2] + r)
    fig.savefig(path)
    plt.close(fig)
