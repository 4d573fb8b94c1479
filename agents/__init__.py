"""Agents for IceCarve-v2, built over the environment's public interface only (never ``sim`` internals).

``agents.baselines``: scripted heater policies (``make_policy("trace" | "greedy" | "random" | "idle", env)``).
``agents.evaluate``: seeded evaluation of scripted policies or saved SB3 models (``python -m agents.evaluate``).
"""
