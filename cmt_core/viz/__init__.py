"""Pictures: PNG figures of maps, transfers and grasps, and an offline HTML viewer.

matplotlib (Agg, no display) and plain numpy; nothing needs a GPU. Everything is in the
object frame, in metres.

>>> save_map_figure("maps.png", points, contact, part, direction)          # (N, 3), (N,), (N,), (N, 3)
>>> save_transfer_figure("transfer.png", template={...}, target={...})
>>> save_grasp_figure("grasp.png", hand, pose, object_points)              # pose (9 + D,)
>>> save_html("scenes.html", [{"name": "a", "points": pts, "colors": rgb}])
>>> render_grasp_file("mug_shadowhand.json", "pictures/")                  # -> [Path, ...]
"""

from .camera import VIEWS, Camera
from .colours import CONTACT_CMAP, PART_COLOURS
from .html import save_html
from .pictures import save_grasp_figure, save_map_figure, save_transfer_figure
from .render import PictureError, render_grasp_file, render_maps_file, render_transfer_files, render_transfer_result, transfer_pictures_dir

__all__ = [
    "CONTACT_CMAP",
    "Camera",
    "PART_COLOURS",
    "PictureError",
    "VIEWS",
    "render_grasp_file",
    "render_maps_file",
    "render_transfer_files",
    "render_transfer_result",
    "save_grasp_figure",
    "save_html",
    "save_map_figure",
    "save_transfer_figure",
    "transfer_pictures_dir",
]
