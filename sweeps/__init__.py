"""Hydra entry points for gecko_jax sweeps (``gecko-sweep``, ``gecko-reproduce``, ``gecko-compare``)."""
