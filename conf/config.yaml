# Root hydra config of `python -m experiments.run`. Pick groups on the command line:
#   python -m experiments.run experiment=fig17 scale=small
#   python -m experiments.run -m estimator.psi=0.5,0.8,0.95 estimator.n_particles=25,100,400
# The composed config is validated at start (tactile_jax.experiment_from_config): a wrong key or
# value fails with a message naming it. Results go to outputs/<experiment>/<overrides>/, so the
# same command resumes a killed run.
defaults:
  - db: paper45
  - sensor: ground
  - exploration: random
  - estimator: bricppf
  - open_set: default  # before experiment: an experiment file may set experiment.open_set
  # or certified (issue 23): conf/free_space/certified.yaml; before experiment, so that an
  # experiment file may choose it (the underwater figures do)
  - free_space: paper
  - experiment: demo
  - scale: paper       # or small: 2 runs x 3 steps, minutes on a laptop CPU
  - _self_

seed: 0

hydra:
  run:
    dir: outputs/${experiment.name}/${tj_dirname:${hydra.job.override_dirname}}
  sweep:
    dir: multirun/${experiment.name}
    subdir: ${tj_dirname:${hydra.job.override_dirname}}
  job:
    chdir: false
    config:
      override_dirname:
        exclude_keys: [experiment]
  job_logging:
    root:
      level: WARNING     # MJX logs its device at INFO on every model upload
    loggers:
      tactile_jax.run:   # one line per job: run programs compiled (see <job>/run.log)
        level: INFO
  callbacks:
    sweep_check:       # every job of a -m sweep is validated before the first one starts
      _target_: tactile_jax.experiment.SweepCheck
    sweep_table:
      _target_: tactile_jax.experiment.SweepTable
