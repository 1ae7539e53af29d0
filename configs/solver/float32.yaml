defaults:
  - default
  - _self_
dtype: float32
