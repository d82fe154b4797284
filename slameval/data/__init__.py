"""Scans and sequences: the data model, KITTI I/O, the SimTown simulator."""
