"""``gecko-sweep``: run one experiment, e.g. ``gecko-sweep experiment=fig10 adhesion.alpha_deg=15``.

Multirun: ``gecko-sweep -m experiment=fig10 adhesion.alpha_deg=15,20,25``
(add ``hydra/launcher=joblib`` for local parallel runs). Outputs land in
Hydra's run directory; a grid's labeled result in ``<store dir>/<name>.zarr``
(``sweep.store_dir``, else ``out_dir``, else, for shards, the multirun's sweep dir, else the run dir).

One grid over many jobs: ``gecko-sweep -m hydra/launcher=submitit_slurm experiment=grid
sweep.num_shards=16 'sweep.shard=range(0,16)' sweep.store_dir=/shared/stores``.
"""

import json
import os

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from gecko_jax.workflows.devices import use_host_devices

# One host device per core, before anything starts JAX (the config schema's
# range checks do, on import); solver.devices picks how many a sweep uses.
use_host_devices(strict=False)

from hydra.types import RunMode  # noqa: E402

from .common import enable_compile_cache  # noqa: E402
from .run import run_experiment  # noqa: E402
from .schema import validate  # noqa: E402

# The configs ship as package data: the same path in a checkout (editable install) and a wheel.
# A user's own config dir joins the search path: --config-dir DIR, or hydra.searchpath=[file://DIR].
CONFIG_MODULE = "gecko_sweeps.configs"


@hydra.main(version_base="1.3", config_path="pkg://" + CONFIG_MODULE, config_name="config")
def main(cfg: DictConfig) -> None:
    conf = validate(cfg)
    enable_compile_cache(conf)
    hc = HydraConfig.get()
    # The shards of one grid in a multirun meet in the sweep dir's store; other multirun
    # jobs (other configs) each keep theirs in their own run dir.
    sharded = hc.mode == RunMode.MULTIRUN and conf.sweep.num_shards > 1
    store_dir = os.path.abspath(hc.sweep.dir) if sharded else None
    summary = run_experiment(conf, hc.runtime.output_dir, store_dir=store_dir)
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
