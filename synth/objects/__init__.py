"""HOPE object stand-ins: meshes (``shapes``), label textures (``textures``), the asset builder (``build``,
writes the bundled HOPE models) and user meshes. The catalog of the 28 objects and the loading of a BOP models
folder into ``ObjectModel`` records are the scene room's (``poserender.catalog``, ``poserender.library``).
"""
