# The paper's findings at a size 2 CPU cores can run: about 13 hours for the whole spec.
#
# Why this size. The paper's effects live where the baseline overfits (it fits its few training scenes
# far better than unseen ones), so the smallest cell trains on 2 scenes of procgen-scan (Gibson-4+-like)
# and every trial is also evaluated on its own training scenes (`train`) beside val2: the report's
# "Training scenes against unseen scenes" table measures the regime. 16 scenes is Finding 2's "many".
# Finding 5 is the paper's sim-to-sim transfer: kinematic training, InteractiveNav on the CAD-like scenes
# with sim dynamic (the iGibson-like LoCoBot and challenge camera); see the evaluations below.
# Every arm has 3 seeds; all arms are evaluated on the same fixed episodes (paired statistics).
#
# Training recipe: the cpu preset, whose defaults are issue 13's run R (README "Learning recipe": rate
# 1e-3 decaying linearly over the trial's 800k steps, entropy 0.001, the fast log std floored at 0.2, the
# stop box off for the first 200k steps). R was measured at 2.4M steps (val2 0.60-0.66 on 8 scenes); at
# 800k its training success was 0.18-0.43, so the pilot should check that the 2-scene baseline fits its
# training scenes before the full sweep is sized. A sweep folder made before the preset changed refuses
# nothing (the preset's name is the same): rerun into a new folder.
#
# Cost, from the speeds measured on 2 cores (estimate below; `policies sweep sweeps/cpu.yaml --dry-run`
# prints it per arm): training 800k steps at ~650 steps/s = 20.5 min; kinematic evaluation at ~0.93
# episodes/s (2 workers) of 4 candidates x 50 val1 + 100 val2 + 50 train-scene episodes = 350 episodes
# = 6.3 min. The 2-scene arms add InteractiveNav on procgen-cad: 100 episodes with sim dynamic at
# 0.34 x 0.93 = 0.32 episodes/s (the dynamic env's steps/s with the challenge camera; not yet measured
# as episodes/s) = 5.2 min, and the same 100 kinematic = 1.8 min.
#   2-scene arms (6: none, dyn:6, crop, cutout, crop+cutout, dyn:6+crop): 3 x 33.8 min = 1.69 h each
#   16-scene arms (2: none, dyn:6):                                       3 x 26.8 min = 1.34 h each
#   total 24 trials: 12.8 h (+ the one-time generation of 16 + 7 + 7 scan and 8 cad scenes)
#
# Pilot (Finding 1's smallest cell: 2 scenes, 0 against 6 pedestrians, 3 seeds each; ~3.4 h):
#   policies sweep sweeps/cpu.yaml --out sweeps/cpu --only num_train_scenes=2 --only augment=none
#   policies report sweeps/cpu --out results/cpu
# Measured (2026-12-22, 3 seeds of both arms; results/cpu/report.md): 25.3-35.3 min a trial (training
# 800k steps in 17-25 min, evaluations 7.6-9.9 min; mean 28.1 min with 0 pedestrians, 33.8 with 6).
# val2 success 0.41 / 0.22 / 0.10 with 0 pedestrians, 0.00 / 0.13 / 0.00 with 6; on the trials' own
# training scenes 0.32 / 0.16 / 0.08 and 0.00 / 0.14 / 0.00. So this size misses the regime it is meant
# for: the 2-scene baseline fits its training scenes no better than unseen ones (their routes average
# 12 m of the 25 m that 500 steps can drive), and with 6 pedestrians 53-60% of the training episodes
# end in a collision. Size the full sweep with longer trials (the cpu preset's 2.4M steps, ~3x the
# cost) or routes matched to the driving budget before running it.
# Since 2026-12-25 a spec can cap the routes: `fixed.max_geodesic: 15` (meters) applies to training, the
# val1 selection and every evaluation that names none (`policies train/eval/select --max-geodesic`). The
# next pilot should try it on the same cell, into a new folder (a changed `fixed` is refused by this one).
name: cpu
description: >
  Findings 1-5 on procgen-scan with the cpu preset: 2 against 16 training scenes with and without 6
  training pedestrians (Findings 1, 2), the augmentation study at 2 scenes (Findings 3, 4) and its
  sim-to-sim transfer to the dynamic simulator in CAD-like scenes (Finding 5); 3 seeds, 800k steps per trial.
fixed:
  scenes: procgen-scan
  preset: cpu
  steps: 800000
  envs: 16
  workers: 2
  checkpoint_every: 10   # updates of 16 x 128 steps: a kill loses at most 20480 steps (~30 s)
  data_dir: runs/data
resources: {cpus: 2, gpus: 0}
protocol:
  candidates: 4          # of the 40 checkpoints, spread evenly, the last included
  val1_episodes: 50
  val2_episodes: 100
  eval_workers: 2
  evaluations:
    train: {scenes: trial, split: train, episodes: 50}
    # Finding 5 / Table III: the paper's sim-to-sim transfer, Habitat-like (kinematic) training to the
    # iGibson-like LoCoBot (sim dynamic: wheels, challenge camera, challenge objects) in CAD-like scenes
    transfer-interactivenav: {task: interactivenav, scenes: procgen-cad, split: test, episodes: 100, sim: dynamic}
    # the same episodes in the training's kinematic simulator: the report splits each arm's drop into the
    # scene-style gap (val2 -> this) and the simulator gap (this -> transfer-interactivenav), which the
    # paper's iGibson transfer cannot separate (Finding 5 itself reads only the dynamic one); 1.8 min a trial
    transfer-interactivenav-kinematic: {task: interactivenav, scenes: procgen-cad, split: test, episodes: 100}
estimate:
  train_steps_per_second: 650
  evaluation_episodes_per_second: 0.93          # kinematic
  dynamic_evaluation_episodes_per_second: 0.32  # 0.34 x 0.93: the dynamic env's steps/s with the challenge
                                                # camera over the kinematic one's (0.65 for the physics alone)
grids:
  - name: finding-1-2    # Table I's corners: few and many training scenes, without and with pedestrians
    task: [pointnav]
    num_train_scenes: [2, 16]
    pedestrians: [0, 6]
    augment: [none]
    seed: [0, 1, 2]
    evaluations: [train]
  - name: finding-3-5    # Fig. 4 / Table III at 2 scenes: image augmentations alone and combined
    task: [pointnav]
    num_train_scenes: [2]
    pedestrians: [0]
    augment: [none, crop, cutout, crop+cutout]
    seed: [0, 1, 2]
    evaluations: [train, transfer-interactivenav, transfer-interactivenav-kinematic]
  - name: finding-4-5    # Dyn alone and with Crop at 2 scenes
    task: [pointnav]
    num_train_scenes: [2]
    pedestrians: [6]
    augment: [none, crop]
    seed: [0, 1, 2]
    evaluations: [train, transfer-interactivenav, transfer-interactivenav-kinematic]
