import os
import sys

import jax

# The library never flips global switches; tests opt in to float64 here.
jax.config.update("jax_enable_x64", True)
sys.path.insert(0, os.path.dirname(__file__))


# The longest tests first, so that two workers finish together instead of one
# starting a 3-minute fuzz near the end (measured durations, 2 cores).
_LONG_FIRST = (
    "test_solver.py::test_fuzz_float64_smoothed",
    "test_solver.py::test_fuzz_float32_smoothed",
    "test_design.py::test_design_experiment_writes_documented_outputs",
    "test_gait.py::",
    "test_sweeps.py::test_fig11_outputs_and_checks",
    "test_gradients.py::test_grad_matches_jaxopt_adjoint",
    "test_design.py::test_small_study_end_to_end_improves_exact_worst_case",
)


def pytest_collection_modifyitems(config, items):
    def rank(item):
        hits = [i for i, key in enumerate(_LONG_FIRST) if key in item.nodeid]
        return hits[0] if hits else len(_LONG_FIRST)

    items.sort(key=rank)  # stable: the rest keep their order
