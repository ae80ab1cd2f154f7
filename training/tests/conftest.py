import os
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

SAMPLE = REPO / "tests/fixtures/corpus"


def animator_or_skip():
    """The facetalk binary; in CI a missing binary is a failure, elsewhere a skip."""
    from training.corpus.animate import AnimatorMissing, find_binary
    try:
        return find_binary()
    except AnimatorMissing as e:
        if os.environ.get("CI") or os.environ.get("FACETALK_REQUIRE_ANIMATOR"):
            raise
        pytest.skip(str(e))


@pytest.fixture
def tmp(tmp_path):
    return tmp_path
