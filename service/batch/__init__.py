"""`toonlit batch`: render many scenes with a progress bar, resumably, sharded for Kubernetes.

Layout of DIR:
    DIR/<id>/final.png ...       the scene's images and vertices.json
    DIR/<id>/record.json         status, scene hash, output sha256s, timings (written last)
    DIR/manifest.json            every scene of the run (or DIR/manifest.part-I-of-N.json
                                 for shard I of N; `--merge DIR` joins the parts)

A scene whose record says done, whose scene hash matches, and whose outputs exist with the
recorded sha256 is skipped. Outputs are written into a temporary folder and renamed into place
before the record, so a run killed part-way leaves either a complete scene or none.
"""

from service.batch.manifest import MANIFEST, PartsMissing, is_done, merge, sorted_scenes
from service.batch.progress import Progress
from service.batch.runner import (
    _worker_start,
    default_jobs,
    rasteriser_threads,
    render_task,
    run,
)
from service.batch.shards import parse_shard, shard_of
from service.batch.tasks import Task, discover, outside, scene_hash

__all__ = [
    "MANIFEST",
    "PartsMissing",
    "Progress",
    "Task",
    "_worker_start",
    "default_jobs",
    "discover",
    "is_done",
    "merge",
    "outside",
    "parse_shard",
    "rasteriser_threads",
    "render_task",
    "run",
    "scene_hash",
    "shard_of",
    "sorted_scenes",
]
