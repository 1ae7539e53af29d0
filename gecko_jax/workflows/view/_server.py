"""The live view: a viser server (a local web page) that draws a :class:`~._geometry.Drawing` and
re-solves the margin as its sliders move.

NOTE: viser rather than meshcat: viser ships its built web client inside the wheel (no download
at run time, nothing outside 127.0.0.1), has GUI sliders, dropdowns and text on the page with
Python callbacks (meshcat has no GUI controls of its own), and meshes, arrows, frames, lines and
labels as scene nodes.
"""

from __future__ import annotations

import errno
import socket
import threading

import numpy as np

from . import _geometry, _params
from ._cases import ViewCase, ViewError


def check_port(host: str, port: int) -> int:
    """``port`` if it is free on ``host`` (0: a free one, chosen now), else a :class:`ViewError`."""
    if not isinstance(port, int) or not 0 <= port <= 65535:
        raise ViewError(f"port must be an integer in 0..65535 (0: any free port); got {port!r}")
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind((host, port))
        except OSError as err:
            if err.errno == errno.EADDRINUSE:
                raise ViewError(
                    f"port {port} on {host} is in use; give another with --port, or --port 0 for a free one"
                ) from None
            raise ViewError(f"cannot serve on {host}:{port}: {err.strerror}") from None
        return int(s.getsockname()[1])


def answer_of(sol) -> dict:
    """What the page prints of a :class:`~gecko_jax.SceneSolution` of one unbatched scene."""
    return dict(
        margin=float(sol.margin),
        lower=float(sol.lower),
        upper=float(sol.upper),
        gap_bound=float(sol.gap_bound),
        converged=bool(sol.converged),
    )


def solve(scene, settings=None):
    """``(forces (n, 3), answer)`` of :func:`gecko_jax.solve_scene` on one unbatched scene (``(n, 6)``
    with the moments where the scene has a pad)."""
    from ...analyses.margin import solve_scene

    sol = solve_scene(scene, settings=settings)
    f = np.asarray(sol.forces, float)
    if any(c.basis_frame == "wrench" for c in scene.contacts):
        f = np.concatenate([f, np.asarray(sol.moments, float)], -1)  # pads: their rows read the moment too
    return f, answer_of(sol)


def _wxyz(R):
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method)."""
    R = np.asarray(R, float)
    t = np.trace(R)
    if t > 0:
        w = np.sqrt(1 + t) / 2
        return np.array(
            [w, (R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w), (R[1, 0] - R[0, 1]) / (4 * w)]
        )
    i = int(np.argmax(np.diag(R)))
    j, k = (i + 1) % 3, (i + 2) % 3
    r = np.sqrt(1 + R[i, i] - R[j, j] - R[k, k])
    q = np.zeros(4)
    q[1 + i] = r / 2
    q[1 + j] = (R[j, i] + R[i, j]) / (2 * r)
    q[1 + k] = (R[k, i] + R[i, k]) / (2 * r)
    q[0] = (R[k, j] - R[j, k]) / (2 * r)
    return q


def _rgb(c) -> np.ndarray:
    """``(3,)`` uint8 of a 0-1 RGB color."""
    return np.round(255 * np.asarray(c, float)).astype(np.uint8)


class Viewer:
    """A served 3D view of cases (one shown at a time), with sliders that re-solve it.

    ``url`` is the page (``http://HOST:PORT/``); :meth:`close` stops the server. ``text`` is
    what the page's answer panel shows now; ``scene`` and ``forces`` what it draws.
    """

    def __init__(self, cases, *, params=(), host: str = "127.0.0.1", port: int = 0, settings=None):
        try:
            import viser
        except ImportError:  # pragma: no cover - viser is in the view and test extras
            raise ViewError("the 3D view needs viser: pip install 'gecko_jax[view]'") from None
        if not cases:
            raise ViewError("nothing to view: no cases")
        self.cases = tuple(cases)
        self._series = {}
        for c in self.cases:
            self._series.setdefault(c.series or c.name, []).append(c)
        self._param_specs = tuple(params)
        for spec in self._param_specs:  # named before anything is served
            _params.leaf(self.cases[0].scene, spec)
        self._settings = settings
        self._lock = threading.Lock()
        port = check_port(host, port)
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.url = f"http://{host}:{self.server.get_port()}/"
        # Nothing leaves 127.0.0.1: no share tunnel.
        self.server.gui.configure_theme(show_share_button=False, control_width="large")
        self.server.scene.set_up_direction("+z")
        self._camera_set = False
        self._nodes: list = []
        self._sliders: list = []
        self.text: tuple = ()
        gui = self.server.gui
        self._answer = gui.add_markdown("")
        self._status = gui.add_markdown("")
        names = list(self._series)
        self._case = gui.add_dropdown("case", names, initial_value=names[0])
        self._time = None
        self._case.on_update(lambda _: self._select(self._case.value))
        self._select(names[0])

    # -- state -------------------------------------------------------------

    def _select(self, series: str):
        with self._lock:
            members = self._series[series]
            if self._time is not None:
                self._time.remove()
                self._time = None
            if len(members) > 1:
                self._time = self.server.gui.add_slider("sample (time)", 0, len(members) - 1, 1, 0)
                self._time.on_update(lambda _: self._show_sample())
            self._current = members[0]
            self._region_now = None
            self._build_sliders()
        self._refresh(use_file=True)

    def _show_sample(self):
        assert self._time is not None
        self._current = self._series[self._case.value][int(self._time.value)]
        self._refresh(use_file=True)

    def _build_sliders(self):
        for s in self._sliders:
            s.remove()
        case = self._current
        for h in getattr(self, "_region_controls", ()):
            h.remove()
        self._region_controls: tuple = ()
        if case.region_query is not None:
            button = self.server.gui.add_button("refine the region again (certified)")
            bar = self.server.gui.add_progress_bar(0.0, visible=False, animated=True)
            button.on_click(lambda _: self.refine_region())
            self._region_controls = (button, bar)
        self._params = _params.defaults(case.scene) + tuple(
            _params.leaf(case.scene, spec) for spec in self._param_specs
        )
        self._sliders = []
        for par in self._params:
            h = self.server.gui.add_slider(
                f"{par.name} ({par.unit})" if par.unit else par.name, par.lo, par.hi, par.step, par.initial
            )
            h.on_update(lambda _: self._refresh(use_file=False))
            self._sliders.append(h)

    def values(self) -> dict:
        """``{slider name: value}`` of the sliders now."""
        return {p.name: float(s.value) for p, s in zip(self._params, self._sliders, strict=True)}

    def set(self, name: str, value: float):
        """Move the slider ``name`` (as a user would; the view re-solves)."""
        for p, s in zip(self._params, self._sliders, strict=True):
            if p.name == name:
                s.value = value
                self._refresh(use_file=False)
                return
        raise ViewError(f"no slider {name!r}; the sliders: {[p.name for p in self._params]}")

    def refine_region(self):
        """The robust support region of the scene now (:func:`gecko_jax.region` with the file's plane,
        box and floor), drawn in place of the file's; the page shows a progress bar meanwhile."""
        from ...analyses.regions import Region, region

        case = self._current
        if case.region_query is None:
            raise ViewError(f"case {case.name!r} holds no region")
        bar = self._region_controls[1]
        bar.visible = True
        self._status.content = "*refining the support region (the first refine of a structure compiles) ...*"
        values = [float(s.value) for s in self._sliders]
        scene = _params.apply_all(case.scene, self._params, values)
        q = case.region_query
        try:
            R = region(scene, plane=q["plane"], box=q["box"], floor=q["floor"])  # an unbatched scene: one Region
            assert isinstance(R, Region)
        finally:
            bar.visible = False
        self._region_now = (values, np.asarray(R.plane), R.inner, R.outer, R.status, R.area_inner, R.area_outer)
        self._refresh(use_file=False)

    def _refresh(self, use_file: bool):
        with self._lock:
            case: ViewCase = self._current
            values = [float(s.value) for s in self._sliders]
            at_file = all(abs(v - p.initial) < 1e-12 for p, v in zip(self._params, values, strict=True))
            scene = _params.apply_all(case.scene, self._params, values)
            region, region_note = case.region, None
            if self._region_now is not None and self._region_now[0] == values:
                _, plane, inner, outer, status, a_in, a_out = self._region_now
                region = (plane, inner, outer)
                region_note = f"region refined now: {status}, area {a_in:.4g} to {a_out:.4g} m^2 (inner, outer)"
            elif case.region is not None and not (use_file or at_file):
                region, region_note = None, "region: the file's holds at its own parameters; refine it again"
            if (use_file or at_file) and case.forces is not None:
                forces, answer, how = case.forces, dict(case.answer or {}), f"as {case.name} in its file"
            else:
                self._status.content = "*solving (the first solve of a scene structure compiles: a few seconds)*"
                try:
                    forces, answer = solve(scene, self._settings)
                    how = "solved now (gecko_jax.solve_scene)"
                except ValueError as err:
                    forces, answer, how = None, {}, f"not solved: {err}"
            self.scene, self.forces = scene, forces
            ok = forces is not None and np.all(np.isfinite(forces))
            drawing = _geometry.draw(scene, forces if ok else None, answer=answer, region=region, load=case.load)
            self.text = drawing.text + ((region_note,) if region_note else ())
            self._answer.content = "  \n".join(f"**{t}**" if t.startswith("margin") else t for t in self.text)
            self._status.content = f"*{how}*"
            self._draw(drawing)

    # -- drawing -----------------------------------------------------------

    def _draw(self, d: _geometry.Drawing):
        sc = self.server.scene
        for h in reversed(self._nodes):  # children before their parent
            h.remove()
        nodes: list = [sc.add_frame("/world", wxyz=_wxyz(d.world_from_body), show_axes=False)]
        size = max(float(np.max(np.ptp(np.vstack([m.vertices for m in d.meshes]), axis=0))), 0.05)
        for m in d.meshes:
            nodes.append(
                sc.add_mesh_simple(
                    f"/world/{m.name}", m.vertices, m.faces, color=_rgb(m.color), opacity=m.opacity, side="double"
                )
            )
        for a in d.arrows:
            length = float(np.linalg.norm(a.end - a.start))
            if length < 1e-9:
                continue
            nodes.append(
                sc.add_arrows(
                    f"/world/{a.name}",
                    np.array([[a.start, a.end]]),
                    _rgb(a.color),
                    shaft_radius=0.007 * size,
                    head_radius=0.016 * size,
                    head_length=min(0.03 * size, 0.4 * length),
                )
            )
        for line in d.lines:
            pts = np.vstack([line.points, line.points[:1]]) if line.closed else line.points
            nodes.append(
                sc.add_line_segments(f"/world/{line.name}", np.stack([pts[:-1], pts[1:]], 1), _rgb(line.color))
            )
        for fr in d.frames:
            nodes.append(
                sc.add_frame(
                    f"/world/{fr.name}",
                    wxyz=_wxyz(fr.rotation),
                    position=fr.position,
                    axes_length=0.04 * size,
                    axes_radius=0.002 * size,
                )
            )
            nodes.append(
                sc.add_label(f"/world/{fr.name}/label", fr.name.split("/")[-1], position=(0.0, 0.0, 0.02 * size))
            )
        self._nodes = nodes
        if not self._camera_set:
            self._aim(d)

    def _aim(self, d: _geometry.Drawing):
        """The first camera: from the side the contacts face, 25 deg above, the whole scene in view."""
        W = d.world_from_body
        P = np.vstack([m.vertices for m in d.meshes]) @ W.T
        centre = 0.5 * (P.min(0) + P.max(0))
        extent = float(np.max(np.ptp(P, axis=0)))
        n = np.mean([fr.rotation[:, 2] for fr in d.frames], axis=0) @ W.T
        horiz = np.array([n[0], n[1], 0.0])
        if np.linalg.norm(horiz) < 0.3:  # a floor or a ceiling: from the side, higher up
            look = np.array([0.6, -0.8, 1.2])
        else:
            h = horiz / np.linalg.norm(horiz)
            c, s = np.cos(np.deg2rad(35.0)), np.sin(np.deg2rad(35.0))  # 35 deg to one side
            h = np.array([c * h[0] - s * h[1], s * h[0] + c * h[1], 0.0])
            look = h + np.array([0.0, 0.0, 0.47])  # tan 25 deg above
        look = look / np.linalg.norm(look)
        cam = self.server.initial_camera
        cam.look_at = tuple(centre)
        cam.position = tuple(centre + 1.15 * extent * look)
        cam.up = (0.0, 0.0, 1.0)
        self._camera_set = True

    def close(self):
        """Stop serving."""
        self.server.stop()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
