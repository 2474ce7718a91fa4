"""The add-on's session: one owner of what goes on in this Blender and of the handlers that keep
the user's file safe around it.

Whatever holds something of the add-on's in the user's data is a :class:`Participant` while it
does: a run's evaluation (its temporary scene, the settings it switched), a modal run of the
operators, the live preview. One protocol, called from one handler table:

- :meth:`~Participant.suspend` before a save takes all of it out of the user's data, and
  :meth:`~Participant.resume` after the save puts it back: the file holds the scene as the user
  has it;
- :meth:`~Participant.cancel` before an undo, a redo or loading a file, which change the data
  under it, stops it for good;
- :meth:`~Participant.settings_changed` when a Cloth Retarget setting changes (the properties'
  ``update`` callbacks), :meth:`~Participant.frame_changed` after each frame change or edit of
  the scene, for participants that :attr:`~Participant.follows_frames` (the frame handlers are
  there only while one does: a frame change costs nothing otherwise).

After an undo, a redo or a load, the :data:`AFTER_RESTORE` callbacks put right what an undo
step or an autosaved file brought back of a participant (the preview's leftovers).
"""

from __future__ import annotations

from contextlib import contextmanager
from typing import Callable, Iterator

import bpy
from bpy.app.handlers import persistent


class Participant:
    """The protocol; each step does nothing unless a participant overrides it."""

    #: A run (the operators' buttons wait while one goes on), not the preview.
    is_run: bool = True
    #: Wants :meth:`frame_changed` (the frame handlers are there while one does).
    follows_frames: bool = False

    def suspend(self) -> None:
        """Take everything of its own out of the user's data (before a save)."""

    def resume(self) -> None:
        """Put it back (after a save)."""

    def cancel(self, why: str) -> None:
        """Stop for good, leaving nothing behind (before an undo, a redo, a load: ``why``)."""

    def settings_changed(self, scene: bpy.types.Scene) -> None:
        """A Cloth Retarget setting of ``scene`` changed."""

    def frame_changed(self, scene: bpy.types.Scene, depsgraph: bpy.types.Depsgraph, edited: bool) -> None:
        """``scene`` went to another frame (``edited``: an input changed without one)."""


_participants: list[Participant] = []
#: Called after an undo, a redo or a load (with "undo", "redo" or "load"), with no participant
#: left (see the module's notes).
AFTER_RESTORE: list[Callable[[str], None]] = []


def track(participant: Participant) -> None:
    _participants.append(participant)
    _follow_frames()


def untrack(participant: Participant) -> None:
    if participant in _participants:
        _participants.remove(participant)
    _follow_frames()


@contextmanager
def tracked(participant: Participant) -> Iterator[Participant]:
    """``participant`` tracked for the time of a ``with``."""
    track(participant)
    try:
        yield participant
    finally:
        untrack(participant)


def participants() -> list[Participant]:
    return list(_participants)


def run_going_on(besides: Participant | None = None) -> bool:
    """Whether a run goes on (other than ``besides``)."""
    return any(participant.is_run and participant is not besides for participant in _participants)


@contextmanager
def set_aside() -> Iterator[None]:
    """The user's data as the user has it while something else reads it (an exporter): every
    participant suspended, as around a save, and counted as a run meanwhile, so that the frames
    the reader steps through are not followed (the preview would put itself back)."""
    reader = Participant()
    _each(lambda participant: participant.suspend())
    track(reader)
    try:
        yield
    finally:
        untrack(reader)
        _each(lambda participant: participant.resume())


def _each(call: Callable[[Participant], None]) -> None:
    for participant in list(_participants):
        call(participant)


@persistent
def _before_save(*_args) -> None:
    _each(lambda participant: participant.suspend())


@persistent
def _after_save(*_args) -> None:
    _each(lambda participant: participant.resume())  # had the save failed, the next step resumes


def _canceller(why: str):
    @persistent
    def cancel(*_args) -> None:
        _each(lambda participant: participant.cancel(why))
    return cancel


def _restorer(why: str):
    @persistent
    def restored(*_args) -> None:
        if not _participants:
            for callback in AFTER_RESTORE:
                callback(why)
    return restored


def settings_changed(settings: bpy.types.PropertyGroup, _context: bpy.types.Context) -> None:
    """The ``update`` callback of every Cloth Retarget setting (properties.py)."""
    _each(lambda participant: participant.settings_changed(settings.id_data))


@persistent
def _frame_changed(scene: bpy.types.Scene, depsgraph: bpy.types.Depsgraph | None = None) -> None:
    _frames(scene, depsgraph, edited=False)


@persistent
def _scene_edited(scene: bpy.types.Scene, depsgraph: bpy.types.Depsgraph) -> None:
    _frames(scene, depsgraph, edited=True)


def _frames(scene: bpy.types.Scene, depsgraph: bpy.types.Depsgraph | None, edited: bool) -> None:
    if run_going_on() or bpy.app.is_job_running("RENDER"):
        return
    for participant in list(_participants):
        if participant.follows_frames:
            participant.frame_changed(scene, depsgraph or bpy.context.evaluated_depsgraph_get(), edited)


#: The handlers there while the add-on is registered.
HANDLERS = {
    "save_pre": _before_save,
    "save_post": _after_save,
    "undo_pre": _canceller("undo"),
    "redo_pre": _canceller("redo"),
    "load_pre": _canceller("loading another file"),
    "undo_post": _restorer("undo"),
    "redo_post": _restorer("redo"),
    "load_post": _restorer("load"),
}
#: The handlers there only while a participant follows the frames: a signal that arrives in a
#: handler is lost to Blender's handler call (a headless run's SIGTERM).
FRAME_HANDLERS = {
    "frame_change_post": _frame_changed,
    "depsgraph_update_post": _scene_edited,
}


def _set_handlers(handlers: dict, on: bool) -> None:
    for name, handler in handlers.items():
        listed = getattr(bpy.app.handlers, name)
        if on and handler not in listed:
            listed.append(handler)
        elif not on and handler in listed:
            listed.remove(handler)


def _follow_frames() -> None:
    _set_handlers(FRAME_HANDLERS, any(participant.follows_frames for participant in _participants))


def register() -> None:
    _set_handlers(HANDLERS, True)


def unregister() -> None:
    _each(lambda participant: participant.cancel("the add-on going off"))
    _participants.clear()
    _set_handlers(FRAME_HANDLERS, False)
    _set_handlers(HANDLERS, False)
