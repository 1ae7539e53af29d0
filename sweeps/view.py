"""``gecko-view``: a 3D view of a scene in the browser, or a still PNG of it.

gecko-view                                         StickyBot on the wall (90 deg), Table I feet
gecko-view figures/terrain.json --case pole_r_microspine_0.02
gecko-view figures/fig11.json --case dynamic_max_margin   (a time slider steps through the step)
gecko-view experiment=corner [hydra overrides]     runs the experiment (into a temporary folder), views its cases
gecko-view figures/region.json --png region.png    a PNG (matplotlib), no server
gecko-view figures/terrain.json --list             the file's cases

Sliders: the incline, a turn of the feet, the COM offset, alpha* and F_max (where the scene has
them), and each ``--param`` (``mass``, ``gravity_magnitude``, ``foot1.p[3]=-6:-1``, ...). The page
is served on 127.0.0.1 only; ``--port 0`` picks a free port. Ctrl-C stops.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time


def _parser():
    p = argparse.ArgumentParser(
        prog="gecko-view", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("what", nargs="*", help="a data file (JSON), or Hydra overrides starting with experiment=NAME")
    p.add_argument("--case", help="the case (or a climbing step's series) to show first")
    p.add_argument(
        "--param", action="append", default=[], help="an extra slider: a scalar leaf of the scene (repeatable)"
    )
    p.add_argument("--host", default="127.0.0.1", help="where to serve (default 127.0.0.1: this machine only)")
    p.add_argument("--port", type=int, default=8080, help="port (default 8080; 0: any free port)")
    p.add_argument("--png", help="write a still picture of the case to this file instead of serving")
    p.add_argument("--list", action="store_true", help="list the cases and exit")
    return p


def _default_cases():
    import gecko_jax as gj
    from gecko_jax.model import scene as sc
    from gecko_jax.workflows.view import ViewCase

    robot = gj.stickybot()
    scene = sc.from_robot(robot, gj.DirectionalAdhesion(1.0, 25.0, 3.0), 90.0, [0.0, 0.0, 180.0, 180.0])
    return (ViewCase("stickybot_wall_90deg", scene),)


def _experiment_cases(overrides):
    """Run the experiment the overrides name into a fresh folder; every case of the data files it wrote."""
    import dataclasses

    from hydra import compose, initialize_config_module

    from gecko_jax.workflows.view import ViewError, cases_of, load_file

    from .common import enable_compile_cache
    from .run import run_experiment
    from .schema import ConfigError, validate

    with initialize_config_module(config_module="gecko_sweeps.configs", version_base="1.3"):
        try:
            raw = compose(config_name="config", overrides=list(overrides))
        except Exception as err:  # hydra's own errors name the override
            raise ViewError(f"the overrides {list(overrides)}: {err}") from None
    try:
        conf = dataclasses.replace(validate(raw), out_dir=None)  # the view writes nothing into figures/
    except ConfigError as err:
        raise ViewError(str(err)) from None
    enable_compile_cache(conf)
    out = tempfile.mkdtemp(prefix=f"gecko-view-{conf.experiment.name}-")
    print(f"gecko-view: running experiment {conf.experiment.name} into {out} ...", flush=True)
    t = time.perf_counter()
    run_experiment(conf, out)
    print(f"gecko-view: done in {time.perf_counter() - t:.1f} s", flush=True)
    cases = []
    for name in sorted(os.listdir(out)):
        if name.endswith(".json") and name != "summary.json":
            try:
                cases += cases_of(load_file(os.path.join(out, name)), name)
            except ViewError:
                continue  # a data file without scenes (a curve table)
    if not cases:
        raise ViewError(f"experiment {conf.experiment.name} wrote no data file with scenes into {out}")
    return tuple(cases)


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    from gecko_jax.workflows.devices import use_host_devices

    use_host_devices(strict=False)
    import jax

    # The live solves in float64 (the entry point's switch; the library sets none): the exact
    # bracket needs it.
    jax.config.update("jax_enable_x64", True)
    from gecko_jax.workflows import view as v

    try:
        overrides = [a for a in args.what if "=" in a]
        files = [a for a in args.what if "=" not in a]
        if overrides and files or len(files) > 1:
            raise v.ViewError("give one data file, or Hydra overrides (experiment=NAME ...), not both")
        if overrides:
            if not any(o.split("=")[0].lstrip("+") == "experiment" for o in overrides):
                raise v.ViewError("Hydra overrides need experiment=NAME (e.g. experiment=corner)")
            cases = _experiment_cases(overrides)
        elif files:
            print(f"gecko-view: reading {files[0]} ...", flush=True)
            cases = v.load_cases(files[0])
        else:
            cases = _default_cases()
        if args.list:
            for name in dict.fromkeys(c.series or c.name for c in cases):
                print(name)
            return 0
        if args.png:
            v.snapshot(list(cases), args.png, case=args.case)
            print(f"gecko-view: wrote {args.png}")
            return 0
        v.view(list(cases), case=args.case, params=args.param, host=args.host, port=args.port)
    except v.ViewError as err:
        print(f"gecko-view: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
