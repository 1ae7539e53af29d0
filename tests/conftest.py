import getpass
import os
import sys
import tempfile

import pytest

# One persistent compilation cache for the whole run: both xdist workers and every
# entry point the tests start as a subprocess (gecko-sweep reads $XDG_CACHE_HOME) reuse
# each other's compilations instead of compiling the same solver again. Never the user's cache.
_CACHE = os.path.join(tempfile.gettempdir(), f"gecko-jax-tests-{getpass.getuser()}")
os.environ["XDG_CACHE_HOME"] = _CACHE

import jax  # noqa: E402

# The library never flips global switches; tests opt in to float64 here.
jax.config.update("jax_enable_x64", True)
jax.config.update("jax_compilation_cache_dir", os.path.join(_CACHE, "gecko_jax", "jax"))
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.1)

# Every XLA CPU executable maps ~700 memory regions (measured: margin + gradient of one robot
# structure add ~1,500 to /proc/self/maps); a worker that compiles ~40 structures passes Linux's
# default vm.max_map_count (65,530) and dies with SIGSEGV inside XLA. .ci/run raises the limit.
try:
    with open("/proc/sys/vm/max_map_count") as _fh:
        if int(_fh.read()) < 262144:
            import warnings

            warnings.warn(
                "vm.max_map_count < 262144: long test workers may crash inside XLA "
                "(sysctl -w vm.max_map_count=262144, as .ci/run does)",
                stacklevel=1,
            )
except OSError:
    pass
sys.path.insert(0, os.path.dirname(__file__))


# The longest tests first, so that two workers finish together instead of one
# starting a 3-minute fuzz near the end (measured durations, 2 cores).
_LONG_FIRST = (
    "test_solver.py::test_fuzz_float64_smoothed",
    "test_solver.py::test_fuzz_float32_smoothed",
    "test_solver.py::test_hard_fuzz_against_highs_in_every_precision",
    "test_terrain.py::test_fuzz_noncoplanar_scenes_float64",
    "test_terrain.py::test_terrain_experiments_write_documented_cases",
    "test_regions.py::test_region_experiments_write_documented_files",
    "test_legs.py::test_actuation_experiments_write_documented_files",
    "test_claims.py::test_tail_study_outputs_and_claims",
    "test_claims.py::test_preload_outputs_and_optimum",
    "test_design.py::test_design_experiment_writes_documented_outputs",
    "test_gait.py::",
    "test_sweeps.py::test_fig11_outputs_and_checks",
    "test_gradients.py::test_grad_matches_jaxopt_adjoint",
    "test_design.py::test_small_study_end_to_end_improves_exact_worst_case",
    "test_store.py::test_sigkill",
    "test_store.py::test_sharded",
)


# The tiers are markers on the tests themselves (registered in pyproject.toml): ``full`` on
# each full-tier test, its module (``pytestmark``) or its parametrization (``pytest.param(...,
# marks=pytest.mark.full)``); ``slow`` for the 10^4-case fuzz. The full tier
# (python -m pytest -m full): every experiment end to end, the fuzzes, the second-adjoint and
# loop-equivalence checks that compile many structures, the subprocess tests (CLI, multirun,
# sharding, SIGKILL, wheel) and the tutorial. The default tier keeps, per module, its tests
# against its reference (HiGHS, finite differences, jaxopt for the QP, numpy, the paper's
# numbers) that compile few structures: within 4 minutes on 2 cores cold.
def pytest_collection_modifyitems(config, items):
    # The slow tier stays out of both others: a test marked both would run in -m full.
    both = [item.nodeid for item in items if item.get_closest_marker("slow") and item.get_closest_marker("full")]
    if both:
        raise pytest.UsageError(f"marked both slow and full (slow is a tier of its own): {both}")

    def rank(item):
        hits = [i for i, key in enumerate(_LONG_FIRST) if key in item.nodeid]
        return hits[0] if hits else len(_LONG_FIRST)

    items.sort(key=rank)  # stable: the rest keep their order
