"""The refusal of one incoming message, shared by the calibration session and the nodes."""

__all__ = ['InvalidMessage']


class InvalidMessage(ValueError):
    """A message that must not be used; `reason` is a stable key for counting."""

    def __init__(self, reason: str, detail: str):
        super().__init__(f'{reason}: {detail}')
        self.reason = reason
        self.detail = detail
