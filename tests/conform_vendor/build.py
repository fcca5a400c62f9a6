"""Build the vendor test plant and its broken variants with pythonfmu's own builder:
``python build.py DEST`` -> DEST/VendorPlant_<variant>.fmu.  Run in a child process
(in a process that has run a pythonfmu FMU, ``pythonfmu`` may be an FMU's embedded copy)."""
from __future__ import annotations

import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
VARIANTS = ("good", "force_sign", "voltage_sign", "delay", "unit_factor")


def main(dest: Path) -> None:
    sys.path.insert(0, str(HERE))
    from pythonfmu.builder import FmuBuilder

    dest.mkdir(parents=True, exist_ok=True)
    for variant in VARIANTS:
        with tempfile.TemporaryDirectory() as td:
            marker = Path(td) / "variant.txt"
            marker.write_text(variant + "\n")
            FmuBuilder.build_FMU(HERE / "vendor_plant.py", dest=dest / f"VendorPlant_{variant}.fmu",
                                 project_files=[HERE / "vendor_hold.py", marker])


if __name__ == "__main__":
    main(Path(sys.argv[1]))
