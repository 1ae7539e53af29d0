# Top-level config: `gecko-sweep experiment=fig8` (or fig9, fig10, fig11, grid, support_region, head_down,
# active_tail, passive_ankle, design_overhang, ...); `robot=hexapod` or any file in configs/robot/.
defaults:
  - base_config   # the structured schema (sweeps/schema.py)
  - robot: stickybot
  - adhesion: table1_a25
  - solver: default
  - experiment: fig8
  - _self_

seed: 0
# Where outputs go besides Hydra's run directory (gecko-reproduce sets figures/).
out_dir: null

hydra:
  job:
    chdir: false
