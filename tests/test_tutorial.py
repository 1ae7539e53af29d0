"""The tutorial (docs/tutorial.py, a jupytext percent script) runs as a notebook, start to end.

Reference: the tutorial's own printed claims, re-derived here from its executed outputs: the
bracket holds around HiGHS's margin, the grid has no flagged point, the design study does not
lose worst-case margin (HiGHS-checked in the tutorial). Full tier: it compiles a dozen structures.
"""

import os
import re

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

pytestmark = pytest.mark.full


def test_tutorial_executes_and_its_numbers_hold(tmp_path):
    jupytext = pytest.importorskip("jupytext")
    nbclient = pytest.importorskip("nbclient")
    nb = jupytext.read(os.path.join(ROOT, "docs", "tutorial.py"))
    client = nbclient.NotebookClient(
        nb, timeout=900, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    )
    client.execute()
    text = "\n".join(
        out.get("text", "") for cell in nb.cells if cell.cell_type == "code" for out in cell.get("outputs", [])
    )
    images = sum("image/png" in out.get("data", {}) for cell in nb.cells for out in cell.get("outputs", []))
    assert images == 3  # the grid, the support region and the step
    m = re.search(r"margin ([-\d.]+) N, certified bracket \[([-\d.]+), ([-\d.]+)\] N", text)
    d, lo, hi = map(float, m.groups())
    highs = float(re.search(r"HiGHS: ([-\d.]+) N", text).group(1))
    # printed to 4 decimals: the bracket holds HiGHS's d* up to that rounding (5e-5 N)
    assert lo - 5e-5 <= highs <= hi + 5e-5 and d <= highs + 5e-5
    assert "converged: True" in text and "flagged: 0" in text and "all solved: True" in text
    start = [float(x) for x in re.search(r"start \[\s*([-\d.]+)\s+([-\d.]+)\]", text).groups()]
    opt = [float(x) for x in re.search(r"optimized \[\s*([-\d.]+)\s+([-\d.]+)\]", text).groups()]
    # printed to 3 decimals: each side rounds by at most 5e-4 N, so 1e-3 N covers both
    assert min(opt) >= min(start) - 1e-3
