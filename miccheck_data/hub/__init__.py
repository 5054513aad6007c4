"""Sharing MicCheck datasets: Hugging Face Hub folders, Hub uploads, LeRobot v3.0 exports.

* ``export_hf`` / ``import_hf``: a dataset <-> a Hub dataset folder of Parquet configs (``export.py``,
  ``importer.py``); the round trip rebuilds every episode file with its streams bit-exact.
* ``publish_dataset``: build that folder and upload it with ``huggingface_hub`` (``publish.py``).
* ``HubEpisodes`` / ``hub_episodes`` / ``iter_hub_episodes``: the views' episode interface over a ``datasets``
  copy, ``streaming=True`` included (``episodes.py``). The views stand above these adapters and import them
  (the streaming view is ``miccheck_data.views.stream_audio_windows``); nothing here imports the views.
* ``export_lerobot``: the LeRobotDataset v3.0 layout with videos and an audio side folder (``lerobot.py``).

Heavy libraries (``datasets``, ``huggingface_hub``, ``pyarrow``) are imported when a function runs.
"""
from __future__ import annotations

__all__ = ["export_hf", "import_hf", "publish_dataset", "export_lerobot", "HubEpisodes", "hub_episodes",
           "iter_hub_episodes"]


def __getattr__(name):
    if name == "export_hf":
        from .export import export_hf

        return export_hf
    if name == "import_hf":
        from .importer import import_hf

        return import_hf
    if name == "publish_dataset":
        from .publish import publish_dataset

        return publish_dataset
    if name == "export_lerobot":
        from .lerobot import export_lerobot

        return export_lerobot
    if name in ("HubEpisodes", "hub_episodes", "iter_hub_episodes"):
        from . import episodes

        return getattr(episodes, name)
    raise AttributeError(name)
