hydra:
  run:
    dir: results/probes/robust_kf375_25_r8_seed0/hydra_fp
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
  launcher:
    _target_: hydra._internal.core_plugins.basic_launcher.BasicLauncher
  sweeper:
    _target_: hydra._internal.core_plugins.basic_sweeper.BasicSweeper
    max_batch_size: null
    params:
      env.num_threads: ${oc.select:hydra.launcher.cpus_per_task,${env.num_threads}}
  help:
    app_name: ${hydra.job.name}
    header: '${hydra.help.app_name} is powered by Hydra.

      '
    footer: 'Powered by Hydra (https://hydra.cc)

      Use --hydra-help to view Hydra specific help

      '
    template: '${hydra.help.header}

      == Configuration groups ==

      Compose your configuration from those groups (group=option)


      $APP_CONFIG_GROUPS


      == Config ==

      Override anything in the config (foo.bar=value)


      $CONFIG


      ${hydra.help.footer}

      '
  hydra_help:
    template: 'Hydra (${hydra.runtime.version})

      See https://hydra.cc for more info.


      == Flags ==

      $FLAGS_HELP


      == Configuration groups ==

      Compose your configuration from those groups (For example, append hydra/job_logging=disabled
      to command line)


      $HYDRA_CONFIG_GROUPS


      Use ''--cfg hydra'' to Show the Hydra config.

      '
    hydra_help: ???
  hydra_logging:
    version: 1
    formatters:
      simple:
        format: '[%(asctime)s][HYDRA] %(message)s'
    handlers:
      console:
        class: logging.StreamHandler
        formatter: simple
        stream: ext://sys.stdout
    root:
      level: INFO
      handlers:
      - console
    loggers:
      logging_example:
        level: DEBUG
    disable_existing_loggers: false
  job_logging:
    version: 1
    formatters:
      simple:
        format: '[%(asctime)s][%(name)s][%(levelname)s] - %(message)s'
    handlers:
      console:
        class: logging.StreamHandler
        formatter: simple
        stream: ext://sys.stdout
      file:
        class: logging.FileHandler
        formatter: simple
        filename: ${hydra.runtime.output_dir}/${hydra.job.name}.log
    root:
      level: INFO
      handlers:
      - console
      - file
    disable_existing_loggers: false
  env: {}
  mode: RUN
  searchpath: []
  callbacks: {}
  output_subdir: .hydra
  overrides:
    hydra:
    - hydra.run.dir=results/probes/robust_kf375_25_r8_seed0/hydra_fp
    - hydra.mode=RUN
    task:
    - stage=fictitious_play
    - seed=0
    - run_dir=results/probes/robust_kf375_25_r8_seed0
    - scenarios.train=train_randomized
    - controller.c1_extra_inputs=[cpg_output]
    - controller.kf_options=[0.375,0.25,1.0]
    - algo.ppo.option_entropy_coef=0.1
    - algo.ppo.deliberation_cost=0
    - algo.fp.max_rounds=8
    - env.num_threads=1
    - resume=force
  job:
    name: train
    chdir: false
    override_dirname: algo.fp.max_rounds=8,algo.ppo.deliberation_cost=0,algo.ppo.option_entropy_coef=0.1,controller.c1_extra_inputs=[cpg_output],controller.kf_options=[0.375,0.25,1.0],env.num_threads=1,resume=force,run_dir=results/probes/robust_kf375_25_r8_seed0,scenarios.train=train_randomized,seed=0,stage=fictitious_play
    id: ???
    num: ???
    config_name: config
    env_set: {}
    env_copy: []
    config:
      override_dirname:
        kv_sep: '='
        item_sep: ','
        exclude_keys: []
  runtime:
    version: 1.3.8
    version_base: '1.3'
    cwd: /work/main
    config_sources:
    - path: hydra.conf
      schema: pkg
      provider: hydra
    - path: /work/frozen3/configs
      schema: file
      provider: main
    - path: ''
      schema: structured
      provider: schema
    output_dir: /work/main/results/probes/robust_kf375_25_r8_seed0/hydra_fp
    choices:
      grid: default
      logger: csv
      collector: local
      budget: paper
      algo: fictitious_play
      controller: contact_aware
      env: train
      hydra/env: default
      hydra/callbacks: null
      hydra/job_logging: default
      hydra/hydra_logging: default
      hydra/hydra_help: default
      hydra/help: default
      hydra/sweeper: basic
      hydra/launcher: basic
      hydra/output: default
  verbose: false
