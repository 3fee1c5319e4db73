"""``python -m fpr``: the ``fpr`` command line, the same code and options as the ``fpr``
binary of fpr-sim (``fpr fly``, ``fpr scenarios``, ``fpr robots``; ``--help`` lists them).

    python -m fpr fly --scenario experiment_54s_high --out high.mcap
"""

from __future__ import annotations

import signal
import sys

from . import _fpr


def main(argv: list[str] | None = None) -> int:
    """Runs ``fpr`` with ``argv`` (default: ``sys.argv[1:]``); returns the exit code."""
    args = sys.argv[1:] if argv is None else list(argv)
    sys.stdout.flush()
    sys.stderr.flush()
    return _fpr._cli(["python -m fpr", *args])


if __name__ == "__main__":
    # The flight runs in Rust without the GIL: let Ctrl-C stop the process as it stops the
    # `fpr` binary, instead of waiting for the end of the flight.
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    sys.exit(main())
