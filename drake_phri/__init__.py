"""drake_phri: sensorimotor RL for physical human-robot interaction on Drake.

Layers (imports go one way): gp <- learning <- systems <- station / experiments <- cli.
`drake_phri.gp` and `drake_phri.learning` never import pydrake.
"""

__version__ = "0.1.0"
