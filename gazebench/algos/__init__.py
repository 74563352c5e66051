"""Training loops: PPO (ppo.py)."""
