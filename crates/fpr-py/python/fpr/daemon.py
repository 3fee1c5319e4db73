"""A Python pilot of ``fpr-daemon`` over iceoryx2 shared memory.

The daemon (``target/release/fpr-daemon --robot … --root NAME``) and a driver (hardware,
or ``fpr-sitl --root NAME``) run as their own processes; a :class:`Client` opened on the
same root sends mode requests and setpoints and reads the daemon's status (one per tick)
— the services and settings of ``fpr_daemon::services``, the messages of
:mod:`fpr.messages` (numpy records):

>>> import fpr
>>> from fpr.messages import Estimator, Mode
>>> with fpr.daemon.Client(root="demo") as c:                       # doctest: +SKIP
...     c.wait_for(Mode.DISARMED, timeout=30, estimator=Estimator.READY)
...     c.arm(); c.wait_for(Mode.ARMED, timeout=5)
...     c.take_off(); c.wait_for(Mode.TRACKING, timeout=60)
...     c.land(); c.wait_for(Mode.DISARMED, timeout=60)

Blocking waits (:meth:`Client.status`, :meth:`Client.wait_for`) release the GIL between
polls and honour Ctrl-C. The client's node is named ``fpr-client-py-<pid>-<n>``: never
with the drivers' prefix ``fpr-driver``, which the daemon's dead-node monitor watches.
Errors: :class:`fpr.DaemonError` (iceoryx2, closed client), :class:`fpr.DaemonTimeout`
(no status / not the awaited one in time; also a ``TimeoutError``),
:class:`fpr.ParameterError` and :class:`fpr.DimensionError` (bad arguments, naming the
field and the value).
"""

from ._fpr import DaemonClient as Client
from ._fpr import DaemonError, DaemonTimeout
from ._fpr import _cleanup

__all__ = ["Client", "DaemonError", "DaemonTimeout", "cleanup"]


def cleanup(root: str) -> None:
    """Removes every iceoryx2 file of root ``root`` (``/tmp/iceoryx2/fpr/<root>/`` and the
    shared memory ``/dev/shm/<root>_*``), as ``fpr_daemon::services::cleanup``: for tests,
    or after a crash, once no process of that root is left. Raises
    :class:`fpr.ParameterError` for a root that is not 1 to 64 ASCII letters, digits,
    ``_`` or ``-``."""
    _cleanup(root)
