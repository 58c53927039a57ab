# The cpu preset's best measured PointNav recipe for 2 CPU cores and a 60-minute budget (issue 13, run R).
#
#   policies train --config recipes/cpu-60min.yaml --scenes procgen-scan --num-train-scenes 8 --out runs/r
#
# A run-config overlay: the cpu preset's defaults, then this file, then the command line's flags.
# Measured with bench/learning.py (the same settings as --set flags) on procgen-scan's first 8 training
# scenes, 100 val1 / 100 val2 episodes (results/learning/guard_and_average.md, run R):
#   seed 0: 2.4M steps in 57.4 idle minutes (700 steps/s), val1 0.77, val2 0.66 (SPL 0.57)
#   seed 1: 2.4M steps (71.0 min on a machine shared with seed 0's evaluation), val1 0.78 selected
#           (model_0940, 1.93M; final 0.76), val2 0.60 (SPL 0.52) selected
# The paper's DD-PPO settings are the defaults these depart from (each line says why; every one is
# beyond the paper, and the paper preset keeps none of them).
preset: cpu
train:
  total_steps: 2400000          # ~57 minutes at 700 steps/s; the linear decay below runs over it
  # the stop box ends nothing for the first 200k steps: without it the same rate collapsed into stopping
  # at once by 320k steps (run L), while the value of going on is still negative
  stop_box_warmup_steps: 200000
  ppo:
    learning_rate: 0.001        # 4x DD-PPO's 2.5e-4: its KL per update was 0.003-0.005 (run K)
    schedule: linear            # decay to 0 over total_steps (habitat's use_linear_lr_decay)
    entropy_coef: 0.001         # a tenth of DD-PPO's 0.01 (run I)
  model:
    log_std_scale: 10           # Adam moves the log std 10x faster: the std can fall (run J)
    min_std: 0.2                # the std floor: the stop box stays sampled near the goal (K seed 1's collapse)
