# Interior-point solve (gecko_jax.BarrierSettings). t_final null: 2e4 (float64) / 5e3 (float32); .inf: exact LP.
dtype: float64
t_final: null
max_iter: null  # null: 40 (float64) / 80 (float32)
chunk_size: 2048  # points per solver call (a progress-bar step)
loop_chunk: null  # points per interior-point while_loop; null: cache-sized (gecko_jax.solve.chunk_points)
devices: null   # null: all jax.devices() (the entry points start one host device per core)
progress: true
precision: null  # mixed: float32, then float64 at the points float32 flags (returns float64)
warm_start: false  # true: each point from its predecessor on the last grid axis (smoothed only; pays on fine 2-D maps)
refill: false  # true: one pool of slots per call, a stopped point's slot taking the next (pays past ~10^6 points per run, with a larger chunk_size)
method: interior  # the exact LP's solver: interior or simplex (exact mode, every row a margin row; gecko_jax.BarrierSettings.method)
