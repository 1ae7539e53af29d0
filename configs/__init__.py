"""gecko_sweeps.configs: the Hydra configs as package data (``pkg://gecko_sweeps.configs``)."""
