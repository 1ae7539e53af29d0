"""The pictures of docs/view.md and the README's "See it", made by gecko_jax.workflows.view from the
data files in figures/ (run from the repository root: ``python docs/view_pictures.py``).

Still drawings (matplotlib) of a corner, a pole, the wall-to-ceiling transition, a climbing step
and a support region; and, where Chromium and Playwright are installed, the live page itself as
headless Chromium renders it (``figures/view_browser.png``).
"""

import os
import sys

import jax

jax.config.update("jax_enable_x64", True)

from gecko_jax.workflows import view as v  # noqa: E402

FIG = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "figures")

STILLS = (
    ("view_corner.png", "terrain.json", "corner_directional_adhesion_110"),
    ("view_pole.png", "terrain.json", "pole_r_microspine_0.02"),
    ("view_wall_to_ceiling.png", "terrain.json", "wall_to_ceiling_directional_adhesion_60"),
    ("view_step.png", "fig11.json", "dynamic_max_margin_134"),
    ("view_region.png", "region.json", "stickybot_90"),
)


def main() -> int:
    for out, data, case in STILLS:
        print(v.snapshot(os.path.join(FIG, data), os.path.join(FIG, out), case=case))
    if v.chromium_path() is None:
        print("no chromium: figures/view_browser.png not redrawn", file=sys.stderr)
        return 0
    print(
        v.snapshot(
            os.path.join(FIG, "terrain.json"), os.path.join(FIG, "view_browser.png"), case=STILLS[0][2], browser=True
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
