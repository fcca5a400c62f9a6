"""What every FMU file the build writes shares, with build.py and win64.py
importing it (and not each other): the zip entries' fixed metadata, so a
rebuild gives the same bytes, and the build's error."""
from __future__ import annotations

import zipfile

ZIP_DATE = (2020, 1, 1, 0, 0, 0)


class BuildError(RuntimeError):
    pass


def zip_entry(arcname: str) -> zipfile.ZipInfo:
    """An FMU member: fixed date, deflated, rw-r--r--."""
    info = zipfile.ZipInfo(arcname, date_time=ZIP_DATE)
    info.compress_type = zipfile.ZIP_DEFLATED
    info.external_attr = 0o644 << 16
    return info
