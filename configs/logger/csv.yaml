# The training scalars (one row per batch) through torchrl's CSVLogger: one file per scalar,
# <stage>/logs/scalars/<name>.csv, lines "env steps,value" (the default; no package beyond torchrl).
defaults:
  - logger_schema
  - _self_

name: csv
