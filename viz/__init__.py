"""Visualisation: meshcat scenes, plan animations, search trees, static HTML, figures.

The meshcat part lives in :mod:`viz.scene` (scene values and geometry), :mod:`viz.plan`
(plan animation), :mod:`viz.tree` (search-tree drawing), :mod:`viz.html` (self-contained
static pages) and :mod:`viz.viewer` (a local meshcat server). Import those modules directly;
this package module imports nothing so that ``viz.figures`` does not pull in meshcat.
"""
