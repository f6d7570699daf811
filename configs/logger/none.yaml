# No logger: the training scalars stay in curves.csv, curves.png, curves.rrd and the checkpoint's history.
defaults:
  - logger_schema
  - _self_

name: none
