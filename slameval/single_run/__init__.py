"""One run: a sequence through one preprocessor and SLAM, scored, written to its run directory (evaluate:
six named steps); above the lower layers it reads through (slameval.data, slameval.preprocess,
slameval.slam, slameval.scoring), below the grids that plan many runs and the report that reads them."""
