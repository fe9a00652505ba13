"""``ohgesture serve``: gestures over HTTP, a live WebSocket stream, and a browser page that shows them.

One concept per module: ``settings`` (what the command line sets), ``app`` (the FastAPI routes),
``auth`` (the bearer token), ``uploads`` (request bodies held in memory, within limits), ``formats``
(a Motion as BVH, NPZ, JSON or GLB bytes), ``model_info`` (what a client learns about the model),
``protocol`` (the stream's messages and close codes), ``session`` (one live stream), ``runner``
(uvicorn with a clean stop) and ``page/`` (the offline page). Nothing below the CLI imports this package.
"""

from ohgesture.server.app import create_app
from ohgesture.server.settings import ServeSettings

__all__ = ["ServeSettings", "create_app"]
