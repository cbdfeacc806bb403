# TD3 training of the car-following policy (akhcfs_sumo.train.TrainConfig; `make train`).
# The co-simulation parameters (reward, lag, IDM) come from experiments/default.yaml.
train:
  total_steps: 300000      # AV transitions
  n_followers: 3           # Section 4.2
  holdout_fraction: 0.1    # train events held back for noise-free evaluation
  eval_every: 10000
  eval_events: 30
  checkpoint_every: 20000
  backend: model           # model (exact platoon model) | sumo
  collision_penalty: none  # none | contact_forever (R25)
  terminal: colliding      # colliding | all: which AVs' transitions a collision ends (R26)
  agent: td3               # td3 (the package's TD3Agent) | sb3 (Stable-Baselines3's TD3, the optional sb3 extra:
                           # make .venv/.extras; same td3 hyperparameters, akhcfs_sumo.agents.sb3_td3)
  seed: 0
  td3:                     # akhcfs_sumo.agents.td3.TD3Config; Table 2 where the paper gives a value
    actor_hidden: [32, 16] # Section 4.2
    actor_activation: tanh # Section 4.2
    critic_hidden: [64, 64]
    critic_activation: relu
    buffer_size: 20000     # Table 2 Memory_size
    actor_lr: 0.001        # Table 2
    critic_lr: 0.001       # Table 2
    batch_size: 100
    gamma: 0.99
    tau: 0.005
    act_noise: 0.1         # Table 2
    target_noise: 0.2      # Table 2
    noise_clip: 0.5
    policy_delay: 2        # Table 2 says 500: see docs/paper_readings.md R16
    start_steps: 5000
    update_after: 1000
    update_every: 50
