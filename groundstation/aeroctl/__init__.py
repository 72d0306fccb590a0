"""aeroctl ground station: rig model, flutter analysis, controller design, link and logging."""

__version__ = "0.1.0"
