"""A clock for the code under test that moves only when the test says."""


class ManualClock:
    """A subscriber clock that moves only when the test says, so a stall on a loaded machine
    cannot make a stream stale (or end a flood's window) between two of the test's checks."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now

    def advance(self, seconds: float) -> None:
        self.now += seconds
