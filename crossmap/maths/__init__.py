"""Numerical pieces shared by the stages, below all of them.

:mod:`~crossmap.maths.rigid` (weighted Kabsch and Umeyama: rigid and similarity transforms),
:mod:`~crossmap.maths.robust` (the same fits made robust to markers that slide or swap),
:mod:`~crossmap.maths.poses` (head poses over a take: filled, smoothed) and
:mod:`~crossmap.maths.smoothing` (penalized smoothing with its weight chosen by GCV, and the one
difference-operator band every roughness penalty of the project uses).
"""
