"""Turns a ``human=`` argument (scenario name, clip name or source) into a `HumanSource`."""

from __future__ import annotations

from hri_gym.humans.source import HumanSource

RECORDED_PREFIXES = ("buetepage/", "thumm/")
LIVE_PREFIXES = ("live:", "zmq://", "tcp://")


def make_human(human: str | HumanSource, floor_z: float = 0.0) -> HumanSource:
    """Resolve ``human``: a :class:`HumanSource` as is, a recorded clip name
    (``"buetepage/<action>/<stream>"``, ``"thumm/<task>/<n>"``), a live source (``"live"``,
    ``"live:<session.db3|folder|realsense:SERIAL>[?calibration=...]"``, ``"zmq://host:port"``,
    a recorded ``<file>.skeleton.csv``; needs the ``live`` extra) or a scripted scenario name.
    Named people stand on the floor at height ``floor_z`` (m, world frame).

    Raises:
        ValueError: for an unknown name (the message lists the scenarios) or another type.
    """
    if isinstance(human, HumanSource):
        return human
    if not isinstance(human, str):
        raise ValueError(
            f"human must be a scenario name, a recorded clip name or a HumanSource; got {type(human).__name__}"
        )
    if human == "live" or human.startswith(LIVE_PREFIXES) or human.endswith(".skeleton.csv"):
        from hri_gym.humans.live.source import make_live_human

        return make_live_human(human, floor_z=floor_z)
    if human.startswith(RECORDED_PREFIXES):
        from hri_gym.humans.recorded import RecordedHuman

        return RecordedHuman(human, floor_z=floor_z)
    from hri_gym.humans.scripted import ScriptedHuman

    # ScriptedHuman raises a ValueError listing the scenarios for an unknown name.
    try:
        return ScriptedHuman(human, floor_z=floor_z)
    except ValueError as err:
        raise ValueError(
            f"{err} (recorded clips are named 'buetepage/<action>/<stream>' or 'thumm/<task>/<n>'; "
            "`hri-gym data list` shows them)"
        ) from None
