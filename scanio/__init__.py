"""scanio: the data layer under slameval and dslr: the Scan type and class table, KITTI / SemanticKITTI
reading and writing, atomic writes and the progress bars the command lines draw.

It imports neither slameval nor dslr: both build on it (dslr on scanio, slameval on both)."""
