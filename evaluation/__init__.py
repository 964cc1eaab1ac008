"""Evaluation: rajs-eval, the flight-readiness studies (margins, per-parameter Monte Carlo) and their figures.

It sits above everything else (sim ← train ← export ← evaluation): it flies every controller the project
makes, so it may import sim, train and export, and nothing imports it. sim/ keeps the plant, the
classical controllers, the streamed statistics and the Gymnasium environment.
"""
