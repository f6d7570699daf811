# Root config. `python experiments/train.py` runs the whole pipeline (stage=pipeline) on these defaults.
defaults:
  - config_schema
  - env: train          # a YAML of configs/env/: the scenario a single script (evaluate, record) runs in
  - controller: contact_aware   # contact_aware | ppoc_cpg | vanilla_ppo
  - algo: fictitious_play
  - budget: paper       # smoke (tests, minutes) | paper (the committed results)
  - collector: local    # local (torchrl Collector) | ray (RayCollector over collector.workers Ray actors)
  - logger: csv         # csv | tensorboard | wandb | none: where the training scalars stream (torchrl loggers)
  - grid: default       # default | smoke: the worlds experiments/robustness.py maps (configs/grid/)
  - _self_

seed: 0
stage: pipeline         # pipeline | evaluate | a registered stage: pretrain, vanilla, fictitious_play, single_player,
                        # single_player_damped, train (controller=NAME alone, into train_NAME/)
scenarios:              # the scenario (a YAML of configs/env/) each role of the pipeline runs in
  free: free            # pretrain, vanilla
  train: train          # fictitious_play, single_player(_damped), train
  test: test            # evaluate
run_dir: null           # null: Hydra's output directory (outputs/DATE/TIME, or multirun/... per job)
device: cpu

hydra:
  job:
    chdir: false
  sweeper:
    params:
      # A sweep job's MuJoCo threads follow its launcher's CPUs when the launcher has them (submitit_slurm /
      # submitit_local: hydra.launcher.cpus_per_task); otherwise env.num_threads keeps its value.
      env.num_threads: ${oc.select:hydra.launcher.cpus_per_task,${env.num_threads}}
