"""``take`` from a Cyclone DDS reader that Ctrl-C cannot crash.

cyclonedds-python 11.0.1 builds each sample's ``SampleInfo`` (a Python dataclass) from C
inside ``DataReader.take``. Python runs a pending signal's handler at the next bytecode,
so a Ctrl-C (SIGINT, or SIGTERM where a node turns it into one) that arrives while a
sample is being taken raises ``KeyboardInterrupt`` inside that constructor; the binding
then releases the ``NULL`` it got back (``readtake_post`` in ``clayer/pysertype.c``) and
the process dies of SIGSEGV instead of stopping. A node that is told to stop while its
peers go away (their readers' last samples arriving) hits it.

:func:`take` holds the Python handlers of SIGINT and SIGTERM back for the length of
the call and delivers a signal that came meanwhile right after it, to the handler that
was there: Ctrl-C still stops the node, at the first bytecode outside the binding.
Handlers can be swapped only on the main thread (the only thread Python runs them on),
so elsewhere :func:`take` is the plain call.
"""

from __future__ import annotations

import signal
import threading
from typing import Any

#: the signals whose Python handlers are held back during a take
DEFERRED_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def take(reader: Any, n: int) -> list[Any]:
    """``reader.take(N=n)`` with SIGINT/SIGTERM's Python handlers held back meanwhile.

    Args:
        reader: a ``cyclonedds.sub.DataReader``.
        n: the most samples to take.

    Returns:
        The samples (``InvalidSample`` for dispose/unregister notices), as ``take`` does.
    """
    if threading.current_thread() is not threading.main_thread():
        return list(reader.take(N=n))
    caught: list[int] = []
    previous: dict[signal.Signals, Any] = {}
    for sig in DEFERRED_SIGNALS:
        handler = signal.getsignal(sig)
        if handler is None:  # installed outside Python: not ours to swap
            continue
        previous[sig] = handler
        signal.signal(sig, lambda signum, _frame: caught.append(signum))
    try:
        return list(reader.take(N=n))
    finally:
        for held, handler in previous.items():
            signal.signal(held, handler)
        for signum in caught:
            signal.raise_signal(signum)  # the restored handler runs it, out here
