"""slameval: does removing dynamic objects from LiDAR scans make SLAM better, and by how much?"""

__version__ = "0.1.0"
