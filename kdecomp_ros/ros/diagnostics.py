"""DiagnosticStatus messages built by hand (diagnostic_updater is not available here)."""

from typing import Dict, Mapping, Optional

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

from ..contract import LEVEL_NAMES

__all__ = ['ERROR', 'OK', 'STALE', 'WARN', 'error_level', 'level_name', 'make_status',
           'values_of']

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR
STALE = DiagnosticStatus.STALE


def _text(value) -> str:
    if isinstance(value, float):
        return f'{value:.6g}'
    return str(value)


def make_status(name: str, level: bytes, message: str, values: Mapping[str, object],
                hardware_id: str = '') -> DiagnosticStatus:
    """Build a DiagnosticStatus; `values` become KeyValue strings (floats: 6 digits)."""
    return DiagnosticStatus(level=level, name=name, message=message, hardware_id=hardware_id,
                            values=[KeyValue(key=k, value=_text(v)) for k, v in values.items()])


def values_of(status: DiagnosticStatus) -> Dict[str, str]:
    """Return the KeyValue list of a status as a dict."""
    return {kv.key: kv.value for kv in status.values}


def error_level(summary: Optional[Mapping[str, float]], warn_mm: float, error_mm: float,
                warn_deg: float, error_deg: float) -> bytes:
    """Return OK / WARN / ERROR from the mean errors; ERROR when one is not finite."""
    if summary is None:
        return STALE
    mm, deg = summary['mean_mm'], summary['mean_deg']
    if not (mm == mm and deg == deg) or mm >= error_mm or deg >= error_deg:   # NaN -> ERROR
        return ERROR
    if mm >= warn_mm or deg >= warn_deg:
        return WARN
    return OK


def level_name(level: bytes) -> str:
    """Return OK, WARN, ERROR or STALE."""
    return dict(zip((OK, WARN, ERROR, STALE), LEVEL_NAMES)).get(level, str(level))
