"""References the vendor test FMU keeps for the life of the process (see vendor_plant.py)."""
HELD: list = []
