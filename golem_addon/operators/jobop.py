"""The operator side of background jobs: modal with a timer in the UI, inline from scripts.

A step that takes seconds (learning, capture, offline processing) subclasses ``JobOperator``
and implements ``make_job(context) -> fn(ctl)`` (reads the settings on the main thread and
returns a pure function that ``golem_addon.live.jobs.Job`` runs; it must not touch bpy) and
``finish(context, result)`` (applies the result on the main thread: properties, actions).

* ``invoke`` (a button in the panel): the job runs in a thread; a window timer polls it,
  updates the window's progress indicator (``wm.progress_begin/update/end``) and the
  panel's progress bar, and ESC (or the panel's Cancel) cancels it. Blender stays
  responsive throughout.
* ``execute`` (scripts, headless Blender, ``INVOKE_DEFAULT`` in background mode): the
  same job runs inline, still reporting progress to ``wm.progress_*``.

Running jobs are listed in ``JOBS`` (one per step) so the panel can show their progress and
``cancel_all`` can stop them on file load and unregister.
"""

from __future__ import annotations

import bpy

from ..errors import GolemError
from ..live.jobs import Job
from .common import fail, tag_redraw

JOBS: dict[str, Job] = {}  # step name -> its running job
CANCEL_WAIT = 1.0  # s: how long a cancel waits for the job's thread
# The running modal jobs' window timers: Blender frees a modal operator whose class is
# unregistered without calling its ``cancel``, so ``shutdown`` removes them.
TIMERS: list = []  # (window manager, timer)


def running(step: str) -> Job | None:
    job = JOBS.get(step)
    return job if job is not None and not job.done else None


def cancel_all(timeout: float = 1.0) -> None:
    for job in list(JOBS.values()):
        job.cancel(timeout)
    JOBS.clear()


def remove_timer(wm, timer, *, progress: bool = True) -> None:
    """Remove a modal's window timer (from ``TIMERS`` too) and, with ``progress``, end the
    window's progress (gone after a file load: nothing to do)."""
    TIMERS[:] = [(w, t) for w, t in TIMERS if t is not timer]
    try:
        wm.event_timer_remove(timer)
        if progress:
            wm.progress_end()
    except (ReferenceError, AttributeError, ValueError):
        pass


def shutdown() -> None:
    """The add-on is being disabled: cancel the jobs and remove their modals' timers
    (their operators are freed with their classes, without ``cancel``)."""
    cancel_all()
    for wm, timer in list(TIMERS):
        remove_timer(wm, timer)


def live_running() -> bool:
    """Whether a live session runs (its worker holds the cameras; the models are in use)."""
    from .live import active_session

    return active_session() is not None


class JobOperator:
    """Mixin for ``bpy.types.Operator`` subclasses whose work is a ``Job``."""

    step = "job"  # key in JOBS and the panel
    status_prop = ""  # the GolemSettings string that shows this step's last outcome
    # the step reads the cameras (or learns what live tracking uses): not while it runs
    not_while_live = False
    timer_interval = 0.1

    # --- to implement -------------------------------------------------------------------
    def make_job(self, context):  # -> Callable[[JobControl], object]
        raise NotImplementedError

    def finish(self, context, result) -> set[str]:
        return {"FINISHED"}

    # --- shared ---------------------------------------------------------------------------
    @classmethod
    def poll(cls, context):
        if running(cls.step) is not None:
            cls.poll_message_set("Already running: wait for it or cancel it")
            return False
        if cls.not_while_live and live_running():
            cls.poll_message_set("Live tracking holds the cameras: stop it first")
            return False
        return True

    def _status(self, context, text: str) -> None:
        if self.status_prop:
            setattr(context.scene.golem, self.status_prop, text)

    def _conclude(self, context, job: Job) -> set[str]:
        """The job's outcome, in the scene it was started in (the window may show another
        one by now: its settings, bake and status are that scene's)."""
        scene = bpy.data.scenes.get(getattr(self, "_scene_name", "") or "")
        if scene is not None and scene != context.scene:
            with context.temp_override(scene=scene):
                return self._conclude_here(context, job)
        return self._conclude_here(context, job)

    def _conclude_here(self, context, job: Job) -> set[str]:
        if JOBS.get(self.step) is job:
            JOBS.pop(self.step)
        tag_redraw(context)
        if job.cancelled or job.ctl.cancelled:  # (a cancel after the job's last check too)
            self._status(context, "cancelled")
            self.report({"WARNING"}, f"{self.bl_label}: cancelled")
            return {"CANCELLED"}
        error = job.error
        if error is None:
            try:
                return self.finish(context, job.result)
            except GolemError as err:
                error = err
        self._status(context, str(error))
        return fail(self, error)

    def _make(self, context):
        self._scene_name = context.scene.name  # (where the result goes: ``_conclude``)
        self._status(context, "")
        try:
            return self.make_job(context)
        except GolemError as err:
            self._status(context, str(err))
            fail(self, err)
            return None

    def execute(self, context):
        fn = self._make(context)
        if fn is None:
            return {"CANCELLED"}
        wm = context.window_manager
        # Inline, the job runs on the main thread: the window's progress can follow it.
        job = Job(fn, name=f"golem-{self.step}",
                  on_progress=lambda fraction, _msg: wm.progress_update(fraction))
        JOBS[self.step] = job
        wm.progress_begin(0.0, 1.0)
        try:
            job.run_inline()
        finally:
            wm.progress_end()
        return self._conclude(context, job)

    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        fn = self._make(context)
        if fn is None:
            return {"CANCELLED"}
        job = Job(fn, name=f"golem-{self.step}")
        JOBS[self.step] = self._job = job
        wm = context.window_manager
        self._timer = wm.event_timer_add(self.timer_interval, window=context.window)
        TIMERS.append((wm, self._timer))
        wm.progress_begin(0.0, 1.0)
        wm.modal_handler_add(self)
        job.start()
        return {"RUNNING_MODAL"}

    def _cleanup(self, context) -> None:
        timer, self._timer = getattr(self, "_timer", None), None
        if timer is not None:
            remove_timer(context.window_manager, timer)

    def modal(self, context, event):
        job = getattr(self, "_job", None)  # (its own: the step may have a newer one)
        if job is None or JOBS.get(self.step) is not job:
            # cancelled from elsewhere (file load, unregister)
            self._cleanup(context)
            return {"CANCELLED"}
        if event.type == "ESC" and event.value == "PRESS":
            job.ctl.cancel()
            return {"RUNNING_MODAL"}
        if event.type == "TIMER":
            context.window_manager.progress_update(job.fraction)
            tag_redraw(context)
            if job.done:
                self._cleanup(context)
                return self._conclude(context, job)
        return {"PASS_THROUGH"}

    def cancel(self, context):
        # Blender calls this on file load and window close: never wait long for the job
        # (a camera may hang); it ends on its own, its result unused.
        job = getattr(self, "_job", None)
        if job is not None and JOBS.get(self.step) is job:
            JOBS.pop(self.step)
        if job is not None:
            job.cancel(CANCEL_WAIT)
        self._cleanup(context)
