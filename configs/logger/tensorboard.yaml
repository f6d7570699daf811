# The training scalars through torchrl's TensorboardLogger into <stage>/logs/ (pip install tensorboard;
# view with `tensorboard --logdir <run_dir>`).
defaults:
  - logger_schema
  - _self_

name: tensorboard
