# Barrier schedule (gecko_jax.BarrierSettings). t_final null: 2e4 (float64) / 5e3 (float32).
dtype: float64
t0: 3.0
t_final: null
stages: 5
newton_steps: 6
polish_steps: 3
chunk_size: 4096
devices: null   # null: all jax.devices()
progress: true
