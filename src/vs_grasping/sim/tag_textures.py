"""AprilTag 36h11 images for the wrist plates, drawn with OpenCV's AprilTag dictionary.

The plate texture is the tag's 8x8-cell black-bordered code plus one white cell of margin on
every side (10x10 cells): on a 0.05 m plate the black square is then 0.04 m, the tag size.
"""
import os

import cv2
import numpy as np

CELLS_WITH_MARGIN = 10
TAG_CELLS = 8


def apriltag_dictionary():
    return cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)


def tag_image(tag_id, pixels_per_cell=16):
    """Grey uint8 image of tag `tag_id` with its white margin, (10*ppc) px square."""
    side = TAG_CELLS * pixels_per_cell
    dictionary = apriltag_dictionary()
    if hasattr(cv2.aruco, "generateImageMarker"):      # OpenCV >= 4.7
        code = cv2.aruco.generateImageMarker(dictionary, tag_id, side)
    else:
        code = cv2.aruco.drawMarker(dictionary, tag_id, side)
    margin = pixels_per_cell * (CELLS_WITH_MARGIN - TAG_CELLS) // 2
    return cv2.copyMakeBorder(code, margin, margin, margin, margin, cv2.BORDER_CONSTANT, value=255)


def write_tag_textures(directory, tag_ids=(0, 1, 2), pixels_per_cell=16):
    """Write tag_<id>.png files (RGB) into `directory`; returns {id: path}."""
    os.makedirs(directory, exist_ok=True)
    paths = {}
    for tag_id in tag_ids:
        path = os.path.join(directory, "tag36h11_%d.png" % tag_id)
        img = tag_image(tag_id, pixels_per_cell)
        cv2.imwrite(path, np.dstack([img, img, img]))
        paths[tag_id] = path
    return paths
