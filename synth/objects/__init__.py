"""HOPE object stand-ins (catalog, meshes, label textures, asset builder) and BOP model loading.

``catalog``: the 28 objects (BOP ids, names, kinds, sizes in m, resting orientations); ``shapes``: their
meshes; ``textures``: their label textures; ``build``: writes ``synth/assets/hope``; ``library``: loads a BOP
models folder (bundled or real) into ``ObjectModel`` records in metres.
"""

from synth.objects.catalog import HOPE_OBJECTS, HopeObject, by_id, by_name
from synth.objects.library import ObjectModel, default_models_dir, load_models

__all__ = [
    "HOPE_OBJECTS",
    "HopeObject",
    "ObjectModel",
    "by_id",
    "by_name",
    "default_models_dir",
    "load_models",
]
