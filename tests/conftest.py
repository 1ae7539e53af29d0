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


# The full tier (python -m pytest -m full): every experiment end to end, the fuzzes, the
# second-adjoint and loop-equivalence checks that compile many structures, the subprocess
# tests (CLI, multirun, sharding, SIGKILL, wheel) and the tutorial. The default tier keeps,
# per module, its tests against its reference (HiGHS, finite differences, jaxopt for the QP,
# numpy, the paper's numbers) that compile few structures: within 4 minutes on 2 cores cold.
FULL_TIER = (
    # fuzzes against HiGHS (2,000 cases; non-coplanar scenes)
    "test_solver.py::test_fuzz_cases_cover_the_distribution",
    "test_solver.py::test_fuzz_float64_smoothed",
    "test_solver.py::test_fuzz_float32_smoothed",
    "test_solver.py::test_hard_fuzz_against_highs_in_every_precision",
    "test_simplex.py::test_fuzz_against_tight_highs",
    # mixed precision under jit/grad and through the sweeps (the default tier checks it eagerly)
    "test_solver.py::test_mixed_under_jit_and_grad",
    "test_sweeps.py::test_mixed_precision_sweep_equals_the_solver",
    "test_terrain.py::test_fuzz_noncoplanar",
    # experiments end to end (the default tier runs fig10's and composes every config)
    "test_claims.py::test_tail_study_outputs_and_claims",
    "test_claims.py::test_preload_outputs_and_optimum",
    "test_design.py::test_design_experiment_writes_documented_outputs",
    "test_design.py::test_small_study_end_to_end_improves_exact_worst_case",
    "test_grids.py::test_experiments_run_for_other_robots",
    "test_terrain.py::test_terrain_experiments_write_documented_cases",
    "test_sweeps.py::test_fig8_outputs_and_paper_value",
    "test_sweeps.py::test_fig11_outputs_and_checks",
    "test_limit_surface.py::test_polyhedral_foot_in_margin_agrees_with_lp",
    # subprocesses: the CLI, multirun, shards, SIGKILL and resume
    "test_sweeps.py::test_gecko_sweep_cli_end_to_end",
    "test_sweeps.py::test_multirun_and_comparison_plot",
    "test_sweeps.py::test_two_device_sharded_sweep_equals_one_device",
    "test_store.py::test_sigkill",
    "test_store.py::test_sharded",
    # gradients: the second adjoint (jaxopt) and the loops (the default tier keeps central
    # differences on random geometry and the barrier QP's jaxopt check)
    "test_gradients.py::test_grad_matches_jaxopt_adjoint",
    "test_gradients.py::test_grad_matches_central_differences[",
    "test_gradients.py::test_grad_of_batch_sum_equals_sum_of_grads",
    "test_gradients.py::test_vmap_grad_equals_loop_of_grad",
    "test_gradients.py::test_grad_converges_to_lp_dual_sensitivity",
    "test_gradients.py::test_exact_mode_gradient_is_the_lp_dual_sensitivity",
    "test_gradients.py::test_gradient_of_flagged_point_is_zero_not_nan",
    # solver: loops, chunking and settings (the default tier keeps HiGHS, exact mode, the paper)
    "test_solver.py::test_vmap_and_jit_equal_loop",
    "test_solver.py::test_chunked_equals_unchunked",
    "test_solver.py::test_pool_refill_equals_the_chunk_by_chunk_solve[exact]",
    "test_solver.py::test_pool_refill_equals_the_chunk_by_chunk_solve[hard rows]",
    "test_solver.py::test_pool_refill_equals_the_chunk_by_chunk_solve[per-point basis]",
    "test_solver.py::test_pool_refill_equals_the_chunk_by_chunk_solve[groups]",
    "test_solver.py::test_pool_refill_gradient_equals_the_chunk_by_chunk_gradient",
    "test_solver.py::test_free_force_directions_solve_to_highs",
    "test_solver.py::test_bracket_holds_before_convergence",
    "test_solver.py::test_warm_start_solves_the_same_barrier_point_in_fewer_iterations",
    "test_solver.py::test_warm_start_gradient_equals_the_cold_one",
    "test_grids.py::test_warm_started_grid_equals_the_cold_one",
    "test_solver.py::test_fast_settings_trade_accuracy_for_iterations",
    "test_solver.py::test_too_few_iterations_is_flagged_not_returned_silently",
    "test_solver.py::test_vmap_over_robots_equals_loop",
    "test_solver.py::test_broadcasting_and_solution_shapes",
    # scenes, demand, gait, grids: many-structure checks
    "test_scene.py::test_robot_path_equals_hand_built_scene_and_lp_scene",
    "test_scene.py::test_gravity_from_rpy_is_the_incline_for_roll",
    "test_scene.py::test_gradients_wrt_normals_and_gravity_match_finite_differences",
    "test_scene.py::test_rotating_scene_and_gravity_together_leaves_margin",
    "test_scene.py::test_batched_scenes_equal_one_by_one",
    "test_scene.py::test_scene_file_round_trip",
    "test_demand.py::test_front_adhesion_against_highs_and_gradient",
    "test_demand.py::test_support_is_looser_than_row_and_equals_no_tail_where_the_tail_is_idle",
    "test_demand.py::test_tail_formulations_against_highs[support]",
    "test_demand.py::test_preload_gradient_matches_finite_differences",
    "test_solver.py::test_per_point_convergence_freezes_finished_points",
    # two large structures' programs on both paths (~10-20 s of compilation each)
    "test_solver.py::test_a_structure_past_unroll_max_against_highs_on_both_paths",
    "test_sweeps.py::test_fig9_paper_value",
    "test_gait.py::test_least_effort_gradients_match_finite_differences",
    "test_gait.py::test_trot_conditions_and_equilibrium",
    # a random robot's step: a structure of its own (the default keeps the trot against HiGHS)
    "test_gait.py::test_random_cases_against_highs_and_trust_constr",
    "test_grids.py::test_grid_equals_direct_margin_calls",
    "test_grids.py::test_geometry_axes_equal_per_robot_loops",
    "test_grids.py::test_flat_ground_law_and_highs[hexapod]",
    # regions: the experiments end to end, pypoman's polygon, the flat-ground law, the gradients
    "test_regions.py::test_region_experiments_write_documented_files",
    "test_regions.py::test_static_equilibrium_polygon_equals_pypoman",
    "test_regions.py::test_flat_ground_region_contains_the_support_polygon",
    "test_regions.py::test_capacity_gradients_match_finite_differences",
    "test_regions.py::test_batched_regions_equal_one_by_one",
    "test_regions.py::test_region_area_gradient_wrt_angles_alpha_and_mass",
    "test_regions.py::test_region_area_gradient_matches_finite_differences",
    "test_regions.py::test_inner_vertices_resolved_hold_the_floor",
    # the default tier keeps test_store_equals_in_memory_grid_and_labels and the corner and
    # mixed-model scenes against HiGHS; these two are the slowest of the same kind (~30 s each)
    "test_store.py::test_changed_config_never_mixes_into_an_old_store",
    "test_scene.py::test_hexapod_fore_aft_scene_matches_lp",
    # legs: the experiments end to end, today's margin (another structure), HiGHS' dual and the sizing LP
    "test_legs.py::test_actuation_experiments_write_documented_files",
    "test_legs.py::test_huge_torque_limits_give_todays_margin",
    "test_legs.py::test_smoothed_margin_with_torque_rows_within_its_gap_of_highs",
    "test_legs.py::test_torque_rows_on_a_terrain_scene_against_highs",
    "test_legs.py::test_gradients_wrt_posture_links_and_limits_match_finite_differences",
    "test_legs.py::test_exact_tau_gradient_is_highs_dual",
    "test_legs.py::test_motor_sizing_lp_is_the_least_budget",
)


# tryfirst: the markers must be on the items before the mark plugin's -m deselection runs.
@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    full = pytest.mark.full
    for item in items:
        # The 10^4-case fuzz stays in its own tier (-m slow), out of both.
        if any(key in item.nodeid for key in FULL_TIER) and item.get_closest_marker("slow") is None:
            item.add_marker(full)

    def rank(item):
        hits = [i for i, key in enumerate(_LONG_FIRST) if key in item.nodeid]
        return hits[0] if hits else len(_LONG_FIRST)

    items.sort(key=rank)  # stable: the rest keep their order
