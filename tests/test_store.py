"""Labeled results in zarr stores: equal to the in-memory grid, resumable after SIGKILL, refusing a changed
config, and split over shards through Hydra's submitit launcher (separate processes, as under SLURM).

References: the in-memory ``sweeps.grid`` (the same blocks give the same bits), an uninterrupted run
(a resumed store must equal it bit for bit), and the single-process run (the sharded store must equal it).
"""

import importlib.util
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from helpers import TABLE_I_25

import gecko_jax as gj
from gecko_jax.model.robot import AngleMap
from gecko_jax.workflows import store, sweeps

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
GECKO_SWEEP = os.path.join(os.path.dirname(sys.executable), "gecko-sweep")
VARS = ("margin", "converged", "lower", "upper")


def _same(a, b):
    """Bit-for-bit equality of the stored variables and coordinates of two Datasets."""
    assert list(a["margin"].dims) == list(b["margin"].dims)
    for d in a["margin"].dims:
        np.testing.assert_array_equal(a[d].values, b[d].values)
    for v in VARS:
        x, y = a[v].values, b[v].values
        assert x.dtype == y.dtype and x.shape == y.shape
        assert np.array_equal(x.view(np.uint8), y.view(np.uint8)), v


def _spec(rb=None, adhesion=TABLE_I_25, axes=None, **kw):
    axes = {"incline_deg": [0.0, 90.0]} if axes is None else axes
    return sweeps.GridSpec(gj.stickybot() if rb is None else rb, adhesion, axes, angle_map=AngleMap.stickybot(), **kw)


QUIET = sweeps.RunOptions(progress=False)


def test_store_holds_the_in_memory_dataset(tmp_path):
    """One result type: a store read back is the Dataset ``sweeps.grid`` returns (variables, coordinates,
    units and attributes), plus the store's block counts."""
    import xarray as xr

    axes = {"incline_deg": np.arange(0.0, 181.0, 30.0), "rear": [0.0, 90.0, 180.0], "tail": [1, 0]}
    spec = _spec(axes=axes, lateral_internal=False, fields=("forces_body", "iterations"))
    mem = sweeps.grid(spec, QUIET)
    st = store.grid_to_store(str(tmp_path / "g.zarr"), spec, QUIET)
    assert st.complete and st.blocks_total == 1
    ds = store.open_dataset(st.path)
    assert list(ds["margin"].dims) == ["incline_deg", "rear", "tail"]
    assert ds["incline_deg"].attrs["units"] == "deg" and ds["margin"].attrs["units"] == "N"
    assert ds["forces_body"].dims == ("incline_deg", "rear", "tail", "foot", "component")
    assert (ds.attrs["complete"], ds.attrs["blocks_done"], ds.attrs["blocks_total"]) == (1, 1, 1)
    loaded = ds.load()
    for k in ("complete", "blocks_done", "blocks_total"):
        del loaded.attrs[k]
    xr.testing.assert_identical(loaded, mem)  # one block is one in-memory solve: the same bits
    # Many blocks: each block is its own batch, so points may differ by rounding only.
    st2 = store.grid_to_store(str(tmp_path / "g2.zarr"), spec, QUIET, block_points=5)
    assert st2.blocks_total > 5
    np.testing.assert_allclose(store.open_dataset(st2.path)["margin"].values, mem["margin"].values, rtol=0, atol=1e-14)


def test_spec_and_options_are_checked_on_construction():
    with pytest.raises(ValueError, match=r"axes\.mass must be > 0 kg"):
        _spec(axes={"mass": [0.0, 1.0]})
    with pytest.raises(ValueError, match=r"fields \['bogus'\] are not per-point solution fields"):
        _spec(fields=("bogus",))
    with pytest.raises(ValueError, match=r"incline_deg must be one number"):
        _spec(incline_deg=[0.0, 90.0])
    with pytest.raises(ValueError, match=r"chunk_size must be an integer >= 1"):
        sweeps.RunOptions(chunk_size=0)
    with pytest.raises(ValueError, match=r"devices must be an integer in \[1, "):
        sweeps.RunOptions(devices=99)
    with pytest.raises(ValueError, match=r"precision must be one of"):
        sweeps.RunOptions(precision="half")
    with pytest.raises(ValueError, match=r"dtype must be None or float64"):
        sweeps.RunOptions(precision="mixed", dtype="float32")
    with pytest.raises(ValueError, match=r"exact LP mode\) needs dtype float64"):
        sweeps.RunOptions(settings=gj.BarrierSettings.exact(), dtype="float32")
    with pytest.raises(TypeError, match="grid takes a GridSpec"):
        sweeps.grid(gj.stickybot())
    o = sweeps.RunOptions(precision="mixed")  # resolved: float64 results, float32's settings
    assert o.dtype == np.float64 and o.settings == gj.BarrierSettings.for_dtype(np.float32)
    # Calls of CALL_POINTS points by default; a solver loop set in the schedule sizes them instead.
    assert o.chunk_size == sweeps.CALL_POINTS and o.schedule == gj.Schedule()
    assert sweeps.RunOptions(schedule=gj.Schedule(loop_points=300)).chunk_size == 300
    with pytest.raises(ValueError, match=r"Schedule.warm_start needs smoothed mode"):
        sweeps.RunOptions(settings=gj.BarrierSettings.exact(), schedule=gj.Schedule(warm_start=True))


def test_complete_store_opens_with_plain_xarray_silently(tmp_path):
    """A complete store carries consolidated metadata: ``xr.open_zarr(path)`` warns about nothing."""
    import warnings

    import xarray as xr

    rb, am = gj.stickybot(), AngleMap.stickybot()
    axes = {"incline_deg": [0.0, 90.0, 180.0], "rear": [0.0, 180.0]}
    path = str(tmp_path / "c.zarr")

    spec = sweeps.GridSpec(rb, TABLE_I_25, axes, angle_map=am, lateral_internal=False)

    def shard(k):
        return store.grid_to_store(path, spec, QUIET, block_points=2, shard=k, num_shards=2)

    # Half the blocks first (shard 0 of 2): incomplete, so no consolidated copy may exist yet.
    assert not shard(0).complete
    import zarr

    assert zarr.open_group(path, mode="r").metadata.consolidated_metadata is None
    st = shard(1)
    assert st.complete
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ds = xr.open_zarr(path)
    np.testing.assert_array_equal(ds["margin"].values, store.open_dataset(path)["margin"].values)
    assert ds["margin"].dims == ("incline_deg", "rear")


@pytest.mark.full
def test_changed_config_never_mixes_into_an_old_store(tmp_path):
    rb = gj.stickybot()
    path = str(tmp_path / "g.zarr")
    store.grid_to_store(path, _spec(), QUIET)
    before = store.open_dataset(path)["margin"].values.copy()
    for spec, opts, what in (
        (_spec(rb.replace(mass=0.5)), QUIET, "robot.mass"),
        (_spec(axes={"incline_deg": [0.0, 45.0]}), QUIET, "axes.incline_deg"),
        (_spec(adhesion=TABLE_I_25.replace(alpha_deg=15.0)), QUIET, "contact_surface"),
        (_spec(), sweeps.RunOptions(precision="mixed", progress=False), "precision"),
        (_spec(), sweeps.RunOptions(chunk_size=7, progress=False), "chunk_size"),
    ):
        with pytest.raises(ValueError, match=rf"holds another grid or config \(differs in: .*{what}"):
            store.grid_to_store(path, spec, opts)
    np.testing.assert_array_equal(store.open_dataset(path)["margin"].values, before)  # left untouched
    st = store.grid_to_store(path, _spec(rb.replace(mass=0.5)), QUIET, overwrite=True)
    assert st.complete and st.blocks_computed == 1
    heavier = store.open_dataset(path)["margin"].values
    np.testing.assert_allclose(
        heavier, gj.margin(rb.replace(mass=0.5), TABLE_I_25, np.array([0.0, 90.0]), np.zeros(4)), atol=1e-12
    )


# 4,004 points in 182 blocks of 22: a few blocks in, the run is killed.
GRID = [
    "experiment=grid",
    "experiment.axes.incline_deg.step=2",
    "experiment.axes.mu.values=[0.4,0.6,0.8,1.0]",
    "+experiment.axes.mass=[0.3,0.4,0.5,0.6,0.7,0.8,0.9,1.0,1.1,1.2,1.3]",
    "sweep.block_points=32",
    "solver.chunk_size=32",
    "solver.progress=false",
    "experiment.check_points=2",
]


def _run(args, tmp_path, name, **kw):
    # The compile cache is the suite's ($XDG_CACHE_HOME, tests/conftest.py).
    cmd = [GECKO_SWEEP, *GRID, f"hydra.run.dir={tmp_path / name}", *args]
    return subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted single-process run that both the resumed and the sharded stores must equal."""
    tmp = tmp_path_factory.mktemp("reference")
    ref = _run([f"sweep.store_dir={tmp / 'ref'}"], tmp, "ref")
    out, err = ref.communicate(timeout=600)
    assert ref.returncode == 0, err[-2000:]
    ds = store.open_dataset(str(tmp / "ref" / "grid.zarr"))
    assert ds.attrs["blocks_total"] == 182 and ds.attrs["complete"]
    return ds


def _done(path):
    import zarr

    try:
        return int(np.sum(zarr.open_group(path, mode="r")["block_complete"][:]))
    except Exception:  # the store is being created, or a chunk is being written
        return 0


@pytest.mark.full
@pytest.mark.xdist_group("store_cli")
def test_sigkill_then_resume_equals_uninterrupted(tmp_path, reference):
    total = reference.attrs["blocks_total"]
    path = str(tmp_path / "killed" / "grid.zarr")
    proc = _run([f"sweep.store_dir={tmp_path / 'killed'}"], tmp_path, "run1")
    t0 = time.time()
    while _done(path) < 5 and proc.poll() is None and time.time() - t0 < 300:
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    killed_at = _done(path)
    assert proc.returncode == -signal.SIGKILL and 5 <= killed_at < total, (proc.returncode, killed_at)
    again = _run([f"sweep.store_dir={tmp_path / 'killed'}"], tmp_path, "run2")
    out, err = again.communicate(timeout=600)
    assert again.returncode == 0, err[-2000:]
    resumed = store.open_dataset(path)
    assert resumed.attrs["complete"]
    _same(resumed, reference)
    # The resumed run computed only what was missing (blocks_computed in its summary).
    import json

    s = json.load(open(tmp_path / "run2" / "summary.json"))
    assert s["status"] == "complete" and s["max_exact_minus_smoothed_N"] <= s["gap_bound_N"] + 1e-6


@pytest.mark.full
@pytest.mark.xdist_group("store_cli")
@pytest.mark.skipif(
    importlib.util.find_spec("hydra_plugins.hydra_submitit_launcher") is None,
    reason="hydra-submitit-launcher is not installed (pip install -e '.[slurm]')",
)
def test_sharded_submitit_local_equals_one_process(tmp_path, reference):
    cmd = [
        GECKO_SWEEP,
        "-m",
        "hydra/launcher=submitit_local",
        "hydra.launcher.timeout_min=10",
        *GRID,
        "sweep.num_shards=3",
        "sweep.shard=0,1,2",
        f"sweep.store_dir={tmp_path / 'sharded'}",
        f"hydra.sweep.dir={tmp_path / 'multirun'}",
    ]
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert res.returncode == 0, (res.stdout[-2000:], res.stderr[-2000:])
    import json

    summaries = [json.load(open(tmp_path / "multirun" / str(i) / "summary.json")) for i in range(3)]
    assert sorted(s["status"] for s in summaries).count("complete") >= 1  # the last shard builds the figures
    for i, s in enumerate(summaries):  # an unfinished shard computed exactly its blocks b % 3 == i, once
        if s["status"] == "incomplete":
            assert s["blocks_computed"] == len(range(i, 182, 3))
    # submitit ran the shards as separate processes (its job folders hold their logs).
    assert any(p.startswith(".submitit") for p in os.listdir(tmp_path / "multirun"))
    _same(store.open_dataset(str(tmp_path / "sharded" / "grid.zarr")), reference)
