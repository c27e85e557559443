"""reisom_core: reconstruction of in-scene hand-object manipulation from video, without ROS.

Public entry: ``reisom_core.optim.reconstruct(sequence, config)``; data types in ``reisom_core.types``.
"""

__version__ = "0.1.0"
