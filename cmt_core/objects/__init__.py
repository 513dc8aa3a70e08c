"""Objects: loading, even surface sampling with outward normals, and fast signed distances."""

from .cloud import (
    DEFAULT_NUM_POINTS,
    MeshWarning,
    ObjectCloud,
    estimate_normals,
    farthest_point_sampling,
    load_object,
)
from .sdf import GridSDF, MeshSDF, ObjectSDF, PointCloudSDF, SDFQuery, mesh_sdf

__all__ = [
    "DEFAULT_NUM_POINTS",
    "GridSDF",
    "MeshSDF",
    "MeshWarning",
    "ObjectCloud",
    "ObjectSDF",
    "PointCloudSDF",
    "SDFQuery",
    "estimate_normals",
    "farthest_point_sampling",
    "load_object",
    "mesh_sdf",
]
