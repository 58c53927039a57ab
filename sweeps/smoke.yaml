# The smallest real sweep: 2 trials of 256 environment steps on procgen-mini (tiny network, 40x40
# depth, in-process environments), each selected among 2 checkpoints on val1 and evaluated on val2;
# the baseline also on its own training scene and on InteractiveNav in the CAD-like scenes with the
# iGibson-like robot (sim dynamic, the paper's transfer). Under 3 minutes on 2 cores; the tests and CI
# run it:
#   policies sweep sweeps/smoke.yaml --out sweeps/smoke && policies report sweeps/smoke
name: smoke
description: >
  Two PointNav trials (0 and 1 training pedestrians) of a few hundred steps on one procgen-mini
  scene: the whole path (train, select on val1, evaluate on val2, the training scene and the CAD-like
  scenes, report).
fixed:
  scenes: procgen-mini
  preset: cpu
  steps: 256
  envs: 2
  workers: 0
  checkpoint_every: 4
  depth_size: 40
  threads: 1
  data_dir: runs/data
  config:
    train:
      ppo: {num_steps_per_env: 8}
      model: {encoder_width: 8, visual_features: 16, rnn_hidden_dim: 16}
resources: {cpus: 1, gpus: 0}
protocol:
  candidates: 2
  val1_episodes: 2
  val2_episodes: 2
  eval_workers: 0
  evaluations:
    train: {scenes: trial, split: train}
    transfer-interactivenav: {task: interactivenav, scenes: procgen-cad, split: test, sim: dynamic}
estimate:
  train_steps_per_second: 12   # measured on 2 cores shared with other work: 12-45 (tiny network, 40x40 depth)
  evaluation_episodes_per_second: 0.3   # 0.3-0.5 (process start-up dominates)
grids:
  - name: baseline
    task: [pointnav]
    num_train_scenes: [1]
    pedestrians: [0]
    augment: [none]
    seed: [0]
    evaluations: [train, transfer-interactivenav]
  - name: pedestrians
    task: [pointnav]
    num_train_scenes: [1]
    pedestrians: [1]
    augment: [none]
    seed: [0]
    evaluations: []
