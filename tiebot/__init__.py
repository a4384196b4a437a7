"""tiebot: Real-to-Sim-to-Real learning of cloth manipulation from one RGB-D demonstration."""

__version__ = "0.1.0"
