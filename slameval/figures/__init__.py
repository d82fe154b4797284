"""The figures layer: matplotlib drawings of trajectories, errors and study curves (slameval.figures.plots),
a leaf beneath the run (whose own figures are slameval.single_run.run_figures), the grids and the report,
which each draw what they produce; matplotlib is imported only where a figure is drawn.
"""
