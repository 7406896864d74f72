"""Export stage: a compiled model as an FMI 2.0 Model Exchange FMU (docs/fmu.md)."""

from .fmu import export_fmu, model_identifier

__all__ = ["export_fmu", "model_identifier"]
