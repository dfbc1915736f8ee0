"""Visualisation: meshcat scenes, plan animations, search trees, static HTML, figures.

The meshcat part lives in :mod:`viz.scene` (scene values and geometry), :mod:`viz.plan`
(plan animation on the executor's clock), :mod:`viz.loads` (the cones and the predicted
contact forces at a step), :mod:`viz.tree` (search tree and state-space panels),
:mod:`viz.build` (one call from plan and tree to a scene), :mod:`viz.html` (self-contained
static pages and their pictures) and :mod:`viz.viewer` (a local meshcat server). Import
those modules directly; this package module imports nothing so that ``viz.figures`` does not
pull in meshcat.
"""
