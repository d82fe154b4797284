"""SimTown: a synthetic town driven through by a car with a spinning LiDAR, written as KITTI odometry
sequences with per-point labels and the static counterpart of every scan.

The layers, each a module: town (roads, buildings, trees, parked cars as meshes), traffic (moving cars and
pedestrians, the scenarios), lidar (ray casting a sensor's scan), drive (the ego car's route and poses),
catalogue (SimTownConfig, the built-in ids and their variants), generator (writing a sequence), dynamism
(S% / SD% / MD% from a sequence's labels) and reader (SimTown as a scanio dataset reader). It imports
scanio, never slameval: slameval registers its reader like any other source.
"""
