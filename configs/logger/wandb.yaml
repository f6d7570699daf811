# The training scalars through torchrl's WandbLogger (pip install wandb, then `wandb login`, or WANDB_MODE=offline):
# one W&B run per stage, named after the stage, grouped by the run directory's name; local files under <stage>/logs/.
defaults:
  - logger_schema
  - _self_

name: wandb
project: snakerl
