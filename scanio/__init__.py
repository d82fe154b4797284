"""scanio: the data layer under slameval and dslr: the Scan type and class table, KITTI / SemanticKITTI
reading and writing, atomic writes, where data and outputs live (locations: the data root, the
per-user cache, the writable-output checks) and the progress bars the command lines draw.

It imports neither slameval nor dslr: both build on it (dslr on scanio, slameval on both)."""
