"""The live machinery behind the add-on's modal operator. Pure: no bpy anywhere here.

* ``handover.Newest``: the bounded, newest-only hand-over from the worker to the main thread
  (a newer item replaces an unread older one, which is counted as dropped);
* ``worker.LiveWorker``: the capture-and-vision thread (opens the source itself, so Blender
  never waits on a camera), with recording into a take journal;
* ``journal``: the crash-safe take journal (line-delimited JSON, fsync at least every
  half second, a torn last line tolerated) and its reader for recovery;
* ``jobs.Job``: a background job with progress and cancel, for the panel's longer steps
  (background and performer learning, chessboard capture, offline processing);
* ``preview``: the side-by-side overlay turned into Blender image pixels (float32 RGBA,
  bottom row first), computed in the worker.

Only the main thread touches bpy: ``golem_addon.operators.live`` drains ``Newest`` on a timer
tick and applies the newest pose with ``golem_addon.blender.posemap.PoseMapper``.
"""
