"""``gecko-sweep``: run one experiment, e.g. ``gecko-sweep experiment=fig10 adhesion.alpha_deg=15``.

Multirun: ``gecko-sweep -m experiment=fig10 adhesion.alpha_deg=15,20,25``
(add ``hydra/launcher=joblib`` for local parallel runs). Outputs land in
Hydra's run directory.
"""

import json

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from .run import run_experiment
from .schema import validate


@hydra.main(version_base="1.3", config_path="../configs", config_name="config")
def main(cfg: DictConfig) -> None:
    conf = validate(cfg)
    summary = run_experiment(conf, HydraConfig.get().runtime.output_dir)
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
