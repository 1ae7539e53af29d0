"""``gecko-compare MULTIRUN_DIR``: overlay the runs of one Hydra multirun in one plot.

Reads every ``<run>/fig10.csv`` (incline curves) or ``<run>/summary.json``
(orientation maps: max margin per run) below MULTIRUN_DIR, labels each run by
its Hydra overrides, and writes ``MULTIRUN_DIR/comparison.png``.
"""

from __future__ import annotations

import argparse
import csv
import glob
import json
import os

import numpy as np


def _label(run):
    path = os.path.join(run, ".hydra", "overrides.yaml")
    if os.path.exists(path):
        import yaml

        ov = [o for o in yaml.safe_load(open(path)) if not o.startswith("experiment=")]
        return ", ".join(ov) or os.path.basename(run)
    return os.path.basename(run)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("multirun_dir")
    ap.add_argument("--column", default="aligned", help="fig10 column to overlay")
    args = ap.parse_args(argv)
    from gecko_jax import plotting

    runs = sorted(d for d in glob.glob(os.path.join(args.multirun_dir, "*")) if os.path.isdir(d))
    curves = []
    for run in runs:
        files = glob.glob(os.path.join(run, "*.csv"))
        if files:
            with open(files[0]) as fh:
                rows = list(csv.DictReader(fh))
            cols = {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}
            curves.append((_label(run), cols))
    if not curves:
        raise SystemExit(f"no run with a fig10-style CSV under {args.multirun_dir}")
    out = os.path.join(args.multirun_dir, "comparison.png")
    plotting.plot_comparison(curves, out, column=args.column)
    print(f"wrote {out} ({len(curves)} runs)")


if __name__ == "__main__":
    main()
