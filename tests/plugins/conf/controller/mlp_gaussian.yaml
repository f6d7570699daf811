# A plugin controller: the module named by _target_ returns its ControllerSpec (tests/plugins/mlp_gaussian.py).
defaults:
  - controller_schema
  - _self_

name: mlp_gaussian
_target_: mlp_gaussian.spec
params:
  hidden: 32
