"""``gecko-sweep``: run one experiment, e.g. ``gecko-sweep experiment=fig10 adhesion.alpha_deg=15``.

Multirun: ``gecko-sweep -m experiment=fig10 adhesion.alpha_deg=15,20,25``
(add ``hydra/launcher=joblib`` for local parallel runs). Outputs land in
Hydra's run directory.
"""

import json
import os

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from gecko_jax.devices import use_host_devices

# One host device per core, before anything starts JAX (the config schema's
# range checks do, on import); solver.devices picks how many a sweep uses.
use_host_devices(strict=False)

from .run import run_experiment  # noqa: E402
from .schema import validate  # noqa: E402


# An absolute path: as a console script, Hydra would read a relative path as a Python package.
CONFIG_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "configs")


@hydra.main(version_base="1.3", config_path=CONFIG_DIR, config_name="config")
def main(cfg: DictConfig) -> None:
    conf = validate(cfg)
    summary = run_experiment(conf, HydraConfig.get().runtime.output_dir)
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
