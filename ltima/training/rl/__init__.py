"""Learning from reward: the hybrid PPO (``hppo``, with ``agent``, ``rollout`` and ``shaping``)
and the stable-baselines3 baselines (``sb3_baselines`` on the ``sb3_vec`` vector env)."""
