defaults:
  - stickybot
  - _self_
name: stickybot_no_tail
tail_position: null
