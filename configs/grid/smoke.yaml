# A 2 x 2 map for tests: the nominal world and one step away along each axis.
defaults:
  - grid_schema
  - _self_

lag: [0.08, 0.15]
friction: [0.3, 1.0]
