"""Scores of a run's output, each against its ground truth: the trajectory's (metrics, through evo), the
cleaned map's dynamic points (cleaned_map, dynamic_scores) and the preprocessed scans' Chamfer distance to
the static scene (reconstruction_error). Imports nothing of the run that uses it (slameval.single_run)."""
