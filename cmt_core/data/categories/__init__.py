"""Category-level objects for task-oriented grasping: cmt's stand-in for CapGrasp.

The paper (appendix A.4) trains on 16 "seen" categories and tests on 8 "unseen" ones. Their
meshes cannot be downloaded, so each category here is a seeded parametric generator of
watertight meshes, in metres, at real scale, every face labelled with a semantic part::

    from cmt_core.data.categories import generate, CATEGORIES
    mug = generate("mug", seed=3)        # LabelledMesh
    mug.mesh.is_watertight               # True
    mug.part_names                       # ('base', 'body', 'rim', 'interior', 'handle')
    mug.mesh.faces[mug.part_mask("handle")]
    mug.save("out/mug_0003.ply")         # + out/mug_0003.json (labels, params)

Frames: the bounding-box centre is at the origin, axes as
:attr:`CategorySpec.orientation` says ("mug: axis +z, handle towards +x").
"""

from .labelled import LabelledMesh, load_labelled
from .registry import CATEGORIES, category_names, generate, generate_many, get_category
from .spec import CategorySpec, Sampler, UnknownCategoryError, normalize_name

__all__ = [
    "CATEGORIES",
    "CategorySpec",
    "LabelledMesh",
    "Sampler",
    "UnknownCategoryError",
    "category_names",
    "generate",
    "generate_many",
    "get_category",
    "load_labelled",
    "normalize_name",
]
