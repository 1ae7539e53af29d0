"""The package as a user installs it: a built wheel in a fresh venv, run from an empty directory.

Reference: the wheel's own RECORD (what it installs) and the experiment's documented outputs.
Full tier (``-m full``): it builds a wheel (an isolated build env from the package index).
"""

import csv
import json
import os
import site
import subprocess
import sys
import sysconfig
import zipfile

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# One worker for the module: its wheel fixture is per module, so tests spread over two
# workers built two wheels at once in the checkout's one build/ folder (a CI run failed
# on "File exists: build/bdist.linux-x86_64/wheel/gecko_jax-0.2.0.dist-info").
pytestmark = [pytest.mark.full, pytest.mark.xdist_group("wheel")]


def _run(cmd, **kw):
    res = subprocess.run(cmd, capture_output=True, text=True, **kw)
    assert res.returncode == 0, f"{cmd} failed:\n{res.stdout[-3000:]}\n{res.stderr[-3000:]}"
    return res


@pytest.fixture(scope="module")
def wheel_venv(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("wheel")
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp / "dist"), ROOT])
    (whl,) = (tmp / "dist").glob("gecko_jax-*.whl")
    venv = tmp / "venv"
    _run([sys.executable, "-m", "venv", str(venv)])
    py = str(venv / "bin" / "python")
    # The dependencies come from this interpreter's site-packages as plain path entries: a .pth
    # line adds a directory without running that directory's own .pth files, so an editable
    # install of this checkout there stays invisible and the venv sees only the wheel.
    purelib = _run([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"]).stdout.strip()
    deps = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"], *site.getsitepackages()}
    with open(os.path.join(purelib, "zz_gecko_test_deps.pth"), "w") as fh:
        fh.write("\n".join(sorted(deps)) + "\n")
    _run([py, "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(whl)])
    return whl, venv


def test_wheel_installs_only_its_own_namespace(wheel_venv):
    whl, _ = wheel_venv
    with zipfile.ZipFile(whl) as zf:
        names = zf.namelist()
    top = {n.split("/")[0] for n in names}
    assert all(t.startswith("gecko") for t in top), top
    # configs ship as package data, one per experiment in the checkout
    experiments = sorted(f for f in os.listdir(os.path.join(ROOT, "configs", "experiment")) if f.endswith(".yaml"))
    shipped = sorted(os.path.basename(n) for n in names if n.startswith("gecko_sweeps/configs/experiment/"))
    assert shipped == experiments
    assert "gecko_jax/py.typed" in names and "gecko_sweeps/configs/config.yaml" in names
    assert {"gecko_sweeps/configs/robot/stickybot_legs.urdf", "gecko_sweeps/configs/robot/hexapod_legs.urdf"} <= set(
        names
    )


def test_wheel_runs_an_experiment_from_an_empty_directory(wheel_venv, tmp_path):
    _, venv = wheel_venv
    work = tmp_path / "empty"
    work.mkdir()
    env = dict(os.environ, PYTHONPATH="")
    py = str(venv / "bin" / "python")
    where = _run(
        [py, "-c", "import gecko_jax, gecko_sweeps.configs as c; print(gecko_jax.__file__); print(c.__file__)"],
        cwd=work,
        env=env,
    ).stdout.split()
    assert all(str(venv) in w for w in where), where
    for cmd in ("gecko-reproduce", "gecko-compare", "gecko-view"):  # the other entry points import and parse
        assert "usage" in _run([str(venv / "bin" / cmd), "--help"], cwd=work, env=env).stdout
    # The view's subpackage ships: gecko-view reads a data file (no server: --list).
    listed = _run(
        [str(venv / "bin" / "gecko-view"), os.path.join(ROOT, "figures", "region.json"), "--list"], cwd=work, env=env
    ).stdout
    assert "stickybot_90" in listed
    # A user's own config dir joins the search path beside the packaged configs.
    user = tmp_path / "my_configs" / "robot"
    user.mkdir(parents=True)
    (user / "my_climber.yaml").write_text(
        (open(os.path.join(ROOT, "configs", "robot", "tripod.yaml")).read()).replace("name: tripod", "name: my_climber")
    )
    job = _run(
        [
            str(venv / "bin" / "gecko-sweep"),
            "--config-dir",
            str(tmp_path / "my_configs"),
            "robot=my_climber",
            "experiment=fig10",
            "--cfg",
            "job",
        ],
        cwd=work,
        env=env,
    ).stdout
    assert "name: my_climber" in job and "name: fig10" in job
    out = work / "out"
    # A coarse Fig. 10 (10 deg steps): the experiment end to end, its CSV and summary.
    _run(
        [
            str(venv / "bin" / "gecko-sweep"),
            "experiment=fig10",
            "experiment.axes.incline_deg.step=10",
            f"hydra.run.dir={out}",
        ],
        cwd=work,
        env=env,
    )
    with open(out / "fig10.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 19
    # The paper's Fig. 10 claims (reversed wins level, aligned wins on the wall, ...) hold on this grid too.
    summary = json.loads((out / "summary.json").read_text())
    assert summary["claims"] and all(summary["claims"].values()), summary["claims"]
