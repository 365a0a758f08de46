"""The legacy loader of :class:`patrol_env.config.PatrolConfig` (docs/env.md, "Config layers and
former option names"): options of older versions, merged into today's fields
(``LEGACY_OPTIONS``) or renamed (``RENAMED``), so every saved config keeps loading."""

from __future__ import annotations

from typing import Any

from patrol_env.config_checks import MAX_TIME, ConfigError, _flag, _number

#: options of older versions, kept loadable by :meth:`PatrolConfig.from_dict`: ``goal_wait``
#: was summed with ``decision_delay`` at every departure; ``interference=False`` switched the
#: interference mechanism off (now ``interference_mode="none"``)
LEGACY_OPTIONS = {
    "goal_wait": "merged into decision_delay (the two were summed)",
    "interference": 'replaced by interference_mode="none" (False) or any other '
    "interference_mode (True)",
}
#: options of older versions loaded under today's name: the move_base recovery behaviours, the
#: failed robots' return, the Stage disc.  Accepted by the constructor,
#: :meth:`PatrolConfig.replace`, :meth:`PatrolConfig.from_dict`, ``make``, ``--set``, study
#: specs and training options; an error about one names the option as written
RENAMED = {
    "recovery": "planner_recovery",
    "recovery_time": "failure_recovery_time",
    "robot_radius": "stage_radius",
}


def from_legacy(kw: dict[str, Any]) -> dict[str, Any]:
    """Options of a config saved by an older version in today's fields (``LEGACY_OPTIONS``):
    ``goal_wait`` is added to ``decision_delay``; ``interference=False`` becomes
    ``interference_mode="none"`` (``True`` keeps the saved mode).  Others pass unchanged."""
    if "goal_wait" not in kw and "interference" not in kw:
        return kw
    kw = dict(kw)
    gw = kw.pop("goal_wait", 0.0)
    if gw is None:
        gw = 0.0
    on = kw.pop("interference", True)
    _flag("interference", on)
    if gw != 0.0:
        _number("goal_wait", gw, 0.0, MAX_TIME)
        dd = kw.get("decision_delay")
        # the departure summed goal_wait + decision_delay; a preset's 0 counts when unset
        kw["decision_delay"] = gw + (0.0 if dd is None else dd)
    if not on:
        kw["interference_mode"] = "none"
    return kw


def modern_names(kw: dict[str, Any]) -> tuple[dict[str, Any], dict[str, str]]:
    """``kw`` with the options of ``RENAMED_OPTIONS`` under today's names, and the renames
    made (new -> old); an option given under both names raises ConfigError."""
    renamed = {new: old for old, new in RENAMED.items() if old in kw}
    if not renamed:
        return kw, renamed
    for new, old in renamed.items():
        if new in kw:
            raise ConfigError(
                f"PatrolConfig.{old} and PatrolConfig.{new} are both given: {old} is the "
                f"former name of {new}; give only {new}"
            )
    return {RENAMED.get(k, k): v for k, v in kw.items()}, renamed


class as_written:
    """Re-raise a ConfigError about a renamed option under the name the user wrote."""

    def __init__(self, renamed: dict[str, str]) -> None:
        self.renamed = renamed

    def __enter__(self) -> None:
        return None

    def __exit__(self, kind, exc, tb) -> bool:
        if exc is None or not self.renamed or not isinstance(exc, ConfigError):
            return False
        msg = str(exc)
        for new, old in self.renamed.items():
            msg = msg.replace(f"PatrolConfig.{new}", f"PatrolConfig.{old} (now {new})")
        if msg == str(exc):
            return False
        raise ConfigError(msg) from None
