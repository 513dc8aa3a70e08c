"""Grasps published by other projects, read into cmt grasp files.

- :func:`import_dexgraspnet`: DexGraspNet's per-object ``.npy`` files (:mod:`.dexgraspnet`);
- :func:`import_dexgraspbench`: DexGraspBench's per-grasp ``.npy`` files (:mod:`.dexgraspbench`).

Their hand models' joints and root frames are mapped onto cmt's hands by tables derived by
forward kinematics (:mod:`.conventions`, ``tables/``); their pickled files are read without
running code (:mod:`.safe_npy`). ``cmt import`` is the command line of this package.
"""

from .common import ImportError_ as DatasetImportError
from .common import ImportReport
from .dexgraspbench import import_dexgraspbench
from .dexgraspnet import import_dexgraspnet
from .safe_npy import UnsafePickleError, load_npy

__all__ = ["DatasetImportError", "ImportReport", "UnsafePickleError", "import_dexgraspbench", "import_dexgraspnet", "load_npy"]
