"""Seeing a scene: an interactive 3D view in the browser (viser), and still pictures of it.

* :func:`view` serves a scene, a solution or a data file's cases at ``http://127.0.0.1:PORT/``:
  surfaces, body, each contact's frame and limit polytope (from its rows, clipped at a force
  scale), the forces as arrows colored by their row distance, the binding contact and row,
  gravity, a region's polygons and a capacity's load, the margin with its certified bracket and
  flags; sliders (incline, a turn of the feet, the COM offset, alpha*, F_max, any scalar leaf
  named) re-solve it live; a dropdown picks the case and a time slider steps through a
  climbing step. ``gecko-view`` is its command line.
* :func:`snapshot` draws the same to a PNG with matplotlib (no browser), or, with
  ``browser=True``, the live page itself rendered by headless Chromium (Playwright).
* :func:`draw` (the arrays drawn), :func:`contact_polytope`, :func:`load_cases`.

Units: N, m; the drawing is in the body frame turned so that gravity points down.
"""

from __future__ import annotations

from collections.abc import Sequence

from ._browser import CHROMIUM_ARGS, chromium_path, screenshot
from ._cases import ViewCase, ViewError, cases_of, load_cases, load_file, pick
from ._geometry import Binding, Drawing, Polytope, binding_row, contact_polytope, draw, row_distances, world_from_body
from ._params import Parameter
from ._server import Viewer, answer_of, check_port

__all__ = [
    "view",
    "snapshot",
    "Viewer",
    "ViewCase",
    "ViewError",
    "Drawing",
    "Polytope",
    "Binding",
    "Parameter",
    "draw",
    "contact_polytope",
    "binding_row",
    "row_distances",
    "world_from_body",
    "load_cases",
    "load_file",
    "cases_of",
    "pick",
    "check_port",
    "chromium_path",
    "CHROMIUM_ARGS",
    "answer_of",
    "screenshot",
]


def _as_cases(what, solution=None) -> tuple:
    from ...model.scene import Scene, batch_shape

    if isinstance(what, str):
        return load_cases(what)
    if isinstance(what, Scene):
        if batch_shape(what) != ():
            raise ViewError(f"view takes one unbatched scene (or a list of cases); got batch shape {batch_shape(what)}")
        forces, answer = None, None
        if solution is not None:
            import numpy as np

            forces, answer = np.asarray(solution.forces, float), answer_of(solution)
            if any(c.basis_frame == "wrench" for c in what.contacts):
                forces = np.concatenate([forces, np.asarray(solution.moments, float)], -1)  # pads read it
        return (ViewCase("scene", what, forces, answer),)
    if isinstance(what, Sequence) and all(isinstance(c, ViewCase) for c in what):
        return tuple(what)
    raise ViewError(f"view takes a Scene, a data file's path or ViewCases; got {type(what).__name__}")


def view(
    what: object,
    solution: object = None,
    *,
    case: str | None = None,
    params: Sequence[str] = (),
    host: str = "127.0.0.1",
    port: int = 8080,
    block: bool = True,
    settings: object = None,
) -> Viewer:
    """Serve a 3D view of ``what`` in the browser until stopped (Ctrl-C), or return it (``block=False``).

    Args:
        what: a :class:`~gecko_jax.model.scene.Scene` (unbatched), a data file's path
            (``figures/terrain.json``, ``region.json``, ``capacity.json``, ``actuation.json``,
            ``fig11.json``, ...) or a sequence of :class:`ViewCase`.
        solution: a :class:`~gecko_jax.SceneSolution` of the scene to show (else solved on demand).
        case: the case (or series) of a file to show first; the others stay in the dropdown.
        params: extra sliders, each a scalar leaf (``"mass"``, ``"foot1.p[3]=-6:-1"``; see
            :func:`gecko_jax.workflows.view._params.leaf`).
        host: where to serve (127.0.0.1: this machine only).
        port: the port (0: a free one).
        block: serve until interrupted (True), or return the running :class:`Viewer`.
        settings: the solver's :class:`~gecko_jax.BarrierSettings` for the live re-solves.

    Raises:
        ViewError: for a file without scenes, an unknown case (listing the known ones), a bad
            parameter or a port in use, before anything is served.
    """
    cases = _as_cases(what, solution)
    if case is not None:
        first = pick(cases, case)
        key = first.series or first.name
        cases = tuple(c for c in cases if (c.series or c.name) == key) + tuple(
            c for c in cases if (c.series or c.name) != key
        )
    viewer = Viewer(cases, params=params, host=host, port=port, settings=settings)
    print(f"gecko-view: serving {len(cases)} case(s) at {viewer.url} (Ctrl-C stops)", flush=True)
    if not block:
        return viewer
    import time

    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        viewer.close()
    return viewer


def snapshot(
    what, path: str, *, case: str | None = None, solution=None, solve: bool = True, browser: bool = False, **render_kw
) -> str:
    """A PNG of one case (the file's forces, or a fresh solve where it has none and ``solve``).

    ``browser``: the served page itself, rendered by headless Chromium (needs Playwright and a
    ``chromium``); else a matplotlib drawing of the same arrays. Returns ``path``.
    """
    from ._render import render
    from ._server import solve as solve_scene

    cases = _as_cases(what, solution)
    c = pick(cases, case) if case is not None else cases[0]
    if browser:
        from ._browser import screenshot

        with Viewer((c,), port=0) as viewer:
            return screenshot(viewer.url, path)
    forces, answer = c.forces, dict(c.answer or {})
    if forces is None and solve:
        forces, answer = solve_scene(c.scene)
    d = draw(c.scene, forces, answer=answer, region=c.region, load=c.load)
    return render(d, path, title=render_kw.pop("title", c.name), **render_kw)
