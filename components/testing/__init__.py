"""Small FMUs for the orchestrator's tests and benchmark (never shipped in fmus/).

``CATALOG`` is their ModelName -> module map for ``components.fmi.build.build_all(dest,
catalog=CATALOG)``: built on request into a directory of the caller's choice.  Only these
FMUs ship this package (the build ships what a facade imports).
"""

CATALOG: dict[str, str] = {
    "Gain": "testing.blocks",
    "Product": "testing.blocks",
    "UnitDelay": "testing.blocks",
    "Integrator": "testing.blocks",
    "FaultInjector": "testing.blocks",
}
