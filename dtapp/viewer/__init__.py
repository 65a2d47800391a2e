"""Drawing a scenario and its plan (``dtapp show``): an interactive HTML page or a PNG report.

:mod:`dtapp.viewer.scene` turns a scenario and a solution into plain arrays; the renderers
:mod:`dtapp.viewer.html` (plotly, offline) and :mod:`dtapp.viewer.picture` (matplotlib) draw
them.
"""
