"""The generated interface document is up to date with the variable tables."""

from pathlib import Path

from sea_fmu.core.interface import interface_document

ROOT = Path(__file__).resolve().parents[2]


def test_fmu_interface_doc_is_current():
    doc = ROOT / "docs" / "fmu_interface.md"
    assert doc.read_text() == interface_document(), \
        "regenerate with: python -m sea_fmu.core.interface > docs/fmu_interface.md"
