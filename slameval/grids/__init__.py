"""The grids layer: studies made of many runs (slameval.evaluate), planned, executed and summarised.

- trials: which runs a grid makes (sequences x traffic seeds x preprocessors, the reference first);
- executors: where they run (local worker processes or Ray), a failed run a failure, not an abort;
- grid: planned trials run on an executor, each outcome a row (rows), each sequence's rows its cells;
- rows, cells: the schemas of a trial and of a cell (mean and sd over the trials, versus the reference);
- summary and paired_stats: the one summary of trials (spreads, the paired comparison, threshold crossings);
- study_output: the one writer of a study's folder and files;
- the studies: compare (with compare_table and compare_figures), srt_sweep (with srt_chamfer), dynamism_sweep.
"""
