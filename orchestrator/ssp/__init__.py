"""SSP 1.0: export a scenario as an ``.ssp`` (export.py), read one back as a
Scenario (load.py), an archive handled as untrusted input (archive.py)."""
from .export import export_ssp
from .load import read_ssp, remove_unpacked, validate_ssd
from .names import ANNOTATION, NS, source_connector

__all__ = ["ANNOTATION", "NS", "export_ssp", "read_ssp", "remove_unpacked", "source_connector", "validate_ssd"]
