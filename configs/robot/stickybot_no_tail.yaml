defaults:
  - stickybot
  - _self_
tail_position: null
