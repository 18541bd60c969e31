"""The kernel layer: everything that runs in Warp, and the host code that feeds it. It imports nothing
of raysensor outside this package.

:mod:`.types` (geom-type ids and registry, precisions, tile sizes), :mod:`.primitives` (the shared
math), :mod:`.geoms` (``ray_<type>`` / ``normal_<type>`` per geom type and their registries),
:mod:`.assets` (mesh and height-field tables), :mod:`.bvh` (their walks, the culling tree),
:mod:`.effects` (the effects' Warp code), :mod:`.cast` (the cast kernel factory and its structs),
:mod:`.launch` (recorded, sliced launches and the thread pool).
"""
