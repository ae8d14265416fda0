"""stewart-pin: an electro-hydraulic Stewart platform simulated with Pinocchio.

Layers, each importing only those before it: ``params`` → ``kinematics`` and
``hydraulics`` (NumPy/SciPy) → ``model`` (Pinocchio) → ``simulator`` → ``rl`` (Gymnasium
environment, agent) → ``viz``.  ``cli`` sits on top of all of them.
"""

__version__ = "0.1.0"
