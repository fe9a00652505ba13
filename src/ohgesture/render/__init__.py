"""Seeing a motion: an MP4 video with the speech (:func:`render_video`) and an offline web viewer
(:func:`build_viewer`).

The names are imported on first use: the video brings matplotlib, which the body proportions
(:mod:`ohgesture.render.body`, used by the glTF mannequin) do not need.
"""

import lazy_loader

__getattr__, __dir__, __all__ = lazy_loader.attach(
    __name__,
    submod_attrs={"page": ["build_viewer"], "video": ["render_video"]},
)
