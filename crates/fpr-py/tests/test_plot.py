"""fpr.plot (needs the optional matplotlib extra)."""

import subprocess
import sys

import numpy as np
import pytest

from conftest import ETA3, Q2, Q3


def test_import_fpr_does_not_import_matplotlib():
    code = "import sys, fpr; assert 'matplotlib' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_draw(three, two):
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    from fpr.plot import draw

    ax = draw(three, Q3, ETA3)
    assert len(ax.lines) > 0
    ax = draw(two, Q2, color="k")
    assert len(ax.lines) > 0
    with pytest.raises(ValueError):
        draw(three, np.zeros(3))
