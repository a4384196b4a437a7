"""tiebot: Real-to-Sim-to-Real learning of cloth manipulation from one RGB-D demonstration."""

from tiebot.nets.cpu_kernels import pin_cpu_kernels

__version__ = "0.1.0"

pin_cpu_kernels()  # before any tensor operation: the same detector bits on every x86-64 machine
