"""The figures layer: matplotlib drawings of trajectories, errors and study curves (slameval.figures.plots)
and a run directory's own figures (slameval.figures.run_figures). A leaf beneath the run, the grids and the
report, which each draw what they produce; matplotlib is imported only where a figure is drawn.
"""
