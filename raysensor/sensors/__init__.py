"""The sensors: one pipeline (:mod:`.pipeline`) from the mount's pose to the result, ray generation
(:mod:`.rays`), and each sensor's rays and result type: :mod:`.camera`, :mod:`.lidar` (with the scan
patterns of :mod:`.patterns`), :mod:`.rangefinder`; :mod:`.cloud` makes point clouds of their results."""
