"""Host CPU devices: one XLA device per core, so batches can be split across cores.

A jitted batch on XLA's CPU backend uses effectively one core (docs/model.md,
solver notes); split over host devices (``jax.shard_map``, as
:func:`gecko_jax.workflows.sweeps.evaluate` does) it uses all of them. XLA reads the
device count once, when JAX first starts a backend, so this must run before
anything touches ``jax.devices()`` or computes an array:

    import gecko_jax
    gecko_jax.use_host_devices()        # every core; or use_host_devices(4)
    import jax; jax.devices()           # [CpuDevice(id=0), CpuDevice(id=1), ...]

The recipe it applies: ``XLA_FLAGS=--xla_force_host_platform_device_count=<cores>``
in the environment before JAX starts. The entry points (``gecko-sweep``,
``gecko-reproduce``, the benchmark) call it at start.
"""

from __future__ import annotations

import os
import re
import sys

__all__ = ["use_host_devices"]

_FLAG = "--xla_force_host_platform_device_count"


def _backends_started() -> bool:
    if "jax" not in sys.modules:
        return False
    from jax._src import xla_bridge

    return bool(xla_bridge.backends_are_initialized())


def use_host_devices(count: int | None = None, *, strict: bool = True) -> int:
    """Ask XLA for ``count`` host CPU devices; returns the count in force.

    ``count=None``: every core (``os.cpu_count()``), unless ``XLA_FLAGS``
    already names a device count, which is then kept (a user's explicit
    choice). A given ``count`` replaces any count in ``XLA_FLAGS``. If JAX's
    backends have already started with another count the setting would be
    silently ignored: ``strict`` raises ``RuntimeError``, else the count
    already in force is returned.
    """
    flags = os.environ.get("XLA_FLAGS", "")
    named = re.search(rf"{_FLAG}=(\d+)", flags)
    if count is None and named:
        n = int(named.group(1))
    else:
        n = int(os.cpu_count() or 1) if count is None else int(count)
    if n < 1:
        raise ValueError(f"count (host devices) must be >= 1; got {count}")
    if _backends_started():
        import jax

        have = len(jax.devices("cpu"))
        if have != n and strict:
            raise RuntimeError(
                f"use_host_devices({n}): JAX has already started with {have} CPU device(s); "
                f"call it before the first JAX computation (or set XLA_FLAGS={_FLAG}={n} before starting Python)"
            )
        return have
    flags = re.sub(rf"{_FLAG}=\S+", "", flags).strip()
    os.environ["XLA_FLAGS"] = f"{flags} {_FLAG}={n}".strip()
    return n
