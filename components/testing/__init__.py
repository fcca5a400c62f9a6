"""Small FMUs for the orchestrator's tests and benchmark (never shipped in fmus/)."""
