"""The chapter-3 tests' known system (test_hammerstein.true_model) as a fixture of every module here."""
from __future__ import annotations

import pytest
from test_hammerstein import true_model

from gt_ident.hammerstein.model import HammersteinModel


@pytest.fixture(scope="module")
def truth() -> HammersteinModel:
    return true_model()
