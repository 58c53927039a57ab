# The paper's benchmark (Yokoyama et al. 2021, Sec. IV-V), for GPU clusters; not run here.
#
#   Table I   PointNav success, training scenes 1..72 x training pedestrians 0..18 (evaluated with 0)
#   Table II  SocialNav success, training scenes 1..72 x training pedestrians 3..18 (evaluated with 3)
#   Fig. 4    the augmentation study at 8 training scenes: Crop, Cutout, Crop+Cutout, each with and
#             without Dyn (6 pedestrians), for PointNav and SocialNav
#   Table III the augmentation study's PointNav agents on InteractiveNav in the CAD-like scenes
#             (procgen-cad) on the iGibson-like robot (sim dynamic; iGibson's role): success, SPL,
#             effort efficiency, INS; Finding 5 compares the transfer drop from val2
# Every trial: 3 seeds, the paper preset (ResNet-18 + 2-layer LSTM 512, 128x128 depth, DD-PPO), 500M
# steps, the checkpoint selected on val1 (497 episodes) and reported on val2 (497 episodes).
# 225 trials, one GPU each (8 envs, DD-PPO's per-GPU count). A trial on one GPU takes days; a Ray cluster
# runs many at once (README "Sweeps"). Speeds unknown here, so --dry-run prints no cost estimate:
# measure one trial and fill in `estimate`.
#
#   ray start --head                       # on the head node; `ray start --address HEAD:6379` on the others
#   policies sweep sweeps/paper.yaml --out /shared/sweeps/paper --executor ray --address auto
#   policies report /shared/sweeps/paper
name: paper
description: >
  The paper's full grid and protocol: Tables I-II (7 scene counts x 5 / 4 pedestrian counts), Fig. 4
  (Dyn x Crop x Cutout at 8 scenes) and Table III (transfer to CAD-like scenes, InteractiveNav), 3 seeds.
fixed:
  scenes: procgen-scan
  preset: paper
  steps: 500000000
  envs: 8
  workers: 8
  checkpoint_every: 500   # updates of 8 x 128 steps: 512k steps, ~1000 checkpoints per trial
  device: cuda
  data_dir: runs/data
resources: {cpus: 10, gpus: 1}
protocol:
  candidates: 10
  val1_episodes: 497
  val2_episodes: 497
  eval_workers: 8
  evaluations:
    socialnav: {task: socialnav, pedestrians: 3}
    # Table III / Finding 5, the sim-to-sim transfer: the Habitat-like (kinematic) agents on the iGibson-like
    # LoCoBot (sim dynamic: wheel motors, the challenge camera and objects) in the CAD-like scenes
    transfer-pointnav: {task: pointnav, scenes: procgen-cad, split: test, episodes: 497, sim: dynamic}
    transfer-interactivenav: {task: interactivenav, scenes: procgen-cad, split: test, episodes: 497, sim: dynamic}
    # the same episodes in the training's kinematic simulator: the report splits each drop into the
    # scene-style gap (val2 -> these) and the simulator gap (these -> the dynamic ones), which iGibson's
    # transfer cannot separate; Finding 5 itself reads only the dynamic ones (as the paper compares)
    transfer-pointnav-kinematic: {task: pointnav, scenes: procgen-cad, split: test, episodes: 497}
    transfer-interactivenav-kinematic: {task: interactivenav, scenes: procgen-cad, split: test, episodes: 497}
    train: {scenes: trial, split: train, episodes: 497}
grids:
  - name: table-1
    task: [pointnav]
    num_train_scenes: [1, 2, 4, 8, 16, 32, 72]
    pedestrians: [0, 3, 6, 12, 18]
    augment: [none]
    seed: [0, 1, 2]
    evaluations: [socialnav, train]
  - name: table-2
    task: [socialnav]
    num_train_scenes: [1, 2, 4, 8, 16, 32, 72]
    pedestrians: [3, 6, 12, 18]
    augment: [none]
    seed: [0, 1, 2]
    evaluations: [train]
  - name: fig-4-pointnav   # and Table III (transfer)
    task: [pointnav]
    num_train_scenes: [8]
    pedestrians: [0, 6]
    augment: [none, crop, cutout, crop+cutout]
    seed: [0, 1, 2]
    evaluations:
      - socialnav
      - transfer-pointnav
      - transfer-interactivenav
      - transfer-pointnav-kinematic
      - transfer-interactivenav-kinematic
      - train
  - name: fig-4-socialnav
    task: [socialnav]
    num_train_scenes: [8]
    pedestrians: [3, 6]
    augment: [none, crop, cutout, crop+cutout]
    seed: [0, 1, 2]
    evaluations: [train]
