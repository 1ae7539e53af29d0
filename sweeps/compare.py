"""``gecko-compare MULTIRUN_DIR``: overlay the runs of one Hydra multirun in one plot.

Reads every ``<run>/fig10.csv`` (incline curves) below MULTIRUN_DIR, labels
each run by the Hydra overrides that differ between runs, and writes
``MULTIRUN_DIR/comparison.png``.
"""

from __future__ import annotations

import argparse
import csv
import glob
import os

import numpy as np


def _overrides(run):
    path = os.path.join(run, ".hydra", "overrides.yaml")
    if not os.path.exists(path):
        return []
    import yaml

    with open(path) as fh:
        return [o for o in yaml.safe_load(fh) if not o.startswith("experiment=")]


def _labels(runs):
    """Each run's label: the overrides that differ between the runs (all of them if none differ)."""
    ovs = [_overrides(r) for r in runs]
    common = set.intersection(*map(set, ovs)) if ovs else set()
    return [
        ", ".join(o for o in ov if o not in common) or ", ".join(ov) or os.path.basename(r)
        for r, ov in zip(runs, ovs, strict=False)
    ]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("multirun_dir")
    ap.add_argument("--column", default="aligned", help="fig10 column to overlay")
    args = ap.parse_args(argv)
    from gecko_jax.workflows import plotting

    runs = sorted(d for d in glob.glob(os.path.join(args.multirun_dir, "*")) if os.path.isdir(d))
    runs = [r for r in runs if glob.glob(os.path.join(r, "*.csv"))]
    curves = []
    for run, label in zip(runs, _labels(runs), strict=False):
        with open(glob.glob(os.path.join(run, "*.csv"))[0]) as fh:
            rows = list(csv.DictReader(fh))
        curves.append((label, {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}))
    if not curves:
        raise SystemExit(f"no run with a fig10-style CSV under {args.multirun_dir}")
    out = os.path.join(args.multirun_dir, "comparison.png")
    plotting.plot_comparison(curves, out, column=args.column)
    print(f"wrote {out} ({len(curves)} runs)")


if __name__ == "__main__":
    main()
