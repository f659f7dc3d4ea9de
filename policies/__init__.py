"""Policies learned from the planner's demonstrations, on Stable-Baselines3's policy classes.

- :mod:`policies.data`: demonstrations as (observations, expert labels) arrays, from a Minari
  dataset or a DART rollout of the expert;
- :mod:`policies.bc`: behaviour cloning into PPO's ``ActorCriticPolicy``, with the observation
  normalisation inside the policy;
- :mod:`policies.dagger`: DAgger with the env's inverse-dynamics expert, resumable per round;
- :mod:`policies.finetune`: PPO fine-tuning of a clone, with a value-function warm-up;
- :mod:`policies.evaluation`: completion, falls and tracking errors per walk.

Every checkpoint is an SB3 ``PPO`` zip that ``PPO.load`` opens; its training configuration
is the model attribute ``training_config``.
"""
