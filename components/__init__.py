"""The five blocks of the SLFM compliance-control system.

Every block keeps its mathematics in a plain ``model.py`` (no FMI import) and a
thin FMU facade in ``fmu.py``.  All imports inside this package are relative so
that the build can embed it in each FMU under a unique package name (all FMUs
in one process share one interpreter and one ``sys.modules``).
"""
